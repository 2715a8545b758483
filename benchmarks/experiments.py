"""Wall time of the whole ratio study offline (``usarteam experiment ratio``) and where it goes.

Runs the ratio design (default: the paper's 21 participants x {semi, teleop} x {5, 10, 15,
20}, 168 trials) through the same sweep as the command, into a fresh results store, and
prints the wall time, the trials per second, the parallel efficiency (the trials' own wall
times summed, over wall time x workers) and, per mode and team size, the mean wall time of a
trial, its mission time and its share of all the trial time: where the time goes. The
machine's load average is printed beside it (the figures are only comparable within one
run on a shared machine).

Run: ``.venv/bin/python benchmarks/experiments.py --workers 2`` (the full study) or
``--participants 2`` for a quick look; ``--json FILE`` writes the figures. ``--experiment
scale`` (or ``baseline``) times that experiment's design the same way (``--participants``
and ``--sizes`` then default to its own).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from usarteam.experiments.command import parse_sizes
from usarteam.experiments.design import BaselineConfig, RatioConfig, ScaleConfig, design_for
from usarteam.experiments.sweep import run_sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", choices=("ratio", "baseline", "scale"), default="ratio")
    parser.add_argument("--participants", type=int, default=None, help="default: the design's")
    parser.add_argument("--sizes", type=parse_sizes, default=None, help="default: the design's")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--out", default=None, help="results folder (default: a fresh temp dir)")
    parser.add_argument("--json", default=None, help="write the figures here")
    parser.add_argument(
        "--timings",
        default=None,
        help="append each trial's key, wall and CPU seconds here as it finishes (JSON lines)",
    )
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args()

    configs = {"ratio": RatioConfig, "baseline": BaselineConfig, "scale": ScaleConfig}
    kw: dict = {"seed": args.seed}
    if args.participants is not None:
        kw["participants"] = args.participants
    if args.sizes is not None:
        kw["sizes"] = args.sizes
    config = configs[args.experiment](**kw)
    design = design_for(args.experiment, config)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="usarteam-bench-"))
    load_before = os.getloadavg()

    def log_timing(key: str, wall_s: float, cpu_s: float) -> None:
        if args.timings:
            with open(args.timings, "a", encoding="utf-8") as fh:
                row = {"key": key, "wall_s": wall_s, "cpu_s": cpu_s, "t": time.time()}
                fh.write(json.dumps(row) + "\n")

    t0 = time.perf_counter()
    result = run_sweep(
        design,
        out,
        workers=args.workers,
        backend=args.backend,
        progress=not args.no_progress,
        on_timing=log_timing,
    )
    wall = time.perf_counter() - t0
    load_after = os.getloadavg()
    if result.skipped:
        print(f"note: {result.skipped} trials were already in {result.path} (not timed)")
    walls, cpus = result.trial_wall_s, result.trial_cpu_s
    by_key = {r.key: r for r in result.records}
    cells: dict[tuple[str, int], list[tuple[float, float, float, int]]] = defaultdict(list)
    for key, w in walls.items():
        rec = by_key[key]
        cells[(rec.mode, rec.robots)].append(
            (
                w,
                cpus[key],
                float(rec.metrics["exploration_time_s"]),
                int(rec.metrics["primitives"]),
            )
        )
    busy = sum(walls.values())
    cpu = sum(cpus.values())
    print(
        f"{args.experiment}: {result.ran} trials ({config.participants} participants, sizes "
        f"{','.join(map(str, config.sizes))}), {args.workers} workers, backend {args.backend}"
    )
    print(f"wall time {wall:.1f} s = {wall / 60:.2f} min; {result.ran / wall:.3f} trials/s")
    print(
        f"trial wall time summed {busy:.1f} s, CPU time summed {cpu:.1f} s; parallel "
        f"efficiency {busy / (wall * args.workers):.2f}; load average {load_before[0]:.1f} "
        f"before, {load_after[0]:.1f} after ({os.cpu_count()} cores)"
    )
    print(
        f"unloaded estimate (CPU time / {args.workers} workers): {cpu / args.workers:.1f} s = "
        f"{cpu / args.workers / 60:.2f} min"
    )
    print(
        f"{'mode':>8} {'robots':>6} {'n':>3} {'wall/trial s':>12} {'cpu/trial s':>11} "
        f"{'mission s':>10} {'cpu ms/prim':>11} {'cpu share':>9}"
    )
    rows = []
    for (mode, robots), vals in sorted(cells.items()):
        n = len(vals)
        w = sum(v[0] for v in vals)
        c = sum(v[1] for v in vals)
        mission = sum(v[2] for v in vals) / n
        prims = sum(v[3] for v in vals)
        rows.append(
            {
                "mode": mode,
                "robots": robots,
                "n": n,
                "wall_per_trial_s": w / n,
                "cpu_per_trial_s": c / n,
                "mission_time_s": mission,
                "cpu_ms_per_primitive": 1000 * c / max(prims, 1),
                "cpu_share": c / cpu if cpu else 0.0,
            }
        )
        r = rows[-1]
        print(
            f"{mode:>8} {robots:>6} {n:>3} {r['wall_per_trial_s']:>12.2f} "
            f"{r['cpu_per_trial_s']:>11.2f} {mission:>10.1f} "
            f"{r['cpu_ms_per_primitive']:>11.2f} {100 * r['cpu_share']:>8.1f}%"
        )
    for mode in sorted({m for m, _ in cells}):
        share = sum(r["cpu_share"] for r in rows if r["mode"] == mode)
        print(f"{mode}: {100 * share:.1f}% of the CPU time")
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "trials": result.ran,
                    "workers": args.workers,
                    "backend": args.backend,
                    "wall_s": wall,
                    "trials_per_s": result.ran / wall,
                    "trial_wall_sum_s": busy,
                    "trial_cpu_sum_s": cpu,
                    "load_average": [load_before[0], load_after[0]],
                    "cells": rows,
                },
                indent=2,
            )
            + "\n"
        )
        print(f"wrote {args.json}")
    print(f"results: {result.path}")


if __name__ == "__main__":
    main()
