"""The rubble kernel's shortcut for its connectivity test: where every free cell is connected
to a hall entry, free cells round a new box connected to each other through the ring
around it mean that the box cuts nothing off (the whole flood fill agrees)."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.scene import jit as scene_jit

pytestmark = pytest.mark.skipif(not scene_jit.enabled(), reason="scene kernels are off")


def _all_reach(blocked: np.ndarray, seeds: np.ndarray) -> bool:
    from usarteam.scene.traversability import reachable_from

    passable = ~blocked
    return bool((reachable_from(passable, seeds & passable) == passable).all())


def test_ring_shortcut_implies_the_flood_fill() -> None:
    from usarteam.scene.kernels import _ring_connected

    rng = np.random.default_rng(0)
    shortcut = fills_agree = 0
    for _ in range(300):
        rows, cols = int(rng.integers(3, 16)), int(rng.integers(3, 16))
        seeds = np.zeros((rows, cols), dtype=bool)
        seeds[0, int(rng.integers(cols))] = True
        blocked = np.zeros((rows, cols), dtype=bool)
        ring = np.empty((2, 2 * (rows + cols) + 8), dtype=np.int64)
        for _ in range(40):  # boxes accepted as the reference accepts them
            h, w = int(rng.integers(1, 5)), int(rng.integers(1, 5))
            if h > rows or w > cols:
                continue
            r, c = int(rng.integers(0, rows - h + 1)), int(rng.integers(0, cols - w + 1))
            if (blocked[r : r + h, c : c + w] | seeds[r : r + h, c : c + w]).any():
                continue
            after = blocked.copy()
            after[r : r + h, c : c + w] = True
            full = _all_reach(after, seeds)
            if _ring_connected(blocked, r, c, h, w, ring):
                shortcut += 1
                assert full, (blocked, r, c, h, w)
            elif full:
                fills_agree += 1
            if full:
                blocked = after
                assert _all_reach(blocked, seeds)
    assert shortcut > 100 and fills_agree > 10


def _classes_reach(terrain: np.ndarray, entries: np.ndarray) -> bool:
    passable = (terrain == 1) | (terrain == 2)  # OPEN, CLIMBABLE
    return _all_reach(~passable, entries & passable)


def test_victim_pair_shortcut_implies_the_flood_fill() -> None:
    """``_body_kept`` (a victim try's two cells changed their classes, every traversable cell
    connected before, neither cell a hall entry) never says connected where the fill says not."""
    from usarteam.scene.kernels import _body_kept

    rng = np.random.default_rng(1)
    shortcut = fills_agree = 0
    for _ in range(1500):
        rows, cols = int(rng.integers(3, 12)), int(rng.integers(3, 12))
        terrain = rng.choice(np.array([1, 1, 1, 2, 3], dtype=np.uint8), size=(rows, cols))
        entries = np.zeros((rows, cols), dtype=bool)
        entries[0, rng.integers(cols, size=2)] = True
        if not _classes_reach(terrain, entries):
            continue
        r, c = int(rng.integers(rows)), int(rng.integers(cols))
        dr, dc = ((0, 1), (0, -1), (1, 0), (-1, 0))[int(rng.integers(4))]
        fr, fc = r - dr, c - dc
        if not (0 <= fr < rows and 0 <= fc < cols) or entries[r, c] or entries[fr, fc]:
            continue
        after = terrain.copy()
        after[r, c], after[fr, fc] = rng.choice(np.array([1, 2, 3], dtype=np.uint8), size=2)
        ring = np.empty((2, 2 * (rows + cols) + 8), dtype=np.int64)
        full = _classes_reach(after, entries)
        if _body_kept(after, r, c, fr, fc, ring):
            shortcut += 1
            assert full, (terrain, after, r, c, fr, fc)
        elif full:
            fills_agree += 1
    assert shortcut > 100 and fills_agree > 10
