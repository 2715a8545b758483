"""Terrain classification by plane fit: synthetic surfaces, noise, batching, real scans."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from usarteam.perception import (
    DEFAULT_PLANE_FIT,
    PlaneFitConfig,
    TerrainClassifier,
    TerrainObservation,
    classify_terrain,
    fit_cell_planes,
)
from usarteam.scene.cells import CellClass
from usarteam.world.types import DepthScan

CELL_M = 0.5
SHAPE = (12, 12)

Surface = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _scan_of(
    surface: Surface,
    cells: list[tuple[int, int]],
    rng: np.random.Generator,
    *,
    per_cell: int = 12,
    noise_m: float = 0.0,
    robot: int = 0,
) -> DepthScan:
    """Points sampled uniformly in each listed cell, on ``surface``, with vertical noise."""
    xs, ys = [], []
    for r, c in cells:
        xs.append((c + rng.random(per_cell)) * CELL_M)
        ys.append((r + rng.random(per_cell)) * CELL_M)
    x = np.concatenate(xs)
    y = np.concatenate(ys)
    z = surface(x, y) + rng.normal(0.0, noise_m, x.size) if noise_m else surface(x, y)
    pts = np.stack([x, y, z], axis=1).astype(np.float32)
    return DepthScan(pts, np.full(x.size, robot, np.int32), np.zeros(x.size, np.uint8))


def _flat(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.zeros_like(x)


def _ramp(deg: float, x0: float = 0.0) -> Surface:
    return lambda x, y: np.tan(np.radians(deg)) * (x - x0)


def _single_class(scan: DepthScan) -> int:
    obs = classify_terrain(scan, SHAPE, CELL_M)
    assert len(obs) == 1
    return int(obs.cls[0])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def test_flat_floor_is_open(rng: np.random.Generator) -> None:
    assert _single_class(_scan_of(_flat, [(3, 3)], rng)) == CellClass.OPEN


def test_fifteen_degree_ramp_is_climbable(rng: np.random.Generator) -> None:
    # Cell (3, 3) spans x in [1.5, 2.0); start the ramp there so the height stays low.
    scan = _scan_of(_ramp(15.0, x0=1.5), [(3, 3)], rng)
    obs = classify_terrain(scan, SHAPE, CELL_M)
    assert obs.cls.tolist() == [CellClass.CLIMBABLE]
    assert obs.slope_deg[0] == pytest.approx(15.0, abs=0.2)


def test_forty_five_degree_slope_is_non_climbable(rng: np.random.Generator) -> None:
    scan = _scan_of(_ramp(45.0, x0=1.5), [(3, 3)], rng)
    obs = classify_terrain(scan, SHAPE, CELL_M)
    assert obs.cls.tolist() == [CellClass.NON_CLIMBABLE]
    assert obs.slope_deg[0] == pytest.approx(45.0, abs=0.5)


def test_box_edge_through_cell_is_non_climbable(rng: np.random.Generator) -> None:
    # A 0.3 m box whose edge runs through the middle of cell (3, 3): a step, not a slope.
    def box(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.where(x >= 1.75, 0.3, 0.0)

    obs = classify_terrain(_scan_of(box, [(3, 3)], rng), SHAPE, CELL_M)
    assert obs.cls.tolist() == [CellClass.NON_CLIMBABLE]
    assert obs.step_m[0] > 0.16


def test_low_step_is_climbable_and_high_top_is_non_climbable(rng: np.random.Generator) -> None:
    def ledge(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.where(x >= 1.75, 0.08, 0.0)

    assert _single_class(_scan_of(ledge, [(3, 3)], rng)) == CellClass.CLIMBABLE

    def table_top(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.full_like(x, 0.7)

    # Flat but 0.7 m above the floor: the robot cannot be there.
    assert _single_class(_scan_of(table_top, [(3, 3)], rng)) == CellClass.NON_CLIMBABLE


@pytest.mark.parametrize("method", ["range", "rms"])
def test_noise_robustness(rng: np.random.Generator, method: str) -> None:
    """Noisy flat floor stays open, a noisy 15 deg ramp climbable, over many cells."""
    fit = PlaneFitConfig(step_method=method)
    cells = [(r, c) for r in range(2, 10) for c in range(2, 10)]
    flat = classify_terrain(
        _scan_of(_flat, cells, rng, per_cell=8, noise_m=0.003), SHAPE, CELL_M, fit=fit
    )
    assert len(flat) >= 0.95 * len(cells)
    assert np.mean(flat.cls == CellClass.OPEN) >= 0.98
    ramp_cells = [(r, 4) for r in range(12)]
    ramp = classify_terrain(
        _scan_of(_ramp(15.0, x0=2.0), ramp_cells, rng, per_cell=8, noise_m=0.003),
        SHAPE,
        CELL_M,
        fit=fit,
    )
    assert np.mean(ramp.cls == CellClass.CLIMBABLE) >= 0.9
    assert np.allclose(ramp.slope_deg, 15.0, atol=1.5)


def test_too_few_points_and_collinear_points_are_unobserved(rng: np.random.Generator) -> None:
    few = _scan_of(_flat, [(3, 3)], rng, per_cell=3)
    assert len(classify_terrain(few, SHAPE, CELL_M)) == 0
    # ... unless they are higher than a robot can climb (the front edge of a wall).
    wall = _scan_of(lambda x, y: np.full_like(x, 2.0), [(3, 3)], rng, per_cell=2)
    obs = classify_terrain(wall, SHAPE, CELL_M)
    assert obs.cls.tolist() == [CellClass.NON_CLIMBABLE] and np.isnan(obs.slope_deg[0])
    # Eight points on one line: the tilt across it is unknown.
    x = np.linspace(1.55, 1.95, 8)
    pts = np.stack([x, np.full(8, 1.7), np.zeros(8)], axis=1).astype(np.float32)
    line = DepthScan(pts, np.zeros(8, np.int32), np.zeros(8, np.uint8))
    assert len(classify_terrain(line, SHAPE, CELL_M)) == 0


def test_points_outside_grid_and_nan_are_ignored(rng: np.random.Generator) -> None:
    scan = _scan_of(_flat, [(3, 3)], rng)
    bad = np.array([[-1.0, 1.0, 0.0], [1.0, 99.0, 0.0], [np.nan, 1.0, 0.0], [1.6, 1.6, np.nan]])
    pts = np.concatenate([scan.points_m, bad.astype(np.float32)])
    robot = np.zeros(len(pts), np.int32)
    obs = classify_terrain(DepthScan(pts, robot, np.zeros(len(pts), np.uint8)), SHAPE, CELL_M)
    assert obs.row.tolist() == [3] and obs.col.tolist() == [3]
    assert obs.n_points.tolist() == [12]


def test_many_robots_batched_equals_one_by_one(rng: np.random.Generator) -> None:
    """One scan holding several robots gives exactly the per-robot results, robots apart."""

    def bumpy(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return 0.05 * np.sin(3 * x) + np.where((x > 3.0) & (y > 2.0), 0.25, 0.0)

    cells = [(r, c) for r in range(1, 11) for c in range(1, 11)]
    scans = [_scan_of(bumpy, cells, rng, per_cell=7, robot=i) for i in (0, 2, 3)]
    # Robot 0 and 2 share cells (every robot sees the same cells): kept apart per robot.
    batched = DepthScan(
        np.concatenate([s.points_m for s in scans]),
        np.concatenate([s.robot for s in scans]),
        np.concatenate([s.sensor for s in scans]),
    )
    together = classify_terrain(batched, SHAPE, CELL_M)
    apart = [classify_terrain(s, SHAPE, CELL_M) for s in scans]
    for field in ("robot", "row", "col", "cls", "n_points"):
        expect = np.concatenate([getattr(o, field) for o in apart])
        np.testing.assert_array_equal(getattr(together, field), expect)
    np.testing.assert_allclose(
        together.slope_deg, np.concatenate([o.slope_deg for o in apart]), atol=1e-3
    )
    # With the world's per-robot point counts (a faster path) the result is the same.
    with_counts = DepthScan(
        batched.points_m,
        batched.robot,
        batched.sensor,
        counts=np.array([len(s.robot) for s in scans], dtype=np.int64),
    )
    counted = classify_terrain(with_counts, SHAPE, CELL_M)
    for field in ("robot", "row", "col", "cls", "n_points"):
        np.testing.assert_array_equal(getattr(counted, field), getattr(together, field))
    # Shuffled point order (robots interleaved) gives the same observation.
    perm = rng.permutation(len(batched.robot))
    shuffled = DepthScan(batched.points_m[perm], batched.robot[perm], batched.sensor[perm])
    again = classify_terrain(shuffled, SHAPE, CELL_M)
    for field in ("robot", "row", "col", "cls", "n_points"):
        np.testing.assert_array_equal(getattr(again, field), getattr(together, field))


def test_fast_path_matches_reference_fit(rng: np.random.Generator) -> None:
    """TerrainClassifier (sparse product, windows) equals fit_cell_planes (bincount)."""
    cells = [(r, c) for r in range(12) for c in range(12)]
    scan = _scan_of(_ramp(12.0), cells, rng, per_cell=6, noise_m=0.002)
    obs = TerrainClassifier(SHAPE, CELL_M).classify(scan)
    fitted = np.isfinite(obs.slope_deg)  # others: no plane (few or collinear points), but tall
    assert (obs.cls[~fitted] == CellClass.NON_CLIMBABLE).all()
    assert (obs.height_m[~fitted] > 0.4).all()
    obs = TerrainObservation(*(getattr(obs, f)[fitted] for f in obs.__dataclass_fields__))
    x, y = scan.points_m[:, 0].astype(float), scan.points_m[:, 1].astype(float)
    col, row = np.floor(x / CELL_M).astype(int), np.floor(y / CELL_M).astype(int)
    ref = fit_cell_planes(
        x - (col + 0.5) * CELL_M,
        y - (row + 0.5) * CELL_M,
        scan.points_m[:, 2],
        row * SHAPE[1] + col,
        SHAPE[0] * SHAPE[1],
        min_points=4,
    )
    np.testing.assert_array_equal(obs.row * SHAPE[1] + obs.col, ref.group)
    np.testing.assert_allclose(obs.slope_deg, ref.slope_deg, atol=1e-2)
    np.testing.assert_allclose(obs.step_m, ref.step_m, atol=2e-3)
    np.testing.assert_allclose(obs.height_m, ref.height_m, atol=1e-4)


def test_empty_scan_and_bad_arguments() -> None:
    empty = DepthScan(np.zeros((0, 3), np.float32), np.zeros(0, np.int32), np.zeros(0, np.uint8))
    obs = classify_terrain(empty, SHAPE, CELL_M)
    assert isinstance(obs, TerrainObservation) and len(obs) == 0
    with pytest.raises(ValueError, match="min_points"):
        classify_terrain(empty, SHAPE, CELL_M, min_points=2)
    with pytest.raises(ValueError, match="cell_size_m"):
        classify_terrain(empty, SHAPE, 0.0)
    bad = DepthScan(np.zeros((4, 2), np.float32), np.zeros(4, np.int32), np.zeros(4, np.uint8))
    with pytest.raises(ValueError, match=r"\[N, 3\]"):
        classify_terrain(bad, SHAPE, CELL_M)


def test_agreement_with_ground_truth_on_a_generated_scene() -> None:
    """Robots explore a small generated scene (descending the multi-source distance map of the
    frontiers); the merged map agrees with the ground truth on the observed cells."""
    from usarteam.mapping import TeamMap, next_steps_towards
    from usarteam.scene import HEADING_DELTAS, builtin_scene
    from usarteam.world import Primitive, World, WorldConfig

    scene = builtin_scene("cluttered-96", seed=3)
    n = 4
    world = World(scene, n, WorldConfig(), seed=3)
    team = TeamMap(scene.shape, n, scene.region)
    team.update(classify_terrain(world.reset().scan, scene.shape, scene.cell_size_m))
    team.mark_visited(np.arange(n), world.rows, world.cols)
    for _ in range(300):
        idle = world.idle_robots()
        if idle.size:
            dist = team.distance_map(team.frontiers())
            rows, cols = world.rows[idle], world.cols[idle]
            nr, nc = next_steps_towards(dist, rows, cols, team.traversable())
            for r, r1, c1, r0, c0 in zip(idle, nr, nc, rows, cols, strict=True):
                want = (int(r1 - r0), int(c1 - c0))
                heading = int(world.headings[r])
                if want == (0, 0):
                    world.command(int(r), Primitive.STANDBY)
                elif tuple(HEADING_DELTAS[heading]) == want:
                    world.command(int(r), Primitive.FORWARD)
                else:
                    world.command(int(r), Primitive.ROTATE_LEFT)
        step = world.advance()
        team.update(classify_terrain(step.scan, scene.shape, scene.cell_size_m))
        team.mark_visited(step.robots, world.rows[step.robots], world.cols[step.robots])
    known = team.known & (team.votes.sum(axis=0) > 0)
    assert team.coverage(scene.accessible) >= 0.5
    agreement = float((team.merged[known] == scene.terrain[known]).mean())
    assert agreement >= 0.95


def test_documented_thresholds_match_the_shared_rule() -> None:
    """The threshold tables in the module docstring and docs/perception.md are the real ones."""
    import re
    from dataclasses import fields
    from pathlib import Path

    import usarteam.perception.terrain as terrain
    from usarteam.scene.traversability import DEFAULT_THRESHOLDS

    doc = Path(__file__).resolve().parents[1] / "docs" / "perception.md"
    for text in (terrain.__doc__ or "", doc.read_text(encoding="utf-8")):
        for f in fields(DEFAULT_THRESHOLDS):
            match = re.search(rf"``?{f.name}``?\s*\|?\s*([0-9.]+)", text)
            assert match, f"{f.name} missing from a threshold table"
            assert float(match.group(1)) == getattr(DEFAULT_THRESHOLDS, f.name), f.name


@pytest.mark.parametrize("dtype", [np.float32, np.float64])  # the numba path and numpy's
def test_few_points_slope_rule_drops_steep_low_fits_only(
    rng: np.random.Generator, dtype: type
) -> None:
    """A plane of 35 degrees through a few low points (rubble) casts no vote; with more
    points, a higher mean, a slope above ``few_points_slope_deg`` or the rule off
    (``min_points_slope=4``) the slope still makes it NON_CLIMBABLE."""

    def tilted(mean_m: float, deg: float = 35.0) -> Surface:
        return lambda x, y: mean_m + np.tan(np.radians(deg)) * (x - 1.75)

    def classes(scan: DepthScan, fit: PlaneFitConfig = DEFAULT_PLANE_FIT) -> list[int]:
        pts = scan.points_m.astype(dtype)
        obs = classify_terrain(DepthScan(pts, scan.robot, scan.sensor), SHAPE, CELL_M, fit=fit)
        return obs.cls.tolist()

    low4 = _scan_of(tilted(0.08), [(3, 3)], rng, per_cell=4)
    assert classes(low4) == []
    assert classes(low4, PlaneFitConfig(min_points_slope=4)) == [CellClass.NON_CLIMBABLE]
    low6 = _scan_of(tilted(0.08), [(3, 3)], rng, per_cell=6)
    assert classes(low6) == [CellClass.NON_CLIMBABLE]
    high4 = _scan_of(tilted(0.3), [(3, 3)], rng, per_cell=4)
    assert classes(high4) == [CellClass.NON_CLIMBABLE]
    steep4 = _scan_of(tilted(0.08, deg=45.0), [(3, 3)], rng, per_cell=4)
    assert classes(steep4) == [CellClass.NON_CLIMBABLE]
    assert classes(steep4, PlaneFitConfig(few_points_slope_deg=50.0)) == []
    with pytest.raises(ValueError, match="min_points_slope"):
        classes(low4, PlaneFitConfig(min_points_slope=-1))
