"""Model selection on the tuning layouts: which training seed's model a configuration ships.

Each candidate model file (``--model LABEL=FILE``, for example one per training seed of
``make model``'s command) runs as the controller ``--config`` (``shielded`` or ``paper``) with
the scripted operator, learning online as in missions, on the tuning layouts (``--first-seed``
11000 by default, ``--layouts`` per setting; scene seeds 12000 and above are refused: they are
the evaluation layouts), the study scenes of ``--sizes`` and ``cluttered-96`` with
``--cluttered`` robots. The missions are those of ``benchmarks/learning.py`` (same function).

The selection rule, fixed before any evaluation layout is looked at:

1. eligible: every mission of the candidate reaches 100 % coverage, and its mean victims over
   the study missions is no more than one point below the reference model's (``--reference``,
   the shipped one);
2. among the eligible, the lowest mean mission time over the study sizes (the mean of the
   per-size means, each size weighted alike); a tie goes to the label listed first.

Prints per candidate and setting the mean time, coverage and victims, then the study means,
the eligibility and the selected label. ``--jsonl`` appends one line per mission (with the
candidate's label and the model file's SHA-256); ``--from-jsonl`` prints the table from such
files without running missions.

Run: ``.venv/bin/python benchmarks/model_selection.py --config shielded --model s0=FILE0
--model s1=FILE1 ... --reference s0 --layouts 4 --workers 2 --jsonl out/select/sel.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import learning

EVALUATION_FIRST_SEED = 12000
"""Scene seeds from here on are evaluation layouts, never used for selection."""
VICTIMS_SLACK_PCT = 1.0
"""How far below the reference's mean study victims a candidate may be."""


def _run(
    job: tuple[str, tuple[str, str, int, int, float]], files: dict[str, str]
) -> dict[str, Any]:
    label, mission = job
    row = learning.run_one(mission, {mission[0]: files[label]})
    row["label"] = label
    return row


def select(
    rows: list[dict[str, Any]], labels: list[str], reference: str
) -> tuple[dict[str, dict[str, Any]], str | None]:
    """Per-label summaries and the selected label (``None`` if no candidate is eligible).

    Each summary: ``settings`` ``{(scene, robots): (time, coverage, victims, n)}`` means,
    ``study_time`` (mean of the study sizes' mean times), ``study_victims`` (mean over the study
    missions), ``full_coverage`` (every mission at 100 %), ``eligible``.
    """
    out: dict[str, dict[str, Any]] = {}
    for label in labels:
        mine = [r for r in rows if r["label"] == label]
        settings: dict[tuple[str, int], tuple[float, float, float, int]] = {}
        for key in dict.fromkeys((r["job"][1], r["job"][2]) for r in mine):
            these = [r for r in mine if (r["job"][1], r["job"][2]) == key]
            settings[key] = (
                float(np.mean([r["time_s"] for r in these])),
                float(np.mean([r["coverage"] for r in these])),
                float(np.mean([r["victims"] for r in these])),
                len(these),
            )
        study = [k for k in settings if k[0].startswith("study-")]
        out[label] = {
            "settings": settings,
            "study_time": float(np.mean([settings[k][0] for k in study])) if study else np.nan,
            "study_victims": float(
                np.mean([r["victims"] for r in mine if r["job"][1].startswith("study-")])
            )
            if study
            else np.nan,
            "full_coverage": bool(mine) and all(r["coverage"] >= 100.0 for r in mine),
        }
    ref_victims = out[reference]["study_victims"]
    for s in out.values():
        s["eligible"] = s["full_coverage"] and s["study_victims"] >= ref_victims - VICTIMS_SLACK_PCT
    eligible = [lab for lab in labels if out[lab]["eligible"]]
    chosen = min(eligible, key=lambda lab: out[lab]["study_time"]) if eligible else None
    return out, chosen


