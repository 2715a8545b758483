"""Ground-truth traversability on synthetic surfaces and on every kind of generated object."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.scene import (
    DEFAULT_THRESHOLDS,
    CellClass,
    DistractorKind,
    ObjectKind,
    TerrainThresholds,
    classify_surface,
    ground_truth_terrain,
)
from usarteam.scene.render import object_surface, render_distractor, render_victim
from usarteam.scene.traversability import cell_surface_stats, reachable_from
from usarteam.scene.types import Distractor, Victim
from usarteam.scene.visibility import visible_viewpoints

P = 5
S = 0.1  # sample spacing, m


def _cell(z: np.ndarray) -> int:
    return int(ground_truth_terrain(z.astype(np.float32), P)[0, 0])


def _ramp(slope_deg: float, axis: int = 1) -> np.ndarray:
    u = np.arange(P) * S * np.tan(np.radians(slope_deg))
    return np.tile(u, (P, 1)) if axis == 1 else np.tile(u[:, None], (1, P))


def test_flat_floor_is_open() -> None:
    assert _cell(np.zeros((P, P))) == CellClass.OPEN


@pytest.mark.parametrize(
    ("slope", "expected"), [(5, 1), (12, 2), (20, 2), (28, 2), (35, 3), (60, 3)]
)
@pytest.mark.parametrize("axis", [0, 1])
def test_ramps(slope: float, expected: int, axis: int) -> None:
    assert _cell(_ramp(slope, axis)) == expected


def test_fitted_slope_and_height_are_exact_for_planes() -> None:
    z = _ramp(20.0, 1) + 0.5 * _ramp(10.0, 0) + 0.1
    slope, step, height = cell_surface_stats(z.astype(np.float32), P)
    gx, gy = np.tan(np.radians(20.0)), 0.5 * np.tan(np.radians(10.0))
    assert slope[0, 0] == pytest.approx(np.degrees(np.arctan(np.hypot(gx, gy))), abs=1e-3)
    assert step[0, 0] == pytest.approx(0.0, abs=1e-5)
    assert height[0, 0] == pytest.approx(z.mean(), abs=1e-6)


@pytest.mark.parametrize(("rise", "expected"), [(0.02, 1), (0.10, 2), (0.30, 3)])
def test_step_inside_a_cell(rise: float, expected: int) -> None:
    z = np.zeros((P, P))
    z[:, 2:] = rise  # a ledge through the middle of the cell
    assert _cell(z) == expected


def test_table_top_and_low_platform() -> None:
    assert _cell(np.full((P, P), 0.7)) == CellClass.NON_CLIMBABLE  # furniture top
    assert _cell(np.full((P, P), 0.2)) == CellClass.CLIMBABLE  # low flat slab
    assert _cell(np.full((P, P), 2.0)) == CellClass.NON_CLIMBABLE  # wall


def test_vectorised_over_cells_matches_one_by_one() -> None:
    rng = np.random.default_rng(0)
    hm = np.cumsum(rng.uniform(-0.05, 0.08, size=(30, 40)), axis=1).astype(np.float32)
    grid = ground_truth_terrain(hm, P)
    assert grid.shape == (6, 8) and grid.dtype == np.uint8
    for r in range(6):
        for c in range(8):
            assert grid[r, c] == _cell(hm[r * P : (r + 1) * P, c * P : (c + 1) * P])


def test_bad_heightmap_shape() -> None:
    with pytest.raises(ValueError, match="whole number"):
        ground_truth_terrain(np.zeros((12, 10), np.float32), P)


def test_classify_surface_uses_thresholds() -> None:
    strict = TerrainThresholds(climb_slope_deg=10.0)
    assert classify_surface(15.0, 0.0, 0.1) == CellClass.CLIMBABLE
    assert classify_surface(15.0, 0.0, 0.1, strict) == CellClass.NON_CLIMBABLE
    assert DEFAULT_THRESHOLDS.open_slope_deg < DEFAULT_THRESHOLDS.climb_slope_deg


_OBJECT_CASES = [
    (ObjectKind.CLIMBABLE_PILE, 0.12, {CellClass.CLIMBABLE}),
    (ObjectKind.CLIMBABLE_PILE, 0.30, {CellClass.CLIMBABLE}),
    (ObjectKind.NON_CLIMBABLE_PILE, 0.6, {CellClass.NON_CLIMBABLE}),
    (ObjectKind.NON_CLIMBABLE_PILE, 1.4, {CellClass.NON_CLIMBABLE}),
    (ObjectKind.WALL, 1.0, {CellClass.NON_CLIMBABLE}),
    (ObjectKind.FURNITURE, 0.5, {CellClass.NON_CLIMBABLE}),
]
# The generator makes non-climbable piles at least 2x2 (and 1x1 only to fill pockets).
_OBJECT_PARAMS = [
    (*case, size)
    for case in _OBJECT_CASES
    for size in [(1, 1), (1, 3), (2, 2), (3, 4), (4, 4)]
    if not (case[0] == ObjectKind.NON_CLIMBABLE_PILE and size == (1, 3))
]


@pytest.mark.parametrize(("kind", "height_m", "allowed", "size"), _OBJECT_PARAMS)
def test_objects_classify_as_intended(kind, height_m, allowed, size) -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        z, rgb = object_surface(kind, size[0] * P, size[1] * P, height_m, rng)
        classes = set(ground_truth_terrain(z.astype(np.float32), P).ravel().tolist())
        assert classes <= allowed, (kind, size, classes)
        assert rgb.dtype == np.uint8 and rgb.shape == (*z.shape, 3)
    if kind == ObjectKind.CLIMBABLE_PILE:
        slope, _, _ = cell_surface_stats(z.astype(np.float32), P)
        assert slope.max() <= 22.0 and z.max() <= 0.31


@pytest.mark.parametrize("heading", range(8))
def test_victim_cells_are_non_climbable_and_distractors_open(heading: int) -> None:
    rng = np.random.default_rng(heading)
    hm = np.zeros((7 * P, 7 * P), np.float32)
    al = np.zeros((*hm.shape, 3), np.uint8)
    v = Victim(3, 3, 0.3, heading, 0)
    render_victim(hm, al, v, P, rng)
    terrain = ground_truth_terrain(hm, P)
    from usarteam.scene.render import victim_cells

    for r, c in victim_cells(v):
        assert terrain[r, c] == CellClass.NON_CLIMBABLE
    for kind in DistractorKind:
        hm2 = np.zeros((P, P), np.float32)
        al2 = np.zeros((P, P, 3), np.uint8)
        for _ in range(10):
            hm2[:] = 0
            render_distractor(hm2, al2, Distractor(0, 0, kind, 0), P, rng)
            assert ground_truth_terrain(hm2, P)[0, 0] == CellClass.OPEN


def test_reachability_is_four_connected() -> None:
    passable = np.array([[1, 0, 0], [0, 1, 0], [0, 1, 1]], dtype=bool)
    seeds = np.zeros_like(passable)
    seeds[2, 2] = True
    out = reachable_from(passable, seeds)
    # (0, 0) touches the rest only diagonally: no corner cutting, so it is not reachable.
    assert out.tolist() == [[False, False, False], [False, True, False], [False, True, True]]


def test_line_of_sight_blocked_by_a_wall() -> None:
    hm = np.zeros((5 * P, 10 * P), np.float32)
    means = np.zeros((5, 10))
    target = np.array([[8.25 * 0.5, 2.25 * 0.5, 0.1]])  # in cell (2, 8)
    vps = np.array([[2, 3]])
    assert visible_viewpoints(hm, means, P, 0.5, vps, target).all()
    hm[:, 5 * P : 5 * P + 2] = 1.0  # a wall across the ray
    assert not visible_viewpoints(hm, means, P, 0.5, vps, target).any()
    hm[:, 5 * P : 5 * P + 2] = 0.2  # a low wall: the 0.4 m camera sees over it
    assert visible_viewpoints(hm, means, P, 0.5, vps, target).all()
    far = np.array([[2, 0]])  # 4 m away: out of range
    hm[:] = 0
    assert not visible_viewpoints(hm, means, P, 0.5, far, target).any()
