"""The numba kernels give bit-identical results to the numpy reference (``usarteam.world.jit``).

Every hot path with a kernel (world steps and depth scans, the plane-fit classification, the
team-map merge, frontiers, distance maps, next steps) is run on the same inputs with the
kernels and under ``jit.numpy_only()``, and the outputs are compared byte for byte.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pytest

from usarteam.control.mission import new_team_map
from usarteam.mapping import grid
from usarteam.perception.terrain import classify_terrain
from usarteam.scene import generate_scene
from usarteam.world import World, WorldConfig, jit

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")

_OBS_FIELDS = ("robot", "row", "col", "cls", "n_points", "slope_deg", "step_m", "height_m")


def _pipeline_digest(scene, n_robots: int, steps: int, config: WorldConfig) -> str:
    """Random primitives (all six) through world, classification and map; one digest."""
    world = World(scene, n_robots, config, seed=3)
    res = world.reset(seed=3)
    tmap = new_team_map(scene, n_robots)
    rng = np.random.default_rng(1)
    h = hashlib.sha256()
    for _ in range(steps):
        obs = classify_terrain(res.scan, scene.shape, scene.cell_size_m)
        for f in _OBS_FIELDS:
            h.update(getattr(obs, f).tobytes())
        tmap.update(obs)
        tmap.mark_visited(res.robots, world.rows[res.robots], world.cols[res.robots])
        frontier = tmap.frontiers()
        passable = tmap.traversable()
        passable[world.rows, world.cols] = True
        dist = tmap.distance_map(frontier, passable=passable)
        nxt = grid.next_steps_towards(dist, world.rows, world.cols, passable)
        for a in (frontier, dist, *nxt):
            h.update(a.tobytes())
        idle = world.idle_robots()
        prims = rng.integers(0, 6, idle.size)
        try:
            world.command_many(idle, prims)
        except ValueError:  # a TAG facing off the grid: no tag then
            world.command_many(idle, np.where(prims == 4, 5, prims))
        res = world.advance()
        for a in (res.robots, res.primitives, res.collided, res.scan.points_m, res.scan.robot):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(res.scan.sensor.tobytes() + res.scan.counts.tobytes())
    h.update(repr(world.tags).encode())
    h.update(repr(world.get_state()["collisions"]).encode())
    h.update(tmap.digest().encode())
    return h.hexdigest()


@pytest.mark.parametrize(
    "config",
    [
        WorldConfig(),
        WorldConfig(depth=replace(WorldConfig().depth, visibility_cache_poses=0)),
        WorldConfig(depth=replace(WorldConfig().depth, noise_table_size=0)),
        WorldConfig(depth=replace(WorldConfig().depth, visibility_cache_poses=3)),
        WorldConfig(ins_xy_noise_m=0.02, ins_heading_noise_rad=0.01),
    ],
    ids=["default", "no-visibility-cache", "fresh-noise", "tiny-visibility-cache", "ins-noise"],
)
def test_pipeline_with_kernels_equals_numpy(config: WorldConfig) -> None:
    scene = generate_scene(150.0, 2, seed=11, name="jit-check")
    with_kernels = _pipeline_digest(scene, 4, 250, config)
    with jit.numpy_only():
        assert not jit.enabled()
        reference = _pipeline_digest(scene, 4, 250, config)
    assert with_kernels == reference


def test_grid_kernels_equal_numpy_on_random_grids() -> None:
    rng = np.random.default_rng(0)
    for _ in range(40):
        h, w = (int(v) for v in rng.integers(3, 40, 2))
        cls = rng.integers(0, 5, (h, w)).astype(np.uint8)
        passable = rng.random((h, w)) < rng.uniform(0.3, 0.95)
        cost = np.where(rng.random((h, w)) < 0.3, 2.0, 1.0)
        sources = rng.random((h, w)) < 0.05
        rows, cols = rng.integers(0, h, 6), rng.integers(0, w, 6)
        for strict in (False, True):
            got = (
                grid.frontiers(cls),
                d := grid.distance_map(sources, passable, cost, strict_corners=strict),
                *grid.next_steps_towards(d, rows, cols, passable, strict_corners=strict),
            )
            with jit.numpy_only():
                ref = (
                    grid.frontiers(cls),
                    e := grid.distance_map(sources, passable, cost, strict_corners=strict),
                    *grid.next_steps_towards(e, rows, cols, passable, strict_corners=strict),
                )
            for a, b in zip(got, ref, strict=True):
                assert a.dtype == b.dtype and a.shape == b.shape
                assert a.tobytes() == b.tobytes()


def test_classify_falls_back_to_numpy_for_points_off_the_grid() -> None:
    scene = generate_scene(150.0, 2, seed=5, name="jit-off")
    world = World(scene, 2, seed=0)
    scan = world.reset(seed=0).scan
    pts = scan.points_m.copy()
    pts[::7, 0] = -1.0  # off the grid: dropped
    pts[3, 2] = np.nan  # not finite: dropped
    bad = replace(scan, points_m=pts)
    got = classify_terrain(bad, scene.shape, scene.cell_size_m)
    with jit.numpy_only():
        ref = classify_terrain(bad, scene.shape, scene.cell_size_m)
    assert len(got) > 0
    for f in _OBS_FIELDS:
        assert getattr(got, f).tobytes() == getattr(ref, f).tobytes()
