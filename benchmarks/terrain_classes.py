"""Check: the compiled ground-truth classes equal the numpy reference's, over many layouts of
every built-in family.

The kernel (``terrain_kernel``, :func:`usarteam.scene.traversability.terrain_of_block`) sums
the plane fit in sample order where the reference calls OpenBLAS's ``matmul``, so the fits may
differ in their last bits; the scene stores classes. Two comparisons per layout:

- every terrain call made from Python (``Canvas.terrain``: the whole scene's classes, and the
  highly cluttered layout's ridge and dead-end steps) against the reference's classes of the
  same block, computed under ``jit.numpy_only()``;
- the whole scene generated with the kernels against the scene generated under
  ``jit.numpy_only()`` (every array and record): the furnishing kernels fit the sub-scenes'
  classes inside numba, and every free cell, pocket and reachability decision taken on them
  shows in the scene.

Run: ``.venv/bin/python benchmarks/terrain_classes.py [--start 80000] [--layouts 40]``
(prints per family the calls, cells, mismatching calls and differing scenes; exits 1 on a
mismatch).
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
    counts = {"calls": 0, "cells": 0, "mismatches": 0, "scenes": 0, "differing scenes": 0}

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
                scene = builtin_scene(name, seed)
                with jit.numpy_only():
                    reference = builtin_scene(name, seed)
                counts["scenes"] += 1
                counts["differing scenes"] += int(not _same_scene(scene, reference))
            print(
                f"{name:14s} layouts {args.start}..{args.start + args.layouts - 1}: "
                + ", ".join(f"{k} {counts[k] - before[k]}" for k in counts)
            )
    finally:
        build.terrain_of_block = kernel
    return 1 if counts["mismatches"] or counts["differing scenes"] else 0


def _same_scene(a, b) -> bool:
    """Every array and record of two scenes equal."""
    arrays = ("heightmap_m", "albedo", "terrain", "region", "accessible")
    records = ("subscenes", "doorways", "objects", "victims", "distractors", "starts")
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in arrays) and all(
        getattr(a, k) == getattr(b, k) for k in records
    )


if __name__ == "__main__":
    sys.exit(main())
