"""Benchmark of the MAXQ semi-autonomous controller against its peers, on unseen scenes.

For each team size (5, 10, 15, 20 by default) and several seeds, a fresh layout of the paper's
study scene (``study-N`` with a seed the shipped model never trained on: training draws its
layouts from ``generate_scene(544, 10, seed=...)`` of the training seed) is explored by

- ``maxq-semi``: the shipped model, learning online, with the scripted operator serving help
  requests (``usarteam.operators.scripted``);
- ``maxq-auto``: the same with nobody at the console (requests time out);
- ``untrained``: the same hierarchy with zero tables, no learning (the ablation);
- ``frontier``: nearest-frontier exploration (Yamauchi 1997).

It prints one row per (size, controller): coverage, victims found, false tags, collisions,
exploration time, help requests, operator control time, primitives, and the controller's own
cost per decision (wall time inside ``act`` / ``observe`` divided by decisions; ``no-cam``
without the camera frames it renders and the victim detection it runs on them).

MAXQ versus a flat Q-learner on the NG level (primitive steps to converge) is
``benchmarks/ng_flat.py``; ``--ng-primitives N`` (N > 0) runs it from here with N primitives
per learner.

Run: ``.venv/bin/python benchmarks/controller.py`` (``--quick`` for 1 seed, sizes 5 and 10).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from usarteam.control.frontier import NearestFrontierExplorer
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.experiments.metrics import coverage_pct, match_tags, victims_found_pct
from usarteam.operators.scripted import ScriptedOperator
from usarteam.scene import builtin_scene


@dataclass
class Row:
    controller: str
    robots: int
    coverage: list[float]
    victims: list[float]
    false_tags: list[int]
    collisions: list[int]
    time_s: list[float]
    help: list[int]
    op_time_s: list[float]
    primitives: list[int]
    us_per_decision: list[float]


class _Timed:
    """Wraps a controller to time its act / observe calls."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.seconds = 0.0
        self.decisions = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def _timed(ctrl: Any) -> tuple[Any, dict[str, float]]:
    stats = {"s": 0.0, "n": 0}
    act, observe = ctrl.act, ctrl.observe

    def timed_act(robot: int, view: Any) -> Any:
        t = time.perf_counter()
        out = act(robot, view)
        stats["s"] += time.perf_counter() - t
        stats["n"] += 1
        return out

    def timed_observe(*a: Any) -> Any:
        t = time.perf_counter()
        out = observe(*a)
        stats["s"] += time.perf_counter() - t
        return out

    ctrl.act = timed_act
    ctrl.observe = timed_observe
    return ctrl, stats


def run_one(name: str, scene: Any, n: int, seed: int, max_time_s: float) -> dict[str, Any]:
    operator = None
    if name == "frontier":
        ctrl: Any = NearestFrontierExplorer()
    elif name == "untrained":
        ctrl = SemiAutonomousController(SemiConfig(learn_online=False), tables=None)
    else:
        ctrl = SemiAutonomousController(SemiConfig())
        if name == "maxq-semi":
            operator = ScriptedOperator()
    ctrl, stats = _timed(ctrl)
    out = run_mission(
        scene,
        n,
        ctrl,
        seed=seed,
        operator=operator,
        config=MissionConfig(max_time_s=max_time_s, record_trails=False),
    )
    tags = out.world.tags
    found, false_tags = match_tags(scene, tags)
    help_n = sum(getattr(ctrl, "help_counts", {}).values())
    return {
        "coverage": coverage_pct(scene, out.team_map.merged),
        "victims": victims_found_pct(scene, found),
        "false_tags": false_tags,
        "collisions": int(out.world.collisions.sum()),
        "time_s": float(out.time_s),
        "help": int(help_n),
        "op_time_s": float(out.console.log.control_time_s(out.time_s)),
        "primitives": int(out.primitives),
        "us_per_decision": 1e6 * stats["s"] / max(1, stats["n"]),
        "us_no_camera": 1e6
        * (stats["s"] - float(getattr(ctrl, "camera_s", 0.0)))
        / max(1, stats["n"]),
        "ended_by": out.ended_by,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 15, 20])
    ap.add_argument("--seeds", type=int, default=3, help="layouts per size")
    ap.add_argument("--first-seed", type=int, default=9000, help="first layout seed")
    ap.add_argument(
        "--controllers", nargs="+", default=["maxq-semi", "maxq-auto", "untrained", "frontier"]
    )
    ap.add_argument("--max-time", type=float, default=3600.0)
    ap.add_argument("--quick", action="store_true", help="1 seed, sizes 5 and 10")
    ap.add_argument(
        "--ng-primitives",
        type=int,
        default=0,
        help="also run benchmarks/ng_flat.py with this budget per learner (0: skip)",
    )
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.seeds = [5, 10], 1
    rows: list[tuple[str, int, dict[str, float]]] = []
    header = (
        f"{'controller':<11} {'robots':>6} {'cover%':>7} {'victims%':>8} {'false':>5} "
        f"{'coll':>5} {'time_s':>7} {'help':>5} {'op_s':>6} {'prims':>6} {'us/dec':>7} "
        f"{'no-cam':>7}"
    )
    print(header)
    print("-" * len(header))
    for n in args.sizes:
        for name in args.controllers:
            res = [
                run_one(
                    name,
                    builtin_scene(f"study-{n}", seed=args.first_seed + k),
                    n,
                    args.first_seed + k,
                    args.max_time,
                )
                for k in range(args.seeds)
            ]
            mean = {k: float(np.mean([r[k] for r in res])) for k in res[0] if k != "ended_by"}
            low = {k: float(np.min([r[k] for r in res])) for k in ("coverage", "victims")}
            rows.append((name, n, mean))
            print(
                f"{name:<11} {n:>6} {mean['coverage']:>7.1f} {mean['victims']:>8.1f} "
                f"{mean['false_tags']:>5.1f} {mean['collisions']:>5.1f} {mean['time_s']:>7.1f} "
                f"{mean['help']:>5.1f} {mean['op_time_s']:>6.1f} {mean['primitives']:>6.0f} "
                f"{mean['us_per_decision']:>7.0f} {mean['us_no_camera']:>7.0f}   "
                f"(min cover {low['coverage']:.1f}%, "
                f"min victims {low['victims']:.0f}%)",
                flush=True,
            )
    if args.ng_primitives > 0:
        # A sibling script: importable because the script's directory is on sys.path.
        from ng_flat import main as ng_flat_main

        print()
        ng_flat_main(["--primitives", str(args.ng_primitives)])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
