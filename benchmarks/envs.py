"""Env speed beside its peers, measured in one run (issue 16, item 5).

Each figure is printed next to a peer measured in the same process, interleaved (best of
``--repeats`` alternating runs), so the ratio holds on a shared machine:

- ``usarteam/Rescue-v0`` env steps/s and ``reset()`` ms vs MiniGrid ``MiniGrid-Empty-8x8-v0``
  (``reset()`` on fresh layouts, the target's; then, as MiniGrid's Empty grid is the same at
  every reset, on layouts built before: ``num_layouts=8`` and one pinned layout);
- the team env (``rescue_team_v0``, ``study-20``, 20 robots) agent-steps/s vs PettingZoo MPE
  ``simple_spread`` with N = 20 (``mpe2.simple_spread_v4``);
- the pipeline (``benchmarks/world.py``: depth sensing, plane fit, map merge; 20 robots,
  camera off) robot-steps/s, numba kernels vs the numpy reference;
- the batched env (``usarteam.envs.batched``, 64 worlds x 5 robots of ``default``) agent-steps/s
  vs the same 64 worlds stepped as 64 single ``RescueTeamEnv`` in a loop.

Random actions throughout (uniform over the action space; episodes reset when they end). The
peers come with the ``bench`` extra: ``.venv/bin/pip install -e ".[bench]"``.

``--where`` adds where a world-step of the batch spends its time: the cumulative share of the
pipeline's parts and of the env layer's functions under ``cProfile`` (16 worlds, 100 steps;
the profiler adds its own cost per call, so the shares are indicative).

``--stages`` (alone) times each call of the batch's world-step instead (64 worlds x 5 robots,
wall microseconds per world-step, the Python between the calls as the rest), then the fused
step (``RescueSim.step_team``) against the same batch stepped through ``command_many`` +
``advance``, alternated.

Run: ``.venv/bin/python benchmarks/envs.py [--seconds 3] [--repeats 2] [--where]`` or
``.venv/bin/python benchmarks/envs.py --stages``
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import importlib.util
import pstats
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium
import numpy as np
from rich.console import Console
from rich.table import Table

import usarteam.envs  # noqa: F401  (registers usarteam/Rescue-v0)
from usarteam.envs.batched import BatchedRescue
from usarteam.envs.rescue_team import RescueTeamEnv
from usarteam.world import jit

BATCH_WORLDS, BATCH_ROBOTS = 64, 5
BATCH_LAYOUTS = 8  # the batch draws its layouts from 8 seeds: generating 64 takes ~20 s
BOUNDED_LAYOUTS = 8  # the bounded-layout reset row's set


def _load_world_bench():
    """``benchmarks/world.py`` as a module (benchmarks/ is not a package)."""
    path = Path(__file__).with_name("world.py")
    spec = importlib.util.spec_from_file_location("bench_world", path)
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def timed(step: Callable[[], int], seconds: float) -> tuple[float, float]:
    """Run ``step`` (returns units done) for ``seconds``: (units per wall s, per CPU s)."""
    done = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        done += step()
    return done / (time.perf_counter() - t0), done / max(time.process_time() - c0, 1e-9)


def gym_stepper(env: gymnasium.Env, seed: int) -> Callable[[], int]:
    env.reset(seed=seed)
    env.action_space.seed(seed)

    def step() -> int:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
        return 1

    return step


def steps_only(env: gymnasium.Env, seed: int, seconds: float) -> float:
    """``step()`` calls per second of time spent in ``step()`` (the resets between
    episodes are run but not counted: they are the reset figure's)."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    done = 0
    in_step = 0.0
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        a = env.action_space.sample()
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        in_step += time.perf_counter() - t0
        done += 1
        if term or trunc:
            env.reset()
    return done / in_step


def reset_ms(env: gymnasium.Env, seeds: range, scenario: str | None = None) -> tuple[float, float]:
    """Mean ``reset(seed=k)`` time over ``seeds`` (after one warm-up reset), in ms, and with
    ``scenario`` the mean time of generating each reset's layout again right after it
    (``builtin_scene(scenario, info["layout"])``, timed apart: the reset's generation share,
    measured under the same load). Each call gets seeds no other call used, so every
    Rescue-v0 reset generates and builds a layout it never saw (no cache hit)."""
    from usarteam.scene import builtin_scene

    env.reset(seed=10_000_000 + seeds.start)
    total = gen = 0.0
    for k in seeds:
        t0 = time.perf_counter()
        _, info = env.reset(seed=k)
        total += time.perf_counter() - t0
        if scenario is not None:
            t0 = time.perf_counter()
            builtin_scene(scenario, info["layout"])
            gen += time.perf_counter() - t0
    return total / len(seeds) * 1e3, gen / len(seeds) * 1e3


def parallel_stepper(env, seed: int) -> Callable[[], int]:
    """Agent-steps of a PettingZoo parallel env (every live agent counts once per step)."""
    env.reset(seed=seed)
    spaces = {a: env.action_space(a) for a in env.possible_agents}
    for i, s in enumerate(spaces.values()):
        s.seed(seed + i)

    def step() -> int:
        if not env.agents:
            env.reset()
        actions = {a: spaces[a].sample() for a in env.agents}
        env.step(actions)
        return len(actions)

    return step


def best_of(
    repeats: int, runs: dict[str, Callable[[], tuple[float, float]]]
) -> dict[str, tuple[float, float]]:
    """Alternate the runs ``repeats`` times; the best (wall) of each."""
    best: dict[str, tuple[float, float]] = {}
    for _ in range(repeats):
        for name, run in runs.items():
            r = run()
            if name not in best or r[0] > best[name][0]:
                best[name] = r
    return best


WHERE = (
    ("pipeline: World.advance (world step, depth scans)", "world/world.py", "advance"),
    ("pipeline: TerrainClassifier.classify (plane fits)", "perception/terrain.py", "classify"),
    (
        "env step: map_step_kernel (map merge, plan, observations, rewards)",
        "envs/_kernels.py",
        "map_step_kernel",
    ),
    (
        "env step: command_step_kernel (idle robots' commands)",
        "envs/_kernels.py",
        "command_step_kernel",
    ),
    ("env step: RescueSim.step_team (all of the above)", "envs/core.py", "step_team"),
    ("batch: BatchedRescue.step_arrays (everything)", "envs/batched.py", "step_arrays"),
)


def where(con: Console) -> None:
    """Cumulative time shares of a 16-world batch's step under cProfile."""
    batch = BatchedRescue(16, "default", BATCH_ROBOTS, num_layouts=BATCH_LAYOUTS)
    batch.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        batch.step_arrays(rng.integers(0, 6, (16, BATCH_ROBOTS)))
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(100):
        batch.step_arrays(rng.integers(0, 6, (16, BATCH_ROBOTS)))
    prof.disable()
    stats = pstats.Stats(prof).stats
    total = sum(tt for (_, _, _), (_, _, tt, _, _) in stats.items())
    table = Table(title="Where a batch world-step goes (cProfile, 16 worlds x 100 steps)")
    table.add_column("part")
    table.add_column("share of the step", justify="right")
    for label, path, name in WHERE:
        cum = sum(
            ct
            for (file, _, func), (_, _, _, ct, _) in stats.items()
            if func == name and file.replace("\\", "/").endswith(path)
        )
        table.add_row(label, f"{cum / total:.0%}")
    con.print(table)


def stages(con: Console, steps: int = 300) -> None:
    """Wall time per world-step of each call of the batch's fused step (64 x 5, default):
    each stage's function is wrapped with a timer (about 0.3 us per wrapped call is the
    timer's own), the rest is the Python between the calls and the batch loop."""
    import usarteam.envs._kernels as kern
    import usarteam.perception.terrain as terrain
    import usarteam.world.sensors as sensors
    import usarteam.world.world as world

    batch = BatchedRescue(BATCH_WORLDS, "default", BATCH_ROBOTS, num_layouts=BATCH_LAYOUTS)
    batch.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 6, (64, BATCH_WORLDS, BATCH_ROBOTS))
    for i in range(30):
        batch.step_arrays(actions[i % 64])
    spent: dict[str, float] = {}
    patched: list[tuple[object, str, object]] = []

    def wrap(owner: object, name: str, label: str) -> None:
        f = getattr(owner, name)
        spent[label] = 0.0

        def timed_call(*a: object, **kw: object) -> object:
            t = time.perf_counter()
            out = f(*a, **kw)
            spent[label] += time.perf_counter() - t
            return out

        patched.append((owner, name, f))
        setattr(owner, name, timed_call)

    wrap(kern, "command_step_kernel", "command_step_kernel (commands)")
    wrap(world.World, "advance", "World.advance (all of it)")
    wrap(world, "_advance_kernel", "  _advance_kernel (completions, visibility cache)")
    wrap(sensors, "_points_kernel", "  _points_kernel (points, range noise)")
    wrap(terrain.TerrainClassifier, "classify", "TerrainClassifier.classify (all of it)")
    wrap(terrain, "_classify_kernel", "  _classify_kernel (groups, plane fits)")
    wrap(terrain, "_finish_kernel", "  _finish_kernel (class rule)")
    wrap(kern, "map_step_kernel", "map_step_kernel (map, plan, observations, rewards)")
    n_before = sum(c.steps for c in batch._cores)
    t0 = time.perf_counter()
    try:
        for i in range(steps):
            batch.step_arrays(actions[i % 64])
    finally:
        wall = time.perf_counter() - t0
        for owner, name, f in patched:
            setattr(owner, name, f)
    n = max(1, sum(c.steps for c in batch._cores) - n_before)
    table = Table(title=f"Where a world-step goes (64 x {BATCH_ROBOTS}, default, {steps} steps)")
    table.add_column("call")
    table.add_column("us per world-step", justify="right")
    table.add_column("share", justify="right")
    top = sum(v for k, v in spent.items() if not k.startswith(" "))
    for label, v in spent.items():
        table.add_row(label, f"{v / n * 1e6:.1f}", f"{v / wall:.0%}")
    rest = wall - top
    table.add_row(
        "the rest (Python between the calls, the batch loop)",
        f"{rest / n * 1e6:.1f}",
        f"{rest / wall:.0%}",
    )
    table.add_row("world-step", f"{wall / n * 1e6:.1f}", "100%")
    con.print(table)
    # The fused step against the same batch stepped through command_many + advance (the
    # unfused calls), alternated in this process: the same trajectories, so the same work.
    fused = BatchedRescue(BATCH_WORLDS, "default", BATCH_ROBOTS, num_layouts=BATCH_LAYOUTS)
    plain = BatchedRescue(BATCH_WORLDS, "default", BATCH_ROBOTS, num_layouts=BATCH_LAYOUTS)
    fused.reset(seed=0)
    plain.reset(seed=0)
    count = {"fused": 0, "plain": 0}

    def fused_step() -> int:
        fused.step_arrays(actions[count["fused"] % 64])
        count["fused"] += 1
        return BATCH_WORLDS * BATCH_ROBOTS

    def plain_step() -> int:
        acts = actions[count["plain"] % 64]
        count["plain"] += 1
        for w, world_core in enumerate(plain._cores):
            if plain._needs_reset[w]:
                plain._reset_world(w, None, None)
                continue
            sim = world_core.sim
            idle = sim.world.idle_robots()
            sim.command_many(idle, acts[w, idle])
            sim.advance()
            world_core.steps += 1
            plain._needs_reset[w] = sim.mission_over or world_core.truncated()
        return BATCH_WORLDS * BATCH_ROBOTS

    res = best_of(
        3, {"fused": lambda: timed(fused_step, 2.0), "plain": lambda: timed(plain_step, 2.0)}
    )
    (fw, fc), (pw, pc) = res["fused"], res["plain"]
    con.print(
        f"step_team (fused): {fw:,.0f} agent-steps/s ({fc:,.0f} per CPU-s); command_many + "
        f"advance: {pw:,.0f} ({pc:,.0f} per CPU-s); {fc / pc:.2f}x per CPU-s (best of 3 "
        "alternating runs of 2 s)"
    )
    load = Path("/proc/loadavg")
    if load.exists():
        con.print(f"load average {load.read_text().split()[0]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement")
    ap.add_argument("--repeats", type=int, default=2, help="alternating runs (best is shown)")
    ap.add_argument("--resets", type=int, default=30, help="fresh seeds per reset() timing")
    ap.add_argument("--where", action="store_true", help="profile a batch's world-steps")
    ap.add_argument(
        "--stages", action="store_true", help="only time the batch's world-step call by call"
    )
    args = ap.parse_args()
    if args.stages:
        stages(Console(width=150))
        return
    try:
        import minigrid  # noqa: F401  (registers the MiniGrid ids)
        from mpe2 import simple_spread_v4
    except ImportError as err:
        sys.exit(f"benchmarks/envs.py needs the peers: pip install -e '.[bench]' ({err})")
    con = Console(width=150)
    sec, rep = args.seconds, args.repeats
    table = Table(title=f"Env speed beside its peers (best of {rep} alternating runs of {sec} s)")
    for col in ("figure", "ours", "peer", "peer value", "ratio", "target"):
        table.add_column(col, justify="right" if col not in ("figure", "peer") else "left")

    def row(figure: str, ours: float, peer: str, theirs: float, unit: str, target: str) -> None:
        table.add_row(
            figure,
            f"{ours:,.{2 if ours < 10 else 0}f} {unit}",
            peer,
            f"{theirs:,.{2 if theirs < 10 else 0}f} {unit}",
            f"{ours / theirs:.2f}x",
            target,
        )

    # 1. Rescue-v0 vs MiniGrid Empty-8x8.
    rescue = gymnasium.make("usarteam/Rescue-v0")
    grid = gymnasium.make("MiniGrid-Empty-8x8-v0")
    rescue_step, grid_step = gym_stepper(rescue, 0), gym_stepper(grid, 0)
    for _ in range(200):  # warm-up: kernels, layout caches
        rescue_step()
        grid_step()
    res = best_of(
        rep, {"rescue": lambda: timed(rescue_step, sec), "grid": lambda: timed(grid_step, sec)}
    )
    row(
        "Rescue-v0 env steps/s",
        res["rescue"][0],
        "MiniGrid-Empty-8x8-v0",
        res["grid"][0],
        "steps/s",
        ">= 0.5x",
    )
    res = best_of(
        rep,
        {
            "rescue": lambda: (steps_only(rescue, 1, sec),) * 2,
            "grid": lambda: (steps_only(grid, 1, sec),) * 2,
        },
    )
    row(
        "Rescue-v0 step() alone (resets not counted)",
        res["rescue"][0],
        "MiniGrid-Empty-8x8-v0",
        res["grid"][0],
        "steps/s",
        "",
    )
    n = args.resets
    r_runs, g_runs = [], []
    for i in range(rep):  # alternating, fresh seeds every run
        seeds = range(1000 + i * n, 1000 + (i + 1) * n)
        r_runs.append(reset_ms(rescue, seeds, "default"))
        g_runs.append(reset_ms(grid, seeds))
    (r_ms, gen_ms), (g_ms, _) = min(r_runs), min(g_runs)
    table.add_row(
        "Rescue-v0 reset() (fresh layout per seed)",
        f"{r_ms:.2f} ms",
        "MiniGrid-Empty-8x8-v0",
        f"{g_ms:.2f} ms",
        f"{r_ms / g_ms:.1f}x the time",
        "< 1 ms",
    )
    table.add_row("  its layout generation", f"{gen_ms:.2f} ms", "", "", "", "")
    table.add_row(
        "  the rest (world, first scans, map, obs)", f"{r_ms - gen_ms:.2f} ms", "", "", "", ""
    )
    # MiniGrid-Empty-8x8 builds the same grid at every reset: our like-for-like is a reset
    # that builds no layout (a bounded set of layouts, each generated once, or one pinned).
    for label, kwargs, n_layouts in (
        (
            f"Rescue-v0 reset(), num_layouts={BOUNDED_LAYOUTS} (generated once)",
            {"num_layouts": BOUNDED_LAYOUTS},
            BOUNDED_LAYOUTS,
        ),
        ("Rescue-v0 reset(), one pinned layout (scene_seed)", {"scene_seed": 0}, 1),
    ):
        bounded = gymnasium.make("usarteam/Rescue-v0", **kwargs)
        seen, k = set(), 0
        while len(seen) < n_layouts:
            seen.add(bounded.reset(seed=k)[1]["layout"])  # every layout generated and built
            k += 1
        b_runs, g_runs = [], []
        for i in range(rep):
            seeds = range(5000 + i * n, 5000 + (i + 1) * n)
            b_runs.append(reset_ms(bounded, seeds)[0])
            g_runs.append(reset_ms(grid, seeds)[0])
        b_ms, g_ms = min(b_runs), min(g_runs)
        table.add_row(
            label,
            f"{b_ms:.2f} ms",
            "MiniGrid-Empty-8x8-v0",
            f"{g_ms:.2f} ms",
            f"{b_ms / g_ms:.1f}x the time",
            "",
        )
        bounded.close()
    rescue.close()
    grid.close()

    # 2. The team at 20 robots vs MPE simple_spread N=20.
    team = RescueTeamEnv("study-20", 20, max_cycles=5000)
    mpe = simple_spread_v4.parallel_env(N=20)
    team_step, mpe_step = parallel_stepper(team, 0), parallel_stepper(mpe, 0)
    for _ in range(20):
        team_step()
        mpe_step()
    res = best_of(rep, {"team": lambda: timed(team_step, sec), "mpe": lambda: timed(mpe_step, sec)})
    row(
        "team env, 20 robots, agent-steps/s",
        res["team"][0],
        "MPE simple_spread N=20",
        res["mpe"][0],
        "agent-steps/s",
        ">= 2x",
    )

    # 3. The pipeline, numba kernels vs the numpy reference.
    world = _load_world_bench()
    scene = world.scene_for(20)
    paths = {"numba": contextlib.nullcontext, "numpy": jit.numpy_only}

    def pipeline(path: str) -> tuple[float, float]:
        with paths[path]():
            r = world.pipeline_rate(scene, 20, sec, world.WorldConfig().time_quantum_s)
        return r["steps_s"], r["steps_cpu_s"]

    measured = [p for p in paths if p != "numba" or jit.enabled()]
    res = best_of(rep, {p: (lambda p=p: pipeline(p)) for p in measured})
    if "numba" in res:
        row(
            "pipeline, 20 robots, robot-steps/s",
            res["numba"][0],
            "same, numpy reference",
            res["numpy"][0],
            "robot-steps/s",
            ">= 20,000",
        )
        pipeline_cpu = res["numba"][1]
    else:
        pipeline_cpu = res["numpy"][1]

    # 4. The batched env vs the same worlds as single envs in a loop.
    batch = BatchedRescue(BATCH_WORLDS, "default", BATCH_ROBOTS, num_layouts=BATCH_LAYOUTS)
    batch.reset(seed=0)
    singles = [
        RescueTeamEnv("default", BATCH_ROBOTS, num_layouts=BATCH_LAYOUTS)
        for _ in range(BATCH_WORLDS)
    ]
    for w, env in enumerate(singles):
        env.reset(seed=w)
    act_rng = np.random.default_rng(0)
    actions = act_rng.integers(0, 6, (64, BATCH_WORLDS, BATCH_ROBOTS))
    counter = {"batch": 0, "single": 0}

    def batch_step() -> int:
        batch.step_arrays(actions[counter["batch"] % 64])
        counter["batch"] += 1
        return BATCH_WORLDS * BATCH_ROBOTS

    def single_step() -> int:
        a = actions[counter["single"] % 64]
        counter["single"] += 1
        done = 0
        for w, env in enumerate(singles):
            if not env.agents:
                env.reset()
            act = {agent: int(a[w, i]) for i, agent in enumerate(env.agents)}
            env.step(act)
            done += len(act)
        return done

    batch_step()
    single_step()
    res = best_of(
        rep, {"batch": lambda: timed(batch_step, sec), "single": lambda: timed(single_step, sec)}
    )
    row(
        f"batched env, {BATCH_WORLDS} worlds x {BATCH_ROBOTS} robots, agent-steps/s",
        res["batch"][0],
        f"{BATCH_WORLDS} single RescueTeamEnv in a loop",
        res["single"][0],
        "agent-steps/s",
        ">= 30,000",
    )
    con.print(table)
    if args.where:
        where(con)
    load = Path("/proc/loadavg")
    con.print(
        f"per CPU second of this process: pipeline {pipeline_cpu:,.0f} robot-steps, batched env "
        f"{res['batch'][1]:,.0f} agent-steps (single envs {res['single'][1]:,.0f}); numba "
        f"kernels {'on' if jit.enabled() else 'off'}"
        + (f"; load average {load.read_text().split()[0]}" if load.exists() else "")
    )


if __name__ == "__main__":
    main()
