"""The controller's speed paths give exactly what the plain computations give.

Frames gathered lazily (rows only, coverage on the painted samples), graphs that keep their
edges, clusters labelled in one call, and feature grids taken over from the previous instant
are each checked against the straightforward computation on the same input.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from helpers_world import SKIN_RGB, walled_scene
from usarteam.control.features import CameraCoverage, TeamFeatures, _region_clusters
from usarteam.control.mission import new_team_map
from usarteam.mapping import GridGraph
from usarteam.perception import classify_terrain
from usarteam.scene import generate_scene
from usarteam.scene.cells import Heading
from usarteam.world import World
from usarteam.world.types import CameraFrame


def _frame() -> tuple[World, CameraFrame]:
    scene = walled_scene(12, 14, starts=[(6, 2, int(Heading.E))], patches=[(5, 6, 7, 7, SKIN_RGB)])
    world = World(scene, 1, seed=0)
    return world, world.render_camera(0)


def test_lazy_frame_rows_and_painted_samples_match_the_full_arrays() -> None:
    world, frame = _frame()
    painted = frame.painted
    assert painted is not None and int(painted.pixels.sum()) == 240 * 320
    assert painted.pixels.min() >= 1
    depth, points = frame.rows(100, 180)  # before the full arrays are gathered
    full = world.render_camera(0)
    assert np.array_equal(depth, full.depth_m[100:180])
    assert np.array_equal(points, full.points_m[100:180], equal_nan=True)
    # Every pixel shows one sample: its colours and world x, y are among the samples'.
    assert np.isin(full.rgb.reshape(-1, 3).view(np.dtype("V3")), painted.rgb.view("V3")).all()


def test_coverage_counted_on_samples_equals_counting_pixels() -> None:
    world, frame = _frame()
    shape = world.scene.shape
    interesting = np.ones(shape, dtype=bool)
    by_pixels = CameraCoverage(shape, world.scene.cell_size_m, looks=1, min_pixels=20)
    by_samples = CameraCoverage(shape, world.scene.cell_size_m, looks=1, min_pixels=20)
    by_pixels.record(interesting, 6, 2, int(Heading.E), frame.points_m)
    by_samples.record_frame(interesting, 6, 2, int(Heading.E), world.render_camera(0))
    assert by_pixels.covered.any()
    assert np.array_equal(by_pixels.covered, by_samples.covered)
    assert np.array_equal(by_pixels._looks, by_samples._looks)


def test_graph_with_the_same_passable_cells_equals_a_fresh_build() -> None:
    rng = np.random.default_rng(0)
    passable = rng.random((9, 11)) < 0.7
    graph = GridGraph(9, 11)
    graph.build(passable, np.ones((9, 11)))
    cost = np.where(rng.random((9, 11)) < 0.3, 2.0, 1.0)
    kept = graph.build(passable, cost)  # edges kept, weights recomputed
    fresh = GridGraph(9, 11).build(passable, cost)
    assert np.array_equal(kept.indptr, fresh.indptr)
    assert np.array_equal(kept.indices, fresh.indices)
    assert kept.data.tobytes() == fresh.data.tobytes()


def test_clusters_in_one_call_equal_labelling_each_region() -> None:
    rng = np.random.default_rng(1)
    mask = rng.random((30, 40)) < 0.3
    region = np.repeat(np.arange(40)[None, :] // 9, 30, axis=0) - 1  # regions -1..3
    labels, sizes, regs = _region_clusters(mask, region)
    offset = 0
    for g in np.unique(region[mask]):
        lab, k = ndimage.label(mask & (region == g), structure=np.ones((3, 3), bool))
        on = lab > 0
        assert np.array_equal(labels[on], lab[on] + offset)
        assert np.array_equal(sizes[offset : offset + k], np.bincount(lab[on])[1:])
        assert (regs[offset : offset + k] == g).all()
        offset += k
    assert offset == sizes.size and (labels[~mask] == 0).all()


def test_grids_taken_over_from_the_previous_instant_equal_fresh_ones() -> None:
    scene = generate_scene(120.0, 2, seed=3)
    tm = new_team_map(scene, 2)
    world = World(scene, 2, seed=0)
    first = world.reset(seed=0)
    tm.update(classify_terrain(first.scan, scene.shape, scene.cell_size_m, n_robots=2))
    rows, cols = world.rows.copy(), world.cols.copy()
    tm.mark_visited(np.array([0, 1]), rows, cols)
    feats = TeamFeatures(tm)
    feats.refresh(rows, cols, 0.0)
    before = feats.reachable_frontier, feats.clusters, feats.dist_to(int(rows[0] * tm.shape[1]))
    feats.refresh(rows, cols, 1.0)  # same map, same poses: taken over
    fresh = TeamFeatures(tm)
    fresh.refresh(rows, cols, 1.0)
    assert feats.reachable_frontier is before[0]
    assert np.array_equal(feats.reachable_frontier, fresh.reachable_frontier)
    assert np.array_equal(feats.frontier, fresh.frontier)
    for a, b in zip(feats.clusters, fresh.clusters, strict=True):
        assert np.array_equal(a, b)
    # The map changes within the next instant (the world advanced to the same time): what
    # was not asked for before the change is computed afresh.
    feats.refresh(rows, cols, 2.0)
    assert np.array_equal(feats.occupied, fresh.occupied)  # the instant's grids in use
    fr, fc = np.nonzero(fresh.frontier)
    tm.mark_visited(np.array([0]), fr[:1], fc[:1])  # a frontier cell stood on: no longer one
    feats.refresh(rows, cols, 2.0)
    fresh = TeamFeatures(tm)
    fresh.refresh(rows, cols, 2.0)
    assert np.array_equal(feats.frontier, fresh.frontier)
    assert np.array_equal(feats.reachable_frontier, fresh.reachable_frontier)
