"""Team coordination and navigation safeguards of the semi-autonomous controller: free
sub-scenes first, NG's masks, the planner's corner rule, the frontier a robot works on, what
counts as a stall, and the shipped model's NG on the commonest states."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.control.features import BLOCKED, FREE, ROBOT, FeatureConfig
from usarteam.control.hierarchy import (
    SHIELDED,
    TURN_LEFT,
    TURN_RIGHT,
    HierarchyConfig,
    RobotState,
)
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.mapping import GridGraph
from usarteam.scene import generate_scene
from usarteam.world.types import Primitive


def _started(
    config: SemiConfig, n_robots: int = 3, tables: str | None = "shipped"
) -> SemiAutonomousController:
    """A controller three seconds into a mission on a 4-sub-scene scene."""
    scene = generate_scene(240, 4, seed=3)
    ctrl = SemiAutonomousController(config, tables=tables)
    run_mission(scene, n_robots, ctrl, seed=0, config=MissionConfig(max_time_s=3.0))
    for m in ctrl.memory:
        m.assigned = None
    return ctrl


@pytest.mark.parametrize("free_first", [True, False])
def test_root_offers_occupied_sub_scenes_only_when_none_is_free(free_first):
    # Nearest first, whatever is left there (test_control_join covers the time saved).
    shields = SHIELDED - {"join_gain"} - (set() if free_first else {"free_first"})
    config = SemiConfig(camera=False, hierarchy=HierarchyConfig(shields=frozenset(shields)))
    ctrl = _started(config, n_robots=6, tables=None)
    offered = ctrl.region_candidates(0)
    assert len(offered) == ctrl.hconfig.root_candidates
    assert all(key[0] != 1 for _, key in offered)  # nobody bound anywhere: all free
    nearest = offered[0][0]
    ctrl.memory[1].assigned = nearest
    now = {g: key for g, key in ctrl.region_candidates(0)}
    if free_first:
        assert nearest not in now and all(key[0] != 1 for key in now.values())
    else:
        assert now[nearest][:2] == (1, 1)  # still offered, as occupied by one robot
    # Every sub-scene taken: the occupied ones are offered again.
    for g, m in enumerate(ctrl.memory[1:]):
        m.assigned = g % ctrl.features.n_regions
    left = ctrl.region_candidates(0)
    assert left and all(key[0] == 1 for _, key in left)


def test_diagonals_follow_the_worlds_corner_rule():
    passable = np.ones((2, 2), dtype=bool)
    cost = np.ones((2, 2))
    graph = GridGraph(2, 2)

    def diagonal(p: np.ndarray, strict: bool) -> bool:
        return bool(graph.build(p, cost, strict).toarray()[0, 3] > 0)

    assert diagonal(passable, False) and diagonal(passable, True)
    passable[0, 1] = False  # one side blocked: the world lets the robot pass
    assert diagonal(passable, False) and not diagonal(passable, True)
    passable[1, 0] = False  # both: that would cut the corner between two obstacles
    assert not diagonal(passable, False) and not diagonal(passable, True)
    assert FeatureConfig().strict_corners is False


def test_ng_always_ends_in_a_move():
    """NG's masks: no turning away from a free desired cell, backing (not turning round) into a
    free one straight behind, no undoing the last turn for the same D_E, and Wait only for a
    robot in the way."""
    ctrl = _started(SemiConfig(camera=False))
    ng = ctrl.hierarchy.node("NG(step=0)").subtask
    m = ctrl.memory[0]

    def mask(rel: int, front: int) -> list[bool]:
        s = RobotState(ctrl, 0)
        s._ngkey = (rel, front, 0, 0, 0, 0, 0)
        return list(ng.available(s, {"step": 0}))

    m.desired, m.last_turn = 3, 0
    assert mask(0, FREE) == [False, False, True, True, False]
    back = RobotState(ctrl, 0)
    back._ngkey = (4, BLOCKED, 0, 0, 0, 0, 0)
    back._local = (BLOCKED, BLOCKED, BLOCKED, BLOCKED, FREE, BLOCKED, BLOCKED, BLOCKED)
    # D_E straight behind a free cell: back into it, do not turn round.
    assert list(ng.available(back, {"step": 0})) == [False, False, False, True, False]
    ctrl.camera_would_see_new = lambda robot, heading: True  # type: ignore[method-assign]
    back = RobotState(ctrl, 0)
    back._ngkey = (4, BLOCKED, 0, 0, 0, 0, 0)
    back._local = (BLOCKED, BLOCKED, BLOCKED, BLOCKED, FREE, BLOCKED, BLOCKED, BLOCKED)
    # ... unless the camera, turned round, would see something new.
    assert list(ng.available(back, {"step": 0})) == [True, True, True, True, False]
    del ctrl.camera_would_see_new
    back = RobotState(ctrl, 0)
    back._ngkey = (4, BLOCKED, 0, 0, 1, 0, 0)
    back._local = (BLOCKED, BLOCKED, BLOCKED, BLOCKED, ROBOT, BLOCKED, BLOCKED, BLOCKED)
    assert list(ng.available(back, {"step": 0})) == [True, True, True, True, False]
    assert mask(0, ROBOT) == [True, True, True, True, True]
    assert mask(2, FREE) == [True, True, True, True, False]
    m.last_turn, m.turn_desired = TURN_LEFT, 3
    assert mask(1, BLOCKED)[:2] == [True, False]  # RotR would undo the left turn
    m.last_turn = TURN_RIGHT
    assert mask(1, BLOCKED)[:2] == [False, True]
    m.turn_desired = 5  # D_E has changed since: turning back is a new decision
    assert mask(1, BLOCKED)[:2] == [True, True]


def test_camera_would_see_new_tracks_the_coverage():
    """What NG's backing mask asks: an uncovered interesting cell in the camera's cone."""
    ctrl = _started(SemiConfig())
    seen = [ctrl.camera_would_see_new(0, h) for h in range(8)]
    assert any(seen)
    ctrl.coverage.covered[:] = True
    assert not any(ctrl.camera_would_see_new(0, h) for h in range(8))
    blind = _started(SemiConfig(camera=False))
    assert not any(blind.camera_would_see_new(0, h) for h in range(8))


def test_turns_are_remembered_until_the_robot_moves():
    scene = generate_scene(240, 4, seed=3)
    ctrl = SemiAutonomousController(SemiConfig(camera=False))
    seen: list[tuple[int, bool, int]] = []
    observe = ctrl.observe

    def spy(result, terrain, view):
        observe(result, terrain, view)
        for k, robot in enumerate(result.robots):
            prim, hit = int(result.primitives[k]), bool(result.collided[k])
            seen.append((prim, hit, ctrl.memory[int(robot)].last_turn))

    ctrl.observe = spy  # type: ignore[method-assign]
    run_mission(scene, 2, ctrl, seed=0, config=MissionConfig(max_time_s=20.0))
    assert any(p == Primitive.ROTATE_LEFT for p, _, _ in seen)
    for prim, _, last in seen:
        if prim == Primitive.ROTATE_LEFT:
            assert last == TURN_LEFT
        elif prim == Primitive.ROTATE_RIGHT:
            assert last == TURN_RIGHT
    moves = [last for prim, hit, last in seen if prim == Primitive.FORWARD and not hit]
    assert moves and all(last == 0 for last in moves)


def test_a_robot_works_on_the_frontier_lying_in_its_sub_scene():
    """Frontier cells that explore another sub-scene but lie in the robot's (here: hall cells
    in front of unseen doorways) are the robot's work too (NUR offered three clusters: the
    shipped hierarchy offers the nearest only)."""
    three = SemiConfig(
        camera=False,
        hierarchy=HierarchyConfig(nur_candidates=3, shields=SHIELDED - {"nearest_cluster"}),
    )
    ctrl = _started(three, tables=None)
    f = ctrl.features
    mine = ctrl.robot_frontier(0)
    cross = mine & (f.frontier_region >= 0) & (f.frontier_region != f.search_region)
    assert cross.any()
    hall = int(f.search_region[tuple(np.argwhere(cross)[0])])
    ctrl.memory[0].assigned = hall
    lying = int((cross & (f.search_region == hall)).sum())
    exploring = int((mine & (f.frontier_region == hall)).sum())
    assert ctrl.region_frontiers_for(0, hall) == lying + exploring
    labels = f.clusters[0]
    targets = {int(labels.ravel()[cell]) for cell, _ in ctrl.target_candidates(0)}
    crossing = {int(v) for v in labels[cross & (f.search_region == hall)]}
    assert targets & crossing  # at least one target leads into a neighbour's unknown


def test_nur_is_offered_the_nearest_cluster():
    """The shipped hierarchy's NUR binds the nearest of the clusters a wider one offers."""
    ctrl = _started(
        SemiConfig(
            camera=False,
            hierarchy=HierarchyConfig(nur_candidates=3, shields=SHIELDED - {"nearest_cluster"}),
        ),
        tables=None,
    )
    f = ctrl.features
    r, c = int(f.rows[0]), int(f.cols[0])
    ctrl.memory[0].assigned = int(f.search_region[r, c])
    offered = ctrl.target_candidates(0)
    assert len(offered) > 1
    dist, _ = f.dist_from(r, c)
    costs = [float(dist.ravel()[cell]) for cell, _ in offered]
    assert costs == sorted(costs)
    ctrl.hconfig = HierarchyConfig()
    assert HierarchyConfig().nur_candidates == 1
    assert ctrl.target_candidates(0) == offered[:1]


