"""The step kernels of the mission loop give bit-identical results to the numpy reference.

``World.advance``'s step kernel (completions and the visibility lookup in one call, then the
points), ``fold_step`` with ``TeamMap.record_moves`` (visits and bumps) and
``TeamMap.mark_blocked``, the bucket-queue distance map and the classifier's paths are run
with the kernels and under ``jit.numpy_only()`` on the same inputs; every output array, the
map's grids and counters and the world's state are compared byte for byte.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pytest

from usarteam.control.mission import fold_step, new_team_map
from usarteam.mapping import TeamMap, grid
from usarteam.perception.terrain import classify_terrain
from usarteam.scene import generate_scene
from usarteam.world import World, WorldConfig, jit
from usarteam.world.types import DepthScan

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")

_OBS_FIELDS = ("robot", "row", "col", "cls", "n_points", "slope_deg", "step_m", "height_m")


def _fold_digest(scene, n_robots: int, steps: int, config: WorldConfig) -> tuple[str, tuple]:
    """Random primitives (bumps and tags included) through the world and fold_step: a digest
    of everything, and the visibility cache's counters."""
    world = World(scene, n_robots, config, seed=5)
    first = world.reset(seed=5)
    tmap = new_team_map(scene, n_robots)
    tmap.update(classify_terrain(first.scan, scene.shape, scene.cell_size_m))
    rng = np.random.default_rng(2)
    h = hashlib.sha256()
    for _ in range(steps):
        idle = world.idle_robots()
        prims = rng.choice(np.array([2, 2, 2, 3, 0, 1, 4, 5]), idle.size)
        try:
            world.command_many(idle, prims)
        except ValueError:  # a TAG facing off the grid
            world.command_many(idle, np.where(prims == 4, 5, prims))
        env_before = world.env_collisions.copy()
        res = world.advance()
        terrain, moved = fold_step(world, tmap, res, env_before)
        for f in _OBS_FIELDS:
            h.update(getattr(terrain, f).tobytes())
        for a in (moved, res.robots, res.primitives, res.collided, res.scan.points_m):
            h.update(np.ascontiguousarray(a).tobytes())
        for a in (res.scan.robot, res.scan.sensor, res.scan.counts):
            h.update(a.tobytes() + str(a.dtype).encode())
        h.update(str(tmap.version).encode())
    state = world.get_state()
    for key in ("rows", "cols", "headings", "collisions", "env_collisions", "ins_err"):
        h.update(state[key].tobytes())
    h.update(repr(world.tags).encode() + repr(world.events).encode())
    h.update(tmap.digest().encode() + repr(tmap.tags).encode())
    return h.hexdigest(), (world.depth_sensors.cache_hits, world.depth_sensors.cache_misses)


@pytest.mark.parametrize(
    "config",
    [
        WorldConfig(record_events=True),
        WorldConfig(depth=replace(WorldConfig().depth, visibility_cache_poses=0)),
        WorldConfig(depth=replace(WorldConfig().depth, visibility_cache_poses=2)),
        WorldConfig(ins_xy_noise_m=0.02, ins_heading_noise_rad=0.01),
        WorldConfig(depth=replace(WorldConfig().depth, range_noise_m=0.0)),
    ],
    ids=["events", "no-visibility-cache", "tiny-visibility-cache", "ins-noise", "no-range-noise"],
)
def test_fold_step_with_kernels_equals_numpy(config: WorldConfig) -> None:
    scene = generate_scene(150.0, 3, seed=21, name="fold-check")
    with_kernels, counters = _fold_digest(scene, 3, 150, config)
    with jit.numpy_only():
        reference, ref_counters = _fold_digest(scene, 3, 150, config)
    assert with_kernels == reference
    if config.depth.visibility_cache_poses != 2:
        # (A cache too small for one scan's poses forgets them at other moments in the two
        # implementations: the same samples, other counts.)
        assert counters == ref_counters


