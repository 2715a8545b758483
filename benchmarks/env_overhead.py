"""What ``RescueSim`` adds per step beside the pipeline it wraps, piece by piece.

Times (``timeit``, per CPU second, best of 3) the env-side pieces of one Rescue-v0 step on
``--scenario``'s fixed layout after ``--warmup`` random steps: recomputing one robot's
observation, checking the plan when nothing changed, the coverage info, and one fresh
observation copy; and, for scale, one whole ``step``.

    python benchmarks/env_overhead.py
"""

from __future__ import annotations

import argparse
import time
import timeit

import numpy as np

from usarteam.envs import RescueEnv


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--warmup", type=int, default=30)
    ap.add_argument("--number", type=int, default=2000)
    args = ap.parse_args(argv)
    env = RescueEnv(args.scenario, scene_seed="builtin")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(args.warmup):
        env.step(int(rng.integers(4)))
    sim = env.sim
    robots = np.array([0])
    pieces = {
        "observation (recompute one robot)": lambda: sim._observe(robots),
        "plan check (map unchanged)": sim._refresh_plan,
        "coverage": sim.coverage,
        "observation copy (what step returns)": lambda: sim.observation(0),
    }
    print(f"{args.scenario} fixed layout, after {args.warmup} random steps; CPU us per call")
    for name, fn in pieces.items():
        t = min(timeit.repeat(fn, number=args.number, repeat=3, timer=time.process_time))
        print(f"  {name:38s} {1e6 * t / args.number:8.1f}")
    n = args.number // 4
    start = time.process_time()
    for _ in range(n):
        _, _, term, trunc, _ = env.step(int(rng.integers(4)))
        if term or trunc:
            env.reset(seed=0)
    per_step_us = 1e6 * (time.process_time() - start) / n
    print(f"  {'one whole step (pipeline included)':38s} {per_step_us:8.1f}")


if __name__ == "__main__":
    main()