def _print(out: dict[str, dict[str, Any]], chosen: str | None, reference: str) -> None:
    keys = list(dict.fromkeys(k for s in out.values() for k in s["settings"]))
    head = f"{'model':<10}" + "".join(
        f" {sc.removeprefix('study-')[:9] + '/' + str(n):>22}" for sc, n in keys
    )
    print("time s / coverage % / victims % per setting (scene/robots), means over the layouts")
    print(head)
    for label, s in out.items():
        cells = "".join(
            f" {s['settings'][k][0]:>8.1f} {s['settings'][k][1]:>5.1f} {s['settings'][k][2]:>6.1f}"
            if k in s["settings"]
            else f" {'':>22}"
            for k in keys
        )
        print(f"{label:<10}{cells}")
    print(
        f"\n{'model':<10} {'study time s':>12} {'study victims %':>16} {'100 % coverage':>15} "
        f"{'eligible':>9}"
    )
    for label, s in out.items():
        print(
            f"{label:<10} {s['study_time']:>12.1f} {s['study_victims']:>16.2f} "
            f"{'yes' if s['full_coverage'] else 'no':>15} {'yes' if s['eligible'] else 'no':>9}"
        )
    print(
        f"\nrule: 100 % coverage in every mission, study victims >= {reference}'s - "
        f"{VICTIMS_SLACK_PCT:.0f} point; then the lowest study time"
    )
    print(f"selected: {chosen if chosen is not None else 'none eligible'}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", choices=sorted(learning.MODEL_CONTROLLERS), default="shielded")
    ap.add_argument(
        "--model", action="append", default=[], metavar="LABEL=FILE", help="a candidate"
    )
    ap.add_argument("--reference", default=None, help="label of the shipped model (default: first)")
    ap.add_argument("--sizes", type=int, nargs="*", default=[5, 10, 15, 20])
    ap.add_argument("--cluttered", type=int, nargs="*", default=[1, 4])
    ap.add_argument("--layouts", type=int, default=4)
    ap.add_argument("--first-seed", type=int, default=11000)
    ap.add_argument("--max-time", type=float, default=1500.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--jsonl", type=Path, default=None)
    ap.add_argument("--from-jsonl", type=Path, nargs="+", default=None)
    args = ap.parse_args(argv)

    rows: list[dict[str, Any]] = []
    if args.from_jsonl:
        for path in args.from_jsonl:
            rows += [json.loads(line) for line in path.read_text().splitlines()]
        labels = list(dict.fromkeys(r["label"] for r in rows))
        seeds = sorted({r["job"][3] for r in rows})
        if seeds and seeds[-1] >= EVALUATION_FIRST_SEED:
            print(f"model_selection.py: the files hold evaluation layouts (seed {seeds[-1]})")
            return 2
    else:
        if args.first_seed + args.layouts > EVALUATION_FIRST_SEED:
            print(
                f"model_selection.py: layouts {args.first_seed}-"
                f"{args.first_seed + args.layouts - 1} reach the evaluation layouts "
                f"({EVALUATION_FIRST_SEED}+): select on tuning layouts only"
            )
            return 2
        files: dict[str, str] = {}
        for spec in args.model:
            label, sep, file = spec.partition("=")
            if not sep or not label or label in files:
                print(f"model_selection.py: --model {spec}: expected a new LABEL=FILE")
                return 2
            try:
                learning.parse_models([f"{args.config}={file}"])
            except ValueError as exc:
                print(f"model_selection.py: {label}: {exc}")
                return 2
            files[label] = file
        if not files:
            print("model_selection.py: no --model given")
            return 2
        labels = list(files)
        scenes = [(f"study-{n}", n) for n in args.sizes] + [
            ("cluttered-96", n) for n in args.cluttered
        ]
        jobs = [
            (label, (args.config, sc, n, args.first_seed + k, args.max_time))
            for label in labels
            for sc, n in scenes
            for k in range(args.layouts)
        ]
        sink = args.jsonl.open("a") if args.jsonl is not None else None
        run = partial(_run, files=files)
        with ProcessPoolExecutor(max(1, args.workers)) as pool:
            for r in pool.map(run, jobs) if args.workers > 1 else map(run, jobs):
                rows.append(r)
                if sink is not None:
                    sink.write(json.dumps(r) + "\n")
                    sink.flush()
    reference = args.reference if args.reference is not None else labels[0]
    if reference not in labels:
        print(f"model_selection.py: --reference {reference}: not among {labels}")
        return 2
    out, chosen = select(rows, labels, reference)
    seeds = sorted({r["job"][3] for r in rows})
    config = rows[0]["job"][0] if args.from_jsonl else args.config
    print(f"{config}: layouts {seeds[0]}-{seeds[-1]}")
    _print(out, chosen, reference)
    return 0


if __name__ == "__main__":
    sys.exit(main())
