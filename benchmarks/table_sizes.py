"""How big the MAXQ tables get as the team and the scene grow (issue 4, item 1).

Loads the shipped model, runs missions that keep learning online (new states add entries) and
prints the number of table entries before and after: a 20-robot mission on ``study-20`` to the
end, and a 100-robot team on a generated scene with 100 sub-scenes for a stretch of simulated
time. The keys are classes, capped counts and flags, so the counts should barely move.

Run: ``.venv/bin/python benchmarks/table_sizes.py`` (``--seconds`` for the 100-robot stretch).
"""

from __future__ import annotations

import argparse
import time

from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.operators.scripted import ScriptedOperator
from usarteam.scene import builtin_scene, generate_scene


def _row(label: str, scene, n: int, seed: int, max_time_s: float) -> None:
    ctrl = SemiAutonomousController(SemiConfig())
    before = ctrl.tables.size()
    t0 = time.perf_counter()
    out = run_mission(
        scene,
        n,
        ctrl,
        seed=seed,
        operator=ScriptedOperator(),
        config=MissionConfig(max_time_s=max_time_s, record_trails=False),
    )
    after = ctrl.tables.size()
    print(
        f"{label:<44} {len(scene.subscenes):>10} {before:>8,} {after:>8,}   "
        f"({out.time_s:.0f} s simulated, ended by {out.ended_by}, "
        f"{time.perf_counter() - t0:.0f} s wall)",
        flush=True,
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="100-robot stretch (simulated)")
    args = ap.parse_args()
    print(f"{'mission':<44} {'sub-scenes':>10} {'before':>8} {'after':>8}")
    _row(
        "20 robots, study-20 (seed 9100), to the end",
        builtin_scene("study-20", seed=9100),
        20,
        9100,
        1800.0,
    )
    big = generate_scene(5920.0, 100, seed=9101, name="big-100")
    _row(
        f"100 robots, 5,920 m2 generated (seed 9101), {args.seconds:.0f} s",
        big,
        100,
        9101,
        args.seconds,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
