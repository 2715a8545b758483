"""Fuzz every input a user can hand in and print the counts per outcome and input kind.

    .venv/bin/python benchmarks/fuzz.py --n 10000                 # all kinds, 10,000 each
    .venv/bin/python benchmarks/fuzz.py --n 500 --kinds state     # one kind

Kinds, outcomes and oracles: :mod:`usarteam.testing.fuzz`. The issue's bar: zero "other
exception", zero "hang" and zero "silently wrong" for every kind. The first few cases of each
bad outcome are printed with their seed (rerun one with ``--kinds K --seed S --n 1``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from usarteam.cli import main as cli_main
from usarteam.testing.fuzz import KINDS, OUTCOMES, Fixtures, run_case

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000, help="cases per kind")
    parser.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    parser.add_argument("--seed", type=int, default=0, help="seed of the first case")
    parser.add_argument(
        "--limit-s", type=float, default=20.0, help="CPU seconds per case (wall: 15x that)"
    )
    parser.add_argument("--show", type=int, default=3, help="bad cases to print per outcome")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="usarteam-fuzz-") as tmp:
        fixtures = Fixtures(Path(tmp), REPO / "scenarios")
        table: dict[str, Counter[str]] = {}
        shown: list[str] = []
        walls: dict[str, float] = {}
        with Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            transient=True,
        ) as bar:
            for kind in args.kinds:
                counts: Counter[str] = Counter()
                task = bar.add_task(kind, total=args.n)
                t0 = time.perf_counter()
                for k in range(args.n):
                    seed = args.seed + k
                    outcome, detail = run_case(
                        kind,
                        np.random.default_rng(seed),
                        fixtures,
                        main=cli_main,
                        limit_s=args.limit_s,
                    )
                    counts[outcome] += 1
                    if outcome not in ("ok", "error") and counts[outcome] <= args.show:
                        shown.append(f"{kind} seed {seed}: {outcome}: {detail}")
                    bar.advance(task)
                walls[kind] = time.perf_counter() - t0
                table[kind] = counts
                print(f"{kind}: {dict(counts)} in {walls[kind]:.0f} s", flush=True)
    width = max(len(o) for o in OUTCOMES)
    print(f"fuzz: {args.n} cases per kind, seeds {args.seed}..{args.seed + args.n - 1}")
    print(f"{'outcome':<{width}} " + " ".join(f"{k:>11}" for k in args.kinds))
    for outcome in OUTCOMES:
        row = " ".join(f"{table[k][outcome]:>11,}" for k in args.kinds)
        print(f"{outcome:<{width}} {row}")
    print(f"{'wall s':<{width}} " + " ".join(f"{walls[k]:>11.0f}" for k in args.kinds))
    for line in shown:
        print(line)
    bad = sum(
        table[k][o] for k in args.kinds for o in ("other exception", "hang", "silently wrong")
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
