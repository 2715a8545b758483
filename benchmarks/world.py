"""Robot-primitive-steps per second of the full sensing pipeline (camera off).

Per completed primitive: the world step (kinematics, collisions, event clock), the four depth
sensors with line of sight, the least-squares plane fit of every observed cell, and the team
map update with merging, visits and bumps (``control.mission.fold_step``, as every mission
loop runs it). Robots take random primitives (forward-biased), so the figure is the
pipeline's, not a controller's. A second table adds the nearest-frontier explorer (one
multi-source distance map per instant) to show what a controller costs on top.

Each row is measured with the numba kernels and with the numpy reference (``usarteam.world.jit``),
alternating, in one run: compare the ratio (the machine may be shared). Both rates are given:
per wall second and per CPU second of this process.

Run: ``.venv/bin/python benchmarks/world.py [--seconds 3] [--quantum 0.5] [--paths both]``
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import pstats
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from usarteam.control.frontier import FrontierConfig, NearestFrontierExplorer
from usarteam.control.mission import MissionConfig, fold_step, new_team_map, run_mission
from usarteam.perception.terrain import classify_terrain
from usarteam.scene import builtin_scene, generate_scene
from usarteam.world import World, WorldConfig, jit
from usarteam.world.types import Primitive

# Forward 0.6, rotate left 0.2, rotate right 0.2: one integer draw per idle robot into this
# table (``Generator.choice`` with probabilities costs more than the pipeline's world step).
MIX = np.array(
    [Primitive.FORWARD] * 3 + [Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT], dtype=np.int64
)


def scene_for(n_robots: int):
    if n_robots <= 5:
        return builtin_scene("study-5")
    if n_robots <= 20:
        return builtin_scene("study-20")
    # Beyond the paper: ~59 m2 per robot, as in the study scenes.
    return generate_scene(59.0 * n_robots, n_robots, seed=1, name=f"team-{n_robots}")


def pipeline_rate(scene, n_robots: int, seconds: float, quantum_s: float) -> dict:
    world = World(scene, n_robots, WorldConfig(time_quantum_s=quantum_s), seed=0)
    first = world.reset(seed=0)
    tmap = new_team_map(scene, n_robots)
    tmap.update(classify_terrain(first.scan, scene.shape, scene.cell_size_m))
    # The primitives, drawn in advance (the figure is the pipeline's, not a policy's).
    stream = MIX[np.random.default_rng(0).integers(0, MIX.size, 1 << 20)]
    at = [0]

    def advance() -> tuple[int, int]:
        idle = world.idle_robots()
        if idle.size:
            i = at[0] if at[0] + idle.size <= stream.size else 0
            world.command_many(idle, stream[i : i + idle.size])
            at[0] = i + idle.size
        env_before = world.env_collisions.copy()
        res = world.advance()
        fold_step(world, tmap, res, env_before)  # plane fit, merge, visits, bumps, tags
        return int(res.robots.size), int(res.scan.points_m.shape[0])

    for _ in range(200):  # untimed: loads (or compiles) the numba kernels, fills the caches
        advance()
    steps = points = advances = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        k, p = advance()
        steps += k
        points += p
        advances += 1
    dt = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {
        "steps_s": steps / dt,
        "steps_cpu_s": steps / cpu,
        "batch": steps / max(advances, 1),
        "points": points / max(steps, 1),
        "merged_known": float((tmap.merged != 0).mean()),
    }


def explorer_rate(scene, n_robots: int, quantum_s: float) -> dict:
    t0 = time.perf_counter()
    out = run_mission(
        scene,
        n_robots,
        NearestFrontierExplorer(FrontierConfig(identify_victims=False)),  # camera off
        seed=0,
        world_config=WorldConfig(time_quantum_s=quantum_s),
        config=MissionConfig(record_trails=False, max_primitives=60_000),
    )
    dt = time.perf_counter() - t0
    return {"steps_s": out.primitives / dt, "primitives": out.primitives, "wall_s": dt}


def _paths(which: str) -> list[tuple[str, object]]:
    """The implementations to measure: the numba kernels and/or the numpy reference."""
    out: list[tuple[str, object]] = []
    if which in ("both", "numba") and jit.enabled():
        out.append(("numba", contextlib.nullcontext))
    if which in ("both", "numpy"):
        out.append(("numpy", jit.numpy_only))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="wall time per pipeline row")
    ap.add_argument("--quantum", type=float, default=WorldConfig().time_quantum_s)
    ap.add_argument("--teams", type=int, nargs="+", default=[5, 20, 100])
    ap.add_argument("--repeats", type=int, default=2, help="alternating runs per path (best)")
    ap.add_argument(
        "--paths",
        choices=("both", "numba", "numpy"),
        default="both",
        help="numba kernels, the numpy reference, or both in one run (ratio)",
    )
    ap.add_argument("--no-explorer", action="store_true", help="skip the whole-mission table")
    ap.add_argument("--profile", action="store_true", help="print a cProfile of 20 robots")
    args = ap.parse_args()
    con = Console(width=130)
    paths = _paths(args.paths)
    table = Table(
        title=f"Pipeline (depth + plane fit + map merge, camera off), quantum {args.quantum} s, "
        f"best of {args.repeats} alternating runs of {args.seconds} s"
    )
    for col in ("robots", "scene", "path", "robot-steps/s", "per cpu-s", "robots per instant"):
        table.add_column(col, justify="right")
    table.add_column("points per scan", justify="right")
    scenes = {n: scene_for(n) for n in args.teams}
    for n in args.teams:
        best: dict[str, dict] = {}
        for _ in range(args.repeats):
            for name, ctx in paths:
                with ctx():
                    r = pipeline_rate(scenes[n], n, args.seconds, args.quantum)
                if name not in best or r["steps_s"] > best[name]["steps_s"]:
                    best[name] = r
        for name, _ in paths:
            r = best[name]
            ratio = ""
            if name == "numba" and "numpy" in best:
                ratio = f" ({r['steps_s'] / best['numpy']['steps_s']:.2f}x numpy)"
            table.add_row(
                str(n),
                scenes[n].name,
                name,
                f"{r['steps_s']:,.0f}{ratio}",
                f"{r['steps_cpu_s']:,.0f}",
                f"{r['batch']:.1f}",
                f"{r['points']:.0f}",
            )
    con.print(table)
    if not args.no_explorer:
        table2 = Table(title="Whole mission with the nearest-frontier explorer (camera off)")
        for col in ("robots", "scene", "path", "robot-steps/s", "primitives", "wall s"):
            table2.add_column(col, justify="right")
        for n in args.teams:
            for name, ctx in paths:
                with ctx():
                    explorer_rate(scenes[n], n, args.quantum)  # warm-up (kernels, caches)
                    r = explorer_rate(scenes[n], n, args.quantum)
                table2.add_row(
                    str(n),
                    scenes[n].name,
                    name,
                    f"{r['steps_s']:,.0f}",
                    str(r["primitives"]),
                    f"{r['wall_s']:.1f}",
                )
        con.print(table2)
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        pipeline_rate(scenes.get(20, scene_for(20)), 20, args.seconds, args.quantum)
        prof.disable()
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
        con.print(buf.getvalue())


if __name__ == "__main__":
    main()