def _read_only(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


def _map_after(ops) -> TeamMap:
    tmap = TeamMap((6, 7), 3)
    for name, args in ops:
        getattr(tmap, name)(*args)
    return tmap


def test_mark_blocked_and_record_moves_kernels_equal_numpy() -> None:
    rng = np.random.default_rng(4)
    ops = []
    for _ in range(60):
        k = int(rng.integers(1, 4))
        robots = rng.integers(0, 3, k)
        rows = rng.integers(-1, 7, k)  # some off the grid: ignored
        cols = rng.integers(-1, 8, k)
        ops.append(("mark_blocked", (robots, rows, cols)))
        prims = rng.integers(0, 6, 3)
        collided = rng.random(3) < 0.3
        rows_all, cols_all = rng.integers(1, 5, 3), rng.integers(1, 6, 3)
        env_now = rng.integers(0, 3, 3)
        heads = rng.integers(0, 8, 3)
        # The world hands out read-only views of its rows, cols, headings and counters.
        state = [_read_only(a) for a in (rows_all, cols_all, heads, env_now)]
        args = (np.arange(3), prims, collided, *state, np.zeros(3, np.int64))
        ops.append(("record_moves", args))
        if rng.random() < 0.1:
            ops.append(("mark_victim", (int(rng.integers(0, 6)), int(rng.integers(0, 7)))))
    got = _map_after(ops)
    with jit.numpy_only():
        ref = _map_after(ops)
    assert got.digest() == ref.digest()
    assert got.version == ref.version
    cap = TeamMap((2, 2), 1, config=replace(TeamMap((1, 1), 1).config, vote_cap=100))
    cap.votes[:] = 99
    cap.mark_blocked(np.array([0]), np.array([1]), np.array([1]))
    assert cap.votes[2].max() == 100  # the whole obstacle plane is capped, as numpy does


def test_bucket_distance_map_equals_scipy_on_real_costs() -> None:
    rng = np.random.default_rng(8)
    for it in range(60):
        h, w = (int(v) for v in rng.integers(3, 30, 2))
        passable = rng.random((h, w)) < rng.uniform(0.4, 0.95)
        if it % 3 == 0:
            cost = rng.uniform(0.3, 3.0, (h, w))
        elif it % 3 == 1:
            cost = np.round(rng.uniform(0.5, 6.0, (h, w)), 1)
        else:  # zero-cost cells: the kernel steps aside for scipy
            cost = rng.uniform(0.0, 1.0, (h, w))
            cost[rng.random((h, w)) < 0.2] = 0.0
        sources = rng.random((h, w)) < 0.05
        for strict in (False, True):
            got = grid.distance_map(sources, passable, cost, strict_corners=strict)
            with jit.numpy_only():
                ref = grid.distance_map(sources, passable, cost, strict_corners=strict)
            assert got.tobytes() == ref.tobytes()


def test_classifier_paths_equal_numpy_for_unsorted_and_int64_robots() -> None:
    scene = generate_scene(150.0, 2, seed=13, name="clf-check")
    world = World(scene, 2, seed=1)
    scan = world.reset(seed=1).scan
    order = np.random.default_rng(0).permutation(scan.points_m.shape[0])
    variants = [
        DepthScan(scan.points_m[order], scan.robot[order], scan.sensor[order]),  # no counts
        DepthScan(scan.points_m, scan.robot, scan.sensor, scan.counts[::-1].copy()),  # wrong
        DepthScan(scan.points_m, scan.robot.astype(np.int64), scan.sensor, scan.counts),
    ]
    for v in variants:
        got = classify_terrain(v, scene.shape, scene.cell_size_m, n_robots=2)
        with jit.numpy_only():
            ref = classify_terrain(v, scene.shape, scene.cell_size_m, n_robots=2)
        for f in _OBS_FIELDS:
            a, b = getattr(got, f), getattr(ref, f)
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    with pytest.raises(ValueError, match="robot indices"):
        classify_terrain(scan, scene.shape, scene.cell_size_m, n_robots=1)


def test_scan_from_keeps_the_robot_dtype() -> None:
    scene = generate_scene(150.0, 2, seed=13, name="dtype-check")
    world = World(scene, 2, seed=1)
    world.reset(seed=1)
    depth = world.depth_sensors
    pixel, origin = depth.origins(world.rows, world.cols)
    out = []
    for ctx in (jit.numpy_only, None):
        rng = np.random.default_rng(3)
        robots = np.array([0, 1], dtype=np.int64)
        if ctx is None:
            out.append(depth.scan_from(pixel, origin, world.headings.copy(), robots, rng))
        else:
            with ctx():
                out.append(depth.scan_from(pixel, origin, world.headings.copy(), robots, rng))
    assert out[0].robot.dtype == out[1].robot.dtype == np.int64
    for f in ("points_m", "robot", "sensor", "counts"):
        assert getattr(out[0], f).tobytes() == getattr(out[1], f).tobytes()
