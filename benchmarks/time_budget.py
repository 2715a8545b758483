"""Where a team's robot-seconds go: time per primitive kind and under the operator.

For each controller (``maxq-semi``: the shipped model with the scripted operator;
``frontier``: the nearest-frontier peer) and each layout seed, one mission on ``study-N``;
every robot's mission time is split by the primitive that filled it (FORWARD, BACKWARD,
ROTATE, STANDBY, TAG) and the time it spent in MAN (the operator in control, including the
waits for the operator's next command). Printed as robot-seconds per mission, averaged over
the layouts, so two controllers that travel the same distance but turn or wait differently
show where the time difference comes from.

Run: ``.venv/bin/python benchmarks/time_budget.py --robots 5 --seeds 9000 9001 9002``.
"""

from __future__ import annotations

import argparse
from collections import Counter, defaultdict
from typing import Any

from usarteam.control.frontier import NearestFrontierExplorer
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.operators.scripted import ScriptedOperator
from usarteam.scene import builtin_scene
from usarteam.world.types import Primitive, StepResult

KINDS = ("FORWARD", "BACKWARD", "ROTATE", "STANDBY", "TAG", "MAN")


def _kind(primitive: int) -> str:
    name = Primitive(int(primitive)).name
    return "ROTATE" if name.startswith("ROTATE") else name


def budget(
    controller: str, n_robots: int, layout_seed: int, max_time_s: float
) -> tuple[float, Counter[str]]:
    """One mission's robot-seconds by kind.

    Returns:
        ``(mission time s, Counter of robot-seconds by kind)``. A robot's time between two
        completions goes to the primitive that completed (robots in AUTO start the next one at
        once); the part of it a robot spent in MAN goes to ``MAN``. A robot's time after its
        last completion is idle until the mission ends and is counted as ``STANDBY``.
    """
    scene = builtin_scene(f"study-{n_robots}", seed=layout_seed)
    operator: Any = None
    if controller == "frontier":
        ctrl: Any = NearestFrontierExplorer()
    else:
        ctrl = SemiAutonomousController(SemiConfig())
        operator = ScriptedOperator()
    last_done = [0.0] * n_robots
    spans: list[tuple[int, float, float, str]] = []

    def on_advance(result: StepResult, view: Any) -> None:
        for k in range(result.robots.size):
            robot = int(result.robots[k])
            kind = _kind(int(result.primitives[k]))
            spans.append((robot, last_done[robot], result.time_s, kind))
            last_done[robot] = result.time_s

    out = run_mission(
        scene,
        n_robots,
        ctrl,
        seed=layout_seed,
        operator=operator,
        config=MissionConfig(max_time_s=max_time_s, record_trails=False),
        on_advance=on_advance,
    )
    for robot in range(n_robots):
        spans.append((robot, last_done[robot], out.time_s, "STANDBY"))
    # The console's log of operator control (what the benchmark's "operator s" sums).
    man: dict[int, list[tuple[float, float]]] = defaultdict(list)
    for iv in out.console.log.intervals:
        man[iv.robot].append((iv.start_s, iv.end_s if iv.end_s is not None else out.time_s))
    total: Counter[str] = Counter()
    for robot, t0, t1, kind in spans:
        under = sum(max(0.0, min(t1, b) - max(t0, a)) for a, b in man.get(robot, ()))
        total["MAN"] += under
        total[kind] += (t1 - t0) - under
    return float(out.time_s), total


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=5)
    ap.add_argument("--seeds", type=int, nargs="+", default=[9000, 9001, 9002])
    ap.add_argument(
        "--controllers",
        nargs="+",
        default=["maxq-semi", "frontier"],
        choices=["maxq-semi", "frontier"],
    )
    ap.add_argument("--max-time", type=float, default=1800.0)
    args = ap.parse_args()
    if args.robots < 1:
        ap.error(f"--robots must be at least 1, got {args.robots}")
    rows = {}
    for name in args.controllers:
        times, total = [], Counter()
        for seed in args.seeds:
            t, c = budget(name, args.robots, seed, args.max_time)
            times.append(t)
            total.update(c)
        rows[name] = (sum(times) / len(times), {k: total[k] / len(times) for k in KINDS})
    names = list(rows)
    print(f"{args.robots} robots, layouts {args.seeds}: robot-seconds per mission")
    print(f"{'':10s}" + "".join(f"{n:>12s}" for n in names))
    print(f"{'time s':10s}" + "".join(f"{rows[n][0]:12.1f}" for n in names))
    for k in KINDS:
        print(f"{k:10s}" + "".join(f"{rows[n][1][k]:12.1f}" for n in names))
    print(f"{'sum':10s}" + "".join(f"{sum(rows[n][1].values()):12.1f}" for n in names))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
