"""Depth sensors: line of sight, accuracy, coverage per cell, batching, noise."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from helpers_world import cell_counts, make_scene, walled_scene
from usarteam.scene.cells import Heading
from usarteam.world import DepthSensorConfig, World, WorldConfig

EXACT = WorldConfig(depth=DepthSensorConfig(range_noise_m=0.0))


def pixel_heights(scene, points_m: np.ndarray) -> np.ndarray:
    px = scene.cell_size_m / scene.px_per_cell
    r = np.floor(points_m[:, 1] / px).astype(int)
    c = np.floor(points_m[:, 0] / px).astype(int)
    return scene.heightmap_m[r, c]


def test_wall_hides_what_is_behind_it_and_floor_in_front_is_seen() -> None:
    # Robot at (6, 3) facing east; a 1 m wall across cols 6 for rows 3..9.
    scene = walled_scene(14, 14, starts=[(6, 3, int(Heading.E))], boxes=[(3, 6, 10, 7, 1.0)])
    w = World(scene, 1, EXACT, seed=0)
    scan = w.reset().scan
    counts = cell_counts(scan.points_m, scene.shape, scene.cell_size_m)
    # Floor right in front, and the wall's face, are seen.
    assert counts[6, 4] >= 4 and counts[6, 5] >= 4
    assert counts[5:8, 6].min() >= 1
    # Nothing of the floor behind the wall (cols 7.. within the wall's shadow).
    assert counts[5:8, 7:10].sum() == 0
    cell_r = np.floor(scan.points_m[:, 1] / 0.5).astype(int)
    cell_c = np.floor(scan.points_m[:, 0] / 0.5).astype(int)
    wall = scan.points_m[(cell_c == 6) & (cell_r >= 3) & (cell_r < 10)]
    assert np.allclose(wall[:, 2], 1.0)


def test_points_lie_on_the_heightmap() -> None:
    scene = walled_scene(
        16, 16, starts=[(8, 8, 1)], boxes=[(4, 10, 6, 12, 0.3)], ramps=[(10, 3, 12, 8, 0.3)]
    )
    exact = World(scene, 1, EXACT, seed=0).reset().scan
    # Noise-free points are the surface at pixel centres.
    assert np.allclose(exact.points_m[:, 2], pixel_heights(scene, exact.points_m), atol=1e-6)
    noisy = World(scene, 1, seed=0).reset().scan
    # Noise is drawn after the visibility test: same points, displaced along their beams.
    assert noisy.points_m.shape == exact.points_m.shape
    err = np.linalg.norm(noisy.points_m - exact.points_m, axis=1)
    sigma = DepthSensorConfig().range_noise_m
    assert 0.5 * sigma < err.mean() < 1.2 * sigma
    assert err.max() < 6 * sigma


def test_every_cell_in_view_within_2_5_m_gets_several_points() -> None:
    scene = make_scene(24, 24, starts=[(12, 12, 0)])
    for heading in range(8):
        scene_h = make_scene(24, 24, starts=[(12, 12, heading)])
        scan = World(scene_h, 1, EXACT, seed=0).reset().scan
        counts = cell_counts(scan.points_m, scene.shape, scene.cell_size_m)
        rr, cc = np.mgrid[0:24, 0:24]
        dist = np.hypot(rr - 12, cc - 12) * scene.cell_size_m
        ring = (dist <= 2.5) & (dist > 0)
        assert counts[ring].min() >= 4, heading
        assert np.median(counts[ring]) >= 6
        assert counts[12, 12] == 0  # the robot's own footprint is not sensed
        assert counts[dist > 3.3].sum() == 0  # range


def test_sensor_ids_match_directions() -> None:
    scene = make_scene(24, 24, starts=[(12, 12, int(Heading.N))])
    scan = World(scene, 1, EXACT, seed=0).reset().scan
    rel = scan.points_m[:, :2] - np.array([6.25, 6.25], dtype=np.float32)
    ang = np.degrees(np.arctan2(-rel[:, 1], rel[:, 0]))  # map angle, north up
    expected = {0: 90.0, 1: 180.0, 2: 0.0, 3: -90.0}  # front, left, right, back facing north
    for sensor, centre in expected.items():
        a = ang[scan.sensor == sensor]
        diff = (a - centre + 180.0) % 360.0 - 180.0
        assert a.size > 100
        assert np.abs(diff).max() <= 45.0 + 8.0  # pixel rounding near the robot


def test_batch_scan_equals_individual_scans_and_is_grouped() -> None:
    starts = [(3, 3, 0), (6, 9, 3), (10, 4, 6), (12, 12, 5)]
    scene = walled_scene(16, 16, starts=starts, boxes=[(7, 5, 9, 6, 1.0)])
    w = World(scene, 4, EXACT, seed=0)
    batch = w.scan(np.arange(4))
    assert batch.counts is not None
    assert batch.counts.sum() == batch.points_m.shape[0]
    assert np.all(np.diff(batch.robot) >= 0)
    parts = np.split(batch.points_m, np.cumsum(batch.counts)[:-1])
    for r in range(4):
        single = w.scan(np.array([r]))
        assert np.array_equal(single.points_m, parts[r])
        assert np.array_equal(single.sensor, batch.sensor[batch.robot == r])
    assert batch.points_m.dtype == np.float32
    assert batch.robot.dtype == np.int32 and batch.sensor.dtype == np.uint8


def test_scan_at_scene_border_has_no_points_outside() -> None:
    scene = make_scene(6, 6, starts=[(0, 0, int(Heading.SW))])  # no border wall
    scan = World(scene, 1, EXACT, seed=0).reset().scan
    assert scan.points_m.shape[0] > 50
    assert (scan.points_m[:, :2] >= 0).all() and (scan.points_m[:, :2] <= 3.0).all()


def test_ins_noise_moves_points_rigidly_per_robot() -> None:
    scene = make_scene(20, 20, starts=[(10, 10, 0)])
    exact = World(scene, 1, EXACT, seed=0).reset().scan
    cfg = WorldConfig(ins_xy_noise_m=0.05, depth=DepthSensorConfig(range_noise_m=0.0))
    world = World(scene, 1, cfg, seed=3)
    moved = world.reset().scan
    shift = moved.points_m - exact.points_m
    assert np.allclose(shift, shift[0], atol=1e-5)  # one rigid shift for the robot
    assert np.abs(shift[0, :2]).max() > 1e-4
    assert shift[0, 2] == pytest.approx(0.0)
    # The map points and the INS reading agree.
    x, y, _ = world.ins_pose(0)
    assert (x - 5.25, y - 5.25) == pytest.approx((shift[0, 0], shift[0, 1]), abs=1e-5)


def test_climbing_robot_sensor_height_follows_the_ground() -> None:
    scene = walled_scene(14, 14, starts=[(6, 6, 0)], boxes=[(5, 5, 8, 8, 0.3)])
    scan = World(scene, 1, EXACT, seed=0).reset().scan
    counts = cell_counts(scan.points_m, scene.shape, scene.cell_size_m)
    # From the top of a 0.3 m box the robot sees the neighbouring box cells ...
    assert counts[6, 7] >= 4
    # ... and the floor beyond the box edge only from some distance on.
    top = scan.points_m[np.isclose(scan.points_m[:, 2], 0.3)]
    assert top.shape[0] > 20


def test_visibility_cache_gives_identical_scans() -> None:
    starts = [(3, 3, 0), (6, 9, 3), (10, 4, 6), (12, 12, 5)]
    scene = walled_scene(
        16, 16, starts=starts, boxes=[(7, 5, 9, 6, 1.0)], ramps=[(2, 8, 4, 12, 0.3)]
    )
    cached = World(scene, 4, seed=5)
    small = World(scene, 4, WorldConfig(depth=DepthSensorConfig(visibility_cache_poses=3)), seed=5)
    plain = World(scene, 4, WorldConfig(depth=DepthSensorConfig(visibility_cache_poses=0)), seed=5)
    rng = np.random.default_rng(0)
    for _ in range(60):
        prims = rng.integers(0, 4, size=4)
        scans = []
        for w in (cached, small, plain):
            for r in w.idle_robots():
                w.command(int(r), int(prims[r]))
            scans.append(w.advance().scan)
        for other in scans[1:]:
            assert np.array_equal(scans[0].points_m, other.points_m)
            assert np.array_equal(scans[0].sensor, other.sensor)
            assert np.array_equal(scans[0].counts, other.counts)
    sensors = cached.depth_sensors
    assert sensors.cache_hits > 0 and sensors.cache_misses > 0
    assert len(small.depth_sensors._cache) <= 3


def test_noise_table_drawn_as_read_gives_make_noise_tables_values() -> None:
    """The world's range-noise table, drawn in pieces as windows reach past what is drawn,
    holds the values of one ``make_noise_table`` draw (kernels on and off)."""
    from usarteam.world import jit
    from usarteam.world.sensors import NoiseTable, make_noise_table

    for on in (True, False):
        with jit.numpy_only() if not on else contextlib.nullcontext():
            for seed in (0, 7, 123456789):
                ref = make_noise_table(np.random.default_rng(seed), 1 << 14)
                table = NoiseTable(seed, 1 << 14, out=np.full(1 << 14, 9.0, np.float32))
                rng = np.random.default_rng(seed)
                ends = [*rng.integers(1, 1 << 14, size=6).tolist(), 1 << 14, 1 << 14]
                for end in ends:
                    got = table.upto(end)
                    np.testing.assert_array_equal(got[:end], ref[:end])
                np.testing.assert_array_equal(table.values, ref)
