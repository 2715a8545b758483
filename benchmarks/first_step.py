"""The first env step after ``reset()`` against the later ones: CPU microseconds per step.

For each env, ``--resets`` fresh layouts (``reset(seed=k)``, seeds 12000 + k) and ``--steps``
random actions after each (one generator from one seed); every step's CPU time
(``time.process_time_ns`` around the call) is kept by its index, and the table gives the mean
of step 1, the mean of steps 2 to ``--steps`` and their ratio. The envs: ``usarteam/Rescue-v0``
(``RescueEnv``, one robot, ``RescueSim.advance``), the team env (``RescueTeamEnv``, 5 robots,
``advance``) and the batched env (``BatchedRescue``, 1 world x 5 robots, ``step_arrays``: the
fused ``RescueSim.step_team``), all on ``default``, kernels on.

``--pinned`` keeps one layout (``scene_seed=5``): each reset re-seeds the world on the layout
already built instead of generating and building a new one.

``--where`` adds the part of each mean spent drawing the range-noise table (a CPU timer around
``usarteam.world.sensors._ziggurat_f32_kernel``, which ``NoiseTable`` calls when a window first
reaches values not drawn yet).

``--baseline DIR`` runs the same in a subprocess on the package in ``DIR`` (``src/`` of another
revision, through ``PYTHONPATH``), alternating with this checkout ``--rounds`` times, so both
see the same load; the figures are the medians over the rounds.

Run: ``.venv/bin/python benchmarks/first_step.py [--resets 30] [--steps 50] [--rounds 3]
[--baseline DIR] [--where] [--pinned]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

ENVS = ("Rescue-v0", "team env", "batched env")


def measure(resets: int, steps: int, where: bool, pinned: bool) -> dict[str, list[float]]:
    """``{env: [mean CPU us of step 1, mean of steps 2..steps]}`` in this process, then (with
    ``where``) the same two means of the noise table's draws."""
    from usarteam.envs.batched import BatchedRescue
    from usarteam.envs.rescue import RescueEnv
    from usarteam.envs.rescue_team import RescueTeamEnv
    from usarteam.world import sensors

    drawn = [0]  # CPU ns drawing the noise table since the last reset of the counter
    if where:
        draw = sensors._ziggurat_f32_kernel

        def timed(*args: object) -> None:
            c0 = time.process_time_ns()
            draw(*args)
            drawn[0] += time.process_time_ns() - c0

        sensors._ziggurat_f32_kernel = timed

    rng = np.random.default_rng(0)
    layout = {"scene_seed": 5} if pinned else {}
    single = RescueEnv("default", **layout)
    team = RescueTeamEnv("default", 5, **layout)
    batch = BatchedRescue(1, "default", 5, **layout)

    def step_single() -> bool:
        _, _, term, trunc, _ = single.step(int(rng.integers(0, 6)))
        return term or trunc

    def step_team() -> bool:
        acts = {a: int(rng.integers(0, 6)) for a in team.agents}
        _, _, term, trunc, _ = team.step(acts)
        return not team.agents or any(term.values()) or any(trunc.values())

    def step_batch() -> bool:
        _, _, term, trunc, _ = batch.step_arrays(rng.integers(0, 6, size=(1, 5)))
        return bool(term[0] or trunc[0])

    runs = {
        "Rescue-v0": (lambda k: single.reset(seed=k), step_single),
        "team env": (lambda k: team.reset(seed=k), step_team),
        "batched env": (lambda k: batch.reset(seed=k), step_batch),
    }
    out: dict[str, list[float]] = {}
    for name, (reset, step) in runs.items():
        reset(11999)  # compiles or loads the kernels
        for _ in range(steps):
            step()
        first: list[int] = []
        later: list[int] = []
        first_noise: list[int] = []
        later_noise: list[int] = []
        for k in range(resets):
            reset(12000 + k)
            for i in range(steps):
                drawn[0] = 0
                c0 = time.process_time_ns()
                done = step()
                (first if i == 0 else later).append(time.process_time_ns() - c0)
                (first_noise if i == 0 else later_noise).append(drawn[0])
                if done:
                    break
        means = [np.mean(first), np.mean(later), np.mean(first_noise), np.mean(later_noise)]
        out[name] = [float(m) / 1e3 for m in means]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resets", type=int, default=30)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=3, help="alternations with --baseline")
    ap.add_argument("--baseline", help="src/ directory of another revision to alternate with")
    ap.add_argument("--where", action="store_true", help="the noise table's part of each mean")
    ap.add_argument("--pinned", action="store_true", help="one layout (scene_seed=5)")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.json:  # a subprocess
        print(json.dumps(measure(args.resets, args.steps, args.where, args.pinned)))
        return
    packages: dict[str, str | None] = {"this checkout": None}
    if args.baseline:
        packages = {"baseline": os.path.abspath(args.baseline), **packages}
    runs: dict[str, list[dict[str, list[float]]]] = {name: [] for name in packages}
    rounds = args.rounds if args.baseline else 1
    for _ in range(rounds):
        for name, src in packages.items():
            env = dict(os.environ, USARTEAM_NUMBA="1")
            if src is not None:
                env["PYTHONPATH"] = src
            cmd = [sys.executable, __file__, "--json", "--resets", str(args.resets)]
            cmd += ["--steps", str(args.steps)] + (["--where"] if args.where else [])
            cmd += ["--pinned"] if args.pinned else []
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            runs[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(
        f"load average {os.getloadavg()[0]:.1f}; CPU us per step, {args.resets} "
        f"{'resets on one layout' if args.pinned else 'fresh resets'}, "
        f"median of {rounds} round(s)"
    )
    later_label = f"steps 2-{args.steps}"
    head = f"{'package':<14} {'env':<12} {'step 1':>8} {later_label:>11} {'ratio':>6}"
    if args.where:
        head += f" {'noise, step 1':>14} {'noise, later':>13}"
    print(head)
    for name, rows in runs.items():
        for env_name in ENVS:
            first, later, first_noise, later_noise = (
                statistics.median(r[env_name][j] for r in rows) for j in range(4)
            )
            line = f"{name:<14} {env_name:<12} {first:>8.1f} {later:>11.1f} {first / later:>6.2f}"
            if args.where:
                line += f" {first_noise:>14.1f} {later_noise:>13.1f}"
            print(line)


if __name__ == "__main__":
    main()