def test_waiting_for_the_operator_is_not_a_stall():
    ctrl = _started(SemiConfig(camera=False))
    m = ctrl.memory[0]
    ctrl._set_target(0, int(np.flatnonzero(ctrl.robot_frontier(0))[-1]))
    assert m.target >= 0
    state = RobotState(ctrl, 0)
    m.stall = 0
    m.help = object()  # type: ignore[assignment]  # a request is open
    ctrl._issue(0, "Wait", state, agent_step=True)
    assert m.stall == 0
    m.help = None
    fr, fc = ctrl._front_cell(0)
    assert not (ctrl._inside(fr, fc) and ctrl._blocked(fr, fc))  # no robot in the way either
    ctrl._issue(0, "Wait", state, agent_step=True)
    assert m.stall == 1  # waiting with nothing in the way is


@pytest.mark.parametrize("unvisited", [0, 1])
def test_the_shipped_model_drives_along_d_e(unvisited):
    """The shipped model's greedy NG, on the team's commonest states: facing a free D_E cell
    it drives forward; with D_E 90 deg to one side it turns that way."""
    ctrl = _started(SemiConfig(camera=False))
    agent = ctrl.agents[0]
    m = ctrl.memory[0]
    m.desired, m.last_turn = 2, 0

    def q(rel: int) -> dict[str, float]:
        s = RobotState(ctrl, 0)
        s._ngkey = (rel, FREE, 0, 0, 0, unvisited, 0)
        return agent.q_values("NG(step=0)", s)

    ahead = q(0)
    assert set(ahead) == {"Fwd", "Bwd"} and ahead["Fwd"] > ahead["Bwd"]
    left, right = q(2), q(6)
    assert max(left, key=left.get) == "RotL"
    assert max(right, key=right.get) == "RotR"
