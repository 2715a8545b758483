"""Wall time of training the 10-robot team controller (the issue's command, in-process).

Runs :func:`usarteam.control.training.train` with the configuration of::

    python -m usarteam.control.training --robots 10 --trials 20 --seed 0 \\
        --out OUT/t20.maxq.json --csv OUT/t20.csv --png OUT/t20.png

(``--trials`` changes the 20; ``--trials 30`` is ``make model``'s run) and prints the wall time,
the primitive actions, the milliseconds per primitive, where the reward curve converged and the
number of table entries. The wall time is ``train``'s own (scene generation, missions, model,
CSV and plot), without the interpreter's start and imports. Design target (DESIGN.md, "Figures
to reach"): about a minute for the 20 trials on the 2-core machine.

The model file is written to ``--out-dir`` (a temporary directory by default) and a digest of
it is printed: the same seed gives the same file apart from its ``wall_s`` entry (and the
output paths it records), so the sha256 of the payload with those blanked (``payload sha256
(no wall_s)``) must not change when only the speed does.

Run: ``.venv/bin/python benchmarks/training.py [--trials 20] [--out-dir DIR]``. The machine is
usually shared: time a baseline in the same period (e.g. ``PYTHONPATH=<old src>`` on the same
command, back to back) rather than comparing with figures from another time.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import tempfile
import time
from pathlib import Path

from usarteam.control.training import TrainConfig, train


def payload_digest(path: Path) -> str:
    """sha256 of a model file's payload with its ``wall_s`` value and output paths blanked:
    what must not change when only the speed (or the output directory) does."""
    data = path.read_bytes().split(b"\n", 1)[1]
    data = re.sub(rb'"wall_s":[0-9.eE+-]+', b'"wall_s":0', data)
    data = re.sub(rb'"(out|csv_path|png_path)":"[^"]*"', rb'"\1":""', data)
    return hashlib.sha256(data).hexdigest()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20, help="training trials (missions)")
    ap.add_argument("--seed", type=int, default=0, help="training seed")
    ap.add_argument("--out-dir", type=Path, default=None, help="where to write model/CSV/PNG")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.out_dir if args.out_dir is not None else Path(tmp)
        stem = f"t{args.trials}"
        cfg = TrainConfig(
            robots=10,
            trials=args.trials,
            seed=args.seed,
            out=out_dir / f"{stem}.maxq.json",
            csv_path=out_dir / f"{stem}.csv",
            png_path=out_dir / f"{stem}.png",
        )
        t0 = time.perf_counter()
        res = train(cfg, progress=False)
        wall = time.perf_counter() - t0
        digest = payload_digest(res.model_path)
    conv = (
        f"{res.converged_primitives:,} primitives"
        if res.converged_primitives is not None
        else "not reached"
    )
    print(f"trials                      {args.trials} (10 robots, seed {args.seed})")
    print(f"wall time                   {wall:.1f} s")
    print(f"primitive actions           {res.total_primitives:,}")
    print(f"ms per primitive            {1e3 * wall / max(1, res.total_primitives):.3f}")
    print(f"converged after             {conv}")
    print(f"table entries               {res.table_entries:,}")
    print(f"payload sha256 (no wall_s)  {digest}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
