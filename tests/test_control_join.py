"""Which sub-scenes Root is offered: the search left per region and the time a robot saves
by starting or joining one (``SemiConfig.join_gain_fraction``)."""

from __future__ import annotations

import numpy as np
import pytest

import usarteam.control.semi.allocation as semi
from usarteam.control.hierarchy import SHIELDED, HierarchyConfig
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.semi import SemiAutonomousController, SemiConfig, open_unknown_cells
from usarteam.scene import generate_scene


def _all_bound(config: SemiConfig, n_robots: int = 6) -> SemiAutonomousController:
    """A controller three seconds into a mission, every robot but 0 bound to a sub-scene
    with a frontier, so that none is free for robot 0."""
    scene = generate_scene(240, 4, seed=3)
    ctrl = SemiAutonomousController(config, tables=None)
    run_mission(scene, n_robots, ctrl, seed=0, config=MissionConfig(max_time_s=3.0))
    for m in ctrl.memory:
        m.assigned = None
    offered = [g for g, _ in ctrl.region_candidates(0)]
    regions = sorted({g for g in np.unique(ctrl.features.frontier_region) if g >= 0})
    for k, m in enumerate(ctrl.memory[1:]):
        m.assigned = int(regions[k % len(regions)])
    assert offered and all(key[0] == 1 for _, key in ctrl.region_candidates(0))
    return ctrl


def test_open_unknown_counts_what_a_frontier_borders():
    region = np.zeros((5, 8), dtype=np.int64)
    region[:, 4:] = 1
    unknown = np.zeros((5, 8), dtype=bool)
    frontier = np.zeros((5, 8), dtype=bool)
    frontier[0, 0] = True
    unknown[0:2, 1:3] = True  # 4 cells next to the frontier: the search left in region 0
    unknown[2, 2] = True  # joined to them through unknown cells of region 0
    unknown[4, 0] = True  # an enclosed pocket of region 0: no frontier borders it
    unknown[:, 6:] = True  # region 1: nobody sees into it yet
    out = open_unknown_cells(unknown, frontier, region, [0, 1], 3)
    assert out.tolist() == [5.0, 0.0, 0.0]
    frontier[2, 5] = True  # a frontier cell next to region 1's unknown through (2, 6)
    out = open_unknown_cells(unknown, frontier, region, [0, 1], 3)
    assert out.tolist() == [5.0, 10.0, 0.0]
    assert open_unknown_cells(unknown, frontier, region, [1], 3).tolist() == [0.0, 10.0, 0.0]


def test_join_gain_halves_with_a_second_robot_and_falls_with_the_distance():
    ctrl = _all_bound(SemiConfig(camera=False))
    f = ctrl.features
    regions = np.unique(f.frontier_region[f.frontier_region >= 0])
    dist = np.zeros(f.n_regions)
    none = np.zeros(f.n_regions, dtype=np.int64)
    alone = ctrl.join_gains(regions, dist, none)
    g = int(regions[np.argmax(alone[regions])])
    assert alone[g] > 0
    one = none.copy()
    one[g] = 1
    # One robot there already: the same finishing time, shared by two.
    assert ctrl.join_gains(regions, dist, one)[g] == pytest.approx(alone[g] / 2)
    far = dist.copy()
    far[g] = 7.0
    assert ctrl.join_gains(regions, far, one)[g] == pytest.approx((alone[g] - 7.0) / 2)
    # So far that the robot would arrive after the search is over: no gain.
    far[g] = alone[g] + 1.0
    assert ctrl.join_gains(regions, far, none)[g] < 0


def _config(fraction: float | None) -> SemiConfig:
    """``None``: the join_gain shield off."""
    if fraction is None:
        return SemiConfig(camera=False, hierarchy=HierarchyConfig(shields=SHIELDED - {"join_gain"}))
    return SemiConfig(camera=False, join_gain_fraction=fraction)


@pytest.mark.parametrize("fraction", [0.5, None])
def test_a_robot_joins_where_search_is_left(monkeypatch, fraction):
    ctrl = _all_bound(_config(fraction))
    nearest_first = [g for g, _ in ctrl.region_candidates(0)]
    near, far = nearest_first[0], nearest_first[-1]
    assert near != far

    def work(unknown, frontier, region, regions, n_regions):
        out = np.zeros(n_regions)
        out[far] = 5000.0  # everything left is in the farthest offered region
        return out

    monkeypatch.setattr(semi, "open_unknown_cells", work)
    offered = [g for g, _ in ctrl.region_candidates(0)]
    if fraction is None:
        assert offered == nearest_first  # the nearest, whatever is left there
    else:
        assert offered == [far]


@pytest.mark.parametrize("fraction", [0.5, None])
def test_the_larger_free_room_starts_first(monkeypatch, fraction):
    """Among free sub-scenes too: a far room with much left before a near one with little
    (longest first shortens the mission's last room)."""
    ctrl = _all_bound(_config(fraction))
    for m in ctrl.memory:
        m.assigned = None
    nearest_first = [g for g, _ in ctrl.region_candidates(0)]
    far = nearest_first[-1]

    def work(unknown, frontier, region, regions, n_regions):
        out = np.full(n_regions, 1.0)
        out[far] = 5000.0
        return out

    monkeypatch.setattr(semi, "open_unknown_cells", work)
    offered = [g for g, key in ctrl.region_candidates(0)]
    assert all(key[0] != 1 for _, key in ctrl.region_candidates(0))  # all free
    assert offered == ([far] if fraction is not None else nearest_first)


def test_join_gain_fraction_is_checked():
    with pytest.raises(ValueError, match=r"join_gain_fraction.*actual value: 1\.5"):
        SemiConfig(join_gain_fraction=1.5)
    assert SemiConfig(join_gain_fraction=0.0).join_gain_fraction == 0.0


def test_open_unknown_agrees_with_a_whole_grid_count():
    """Regions are counted on their bounding boxes; the same as labelling the whole grid."""
    from scipy import ndimage

    rng = np.random.default_rng(7)
    region = np.repeat(np.repeat(np.arange(6).reshape(2, 3), 9, axis=0), 11, axis=1)
    region[rng.random(region.shape) < 0.05] = -1  # walls
    for _ in range(5):
        unknown = rng.random(region.shape) < 0.55
        frontier = ~unknown & (rng.random(region.shape) < 0.1)
        touch = ndimage.binary_dilation(frontier, structure=np.ones((3, 3), bool))
        expected = np.zeros(7)
        for g in range(6):
            lab, _ = ndimage.label(unknown & (region == g))
            hit = np.unique(lab[touch & (lab > 0)])
            expected[g] = np.count_nonzero(np.isin(lab, hit[hit > 0]))
        got = open_unknown_cells(unknown, frontier, region, range(6), 7)
        assert got.tolist() == expected.tolist()
        assert got[:6].sum() > 0
