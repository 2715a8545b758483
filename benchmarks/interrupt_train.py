"""Interrupt ``usarteam train`` at random moments and check that only whole files are left.

    .venv/bin/python benchmarks/interrupt_train.py --runs 12

Each run starts a tiny training (1 trial, 2 robots, 96 m2) whose output files already exist
(the "old" files, from a first uninterrupted run), and sends SIGTERM or SIGINT (alternating)
after a random delay within the run's length. Every fsync of the package's atomic writer is
slowed down by ``--slow-fsync-s`` so that a good share of the signals land while the model,
CSV or PNG is being written. Afterwards each output must be the old file or a whole new one
(the model loads, the CSV parses, the PNG ends with its IEND chunk), no temporary file may be
left, and stderr must end with one line. Prints the counts.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

from usarteam.control.hierarchy import build_hierarchy
from usarteam.control.model import load_model
from usarteam.maxq import CheckpointError

# Ctrl-C as in a terminal: a shell starts background jobs with SIGINT ignored.
WRAPPER = """
import os, signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
import usarteam.files as files
real = files.os.fsync
def slow(fd):
    time.sleep(float(sys.argv[1]))
    real(fd)
files.os.fsync = slow
from usarteam.cli import main
sys.exit(main(sys.argv[2:]))
"""
NAMES = ("m.maxq.json", "m.csv", "m.png")


def _whole(path: Path) -> bool:
    name = path.name
    try:
        if name.endswith(".json"):
            load_model(path, build_hierarchy())
        elif name.endswith(".csv"):
            rows = list(csv.reader(path.open(newline="")))
            return len(rows) >= 2 and rows[0][0] == "kind" and all(len(r) == 11 for r in rows)
        else:
            data = path.read_bytes()
            return data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82")
    except (CheckpointError, OSError):
        return False
    return True


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--slow-fsync-s", type=float, default=0.5)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    argv = ["train", "--trials", "1", "--robots", "2", "--area", "96", "--subscenes", "2"]
    argv += ["--quiet"]
    head = [sys.executable, "-c", WRAPPER, str(args.slow_fsync_s)]
    counts: Counter[str] = Counter()
    with tempfile.TemporaryDirectory(prefix="usarteam-interrupt-") as tmp:
        ref = Path(tmp) / "ref"
        t0 = time.perf_counter()
        subprocess.run(
            [*head, *argv, "--seed", "1", "--out", str(ref / "m.maxq.json")],
            check=True,
            capture_output=True,
        )
        length_s = time.perf_counter() - t0
        old = {n: (ref / n).read_bytes() for n in NAMES}
        for k in range(args.runs):
            run = Path(tmp) / f"run{k}"
            shutil.copytree(ref, run)
            sig = signal.SIGTERM if k % 2 == 0 else signal.SIGINT
            delay = float(rng.uniform(0.0, length_s * 1.1))
            proc = subprocess.Popen(
                [*head, *argv, "--seed", str(100 + k), "--out", str(run / "m.maxq.json")],
                stderr=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                text=True,
            )
            time.sleep(delay)
            proc.send_signal(sig)
            _, err = proc.communicate(timeout=300)
            lines = err.strip().splitlines()
            counts[f"exit {proc.returncode}"] += 1
            counts["one stderr line" if len(lines) <= 1 else "more stderr lines"] += 1
            for name in NAMES:
                p = run / name
                if not p.exists():
                    counts["missing"] += 1
                elif p.read_bytes() == old[name]:
                    counts["old file"] += 1
                elif _whole(p):
                    counts["new whole file"] += 1
                else:
                    counts["PARTIAL FILE"] += 1
            extra = sorted(p.name for p in run.iterdir() if p.name not in NAMES)
            counts["TEMP FILE LEFT" if extra else "no temp file"] += 1
            print(
                f"run {k}: {sig.name} after {delay:.1f} s -> exit {proc.returncode}; {lines[-1:]}"
            )
    print(f"reference run {length_s:.1f} s (fsync slowed by {args.slow_fsync_s} s)")
    for key in sorted(counts):
        print(f"{key:>20}: {counts[key]}")
    return 1 if counts["PARTIAL FILE"] or counts["TEMP FILE LEFT"] else 0


if __name__ == "__main__":
    sys.exit(main())
