"""Check: the compiled ground-truth classes equal the numpy reference's on every terrain call
the generator makes, over many layouts of every built-in family.

The kernel (:func:`usarteam.scene.traversability.terrain_of_block`) sums the plane fit in
sample order where the reference calls OpenBLAS's ``matmul``, so the fits may differ in their
last bits; the scene stores classes, so this script compares the classes of every call (the
intermediate sub-scene states of the furnishing included, not only the final scenes) with
the reference's, computed on the same block under ``jit.numpy_only()``.

Run: ``.venv/bin/python benchmarks/terrain_classes.py [--start 80000] [--layouts 40]``
(prints the calls, cells and mismatching calls per family; exits 1 on a mismatch).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from usarteam import jit
from usarteam.scene import BUILTIN_SCENES, build, builtin_scene
from usarteam.scene import traversability as tv


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", type=int, default=80_000, help="first layout seed")
    parser.add_argument("--layouts", type=int, default=40, help="layouts per family")
    args = parser.parse_args()
    if not jit.enabled():
        print("numba kernels are off: nothing to compare")
        return 0
    kernel = tv.terrain_of_block
    counts = {"calls": 0, "cells": 0, "mismatches": 0}

    def checked(hm, r0, c0, rows, cols, p, thr=tv.DEFAULT_THRESHOLDS, sample_m=0.1):
        out = kernel(hm, r0, c0, rows, cols, p, thr, sample_m)
        block = hm[r0 : r0 + rows * p, c0 : c0 + cols * p]
        with jit.numpy_only():
            ref = tv.classify_surface(*tv.cell_surface_stats(block, p, sample_m), thr)
        counts["calls"] += 1
        counts["cells"] += out.size
        counts["mismatches"] += int(not np.array_equal(out, ref))
        return out

    build.terrain_of_block = checked
    try:
        for name in BUILTIN_SCENES:
            before = dict(counts)
            for seed in range(args.start, args.start + args.layouts):
                builtin_scene(name, seed)
            print(
                f"{name:14s} layouts {args.start}..{args.start + args.layouts - 1}: "
                + ", ".join(f"{k} {counts[k] - before[k]}" for k in counts)
            )
    finally:
        build.terrain_of_block = kernel
    return 1 if counts["mismatches"] else 0


if __name__ == "__main__":
    sys.exit(main())
