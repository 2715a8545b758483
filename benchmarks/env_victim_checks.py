"""What the env's camera-based victim checks cost (``victim_check_interval``).

One robot of the Gymnasium env follows its ``direction`` observation (the first step towards
the nearest frontier, heading-relative) until no frontier is left, once per interval; prints
env steps per CPU second and the best victim confidence it saw. Interval 0 renders no camera.

Run: ``.venv/bin/python benchmarks/env_victim_checks.py`` (``--scenario``, ``--intervals``).
"""

from __future__ import annotations

import argparse
import time

from usarteam.control.frontier import primitive_towards
from usarteam.envs.rescue import RescueEnv

_NO_FRONTIER = 8


def follow(scenario: str, interval: int, seed: int) -> tuple[int, float, float]:
    """``(steps, CPU seconds, best confidence)`` of one episode following ``direction``."""
    env = RescueEnv(scenario, victim_check_interval=interval)
    obs, _ = env.reset(seed=seed)
    steps, best = 0, 0.0
    t0 = time.process_time()
    while int(obs["direction"]) != _NO_FRONTIER:
        # The direction is relative to the heading: heading 0 gives the primitive.
        obs, _, terminated, truncated, _ = env.step(int(primitive_towards(0, obs["direction"])))
        steps += 1
        best = max(best, float(obs["victim_confidence"][0]))
        if terminated or truncated:
            break
    return steps, time.process_time() - t0, best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="cluttered-96")
    parser.add_argument("--intervals", type=int, nargs="+", default=[0, 4, 1])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(f"{'interval':>8}  {'steps':>5}  {'steps/s':>8}  best confidence")
    for k in args.intervals:
        steps, cpu_s, best = follow(args.scenario, k, args.seed)
        print(f"{k:>8}  {steps:>5}  {steps / cpu_s:>8.0f}  {best:.2f}")


if __name__ == "__main__":
    main()
