"""The USAR MAXQ hierarchy: structure, HC availability, terminations; the reward table."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usarteam.control.base import HelpReason, TeamView
from usarteam.control.hierarchy import HierarchyConfig, RobotState, build_hierarchy
from usarteam.control.mission import new_team_map
from usarteam.control.rewards import DEFAULT_REWARDS, RewardTable, heading_error, ng_reward
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.scene import generate_scene
from usarteam.world.types import Primitive


def test_hierarchy_has_the_papers_tasks():
    h = build_hierarchy()
    names = set(h.names)
    for task in ("Root", "SSS", "NUR", "VI", "NG(step=0)", "NG(step=1)", "LowHC", "HighHC"):
        assert task in names
    for prim in ("ESS", "Standby", "Tag", "RotL", "RotR", "Fwd", "Bwd"):
        assert prim in names
    kids = lambda n: [h.nodes[c].name for c in h.node(n).children]  # noqa: E731
    assert kids("Root") == ["Select0", "Select1", "Select2", "SSS"]
    assert kids("SSS") == ["NUR", "VI", "ESS", "HighHC"]
    assert kids("NUR")[-2:] == ["Standby", "LowHC"]
    assert "Tag" in kids("VI") and "LowHC" in kids("VI")
    assert kids("NG(step=0)")[:4] == ["RotL", "RotR", "Fwd", "Bwd"]
    # Low-level HC takes over navigation, High-level HC also tagging.
    assert set(kids("NG(step=0)")[:4]) <= set(kids("LowHC"))
    assert "Tag" in kids("HighHC")


def test_candidate_counts_shape_the_hierarchy():
    h = build_hierarchy(HierarchyConfig(root_candidates=5, nur_candidates=2))
    assert [h.nodes[c].name for c in h.node("Root").children][:5] == [
        f"Select{k}" for k in range(5)
    ]
    with pytest.raises(ValueError, match="must be >= 1"):
        build_hierarchy(HierarchyConfig(root_candidates=0))


def _controller(n_robots: int = 2):
    scene = generate_scene(96, 2, seed=3)
    tm = new_team_map(scene, n_robots)
    rows = np.array([p.row for p in scene.starts[:n_robots]], dtype=np.int64)
    cols = np.array([p.col for p in scene.starts[:n_robots]], dtype=np.int64)
    heads = np.array([p.heading for p in scene.starts[:n_robots]], dtype=np.int64)
    view = TeamView(
        time_s=0.0, rows=rows, cols=cols, headings=heads, team_map=tm, camera=lambda i: None
    )  # type: ignore[arg-type,return-value]
    ctrl = SemiAutonomousController(SemiConfig(camera=False), tables=None)
    ctrl.reset(view, np.random.default_rng(0))
    return ctrl, view


def test_hc_is_available_only_when_its_trigger_holds():
    ctrl, _ = _controller()
    h = ctrl.hierarchy
    sss, nur = h.node("SSS").subtask, h.node("NUR").subtask
    mem = ctrl.memory[0]
    mem.assigned = 0
    s = RobotState(ctrl, 0)
    assert sss.available(s, {})[3] is False  # HighHC: no uncertain candidate
    assert nur.available(s, {})[-1] is False  # LowHC: not stuck
    mem.fail_streak = ctrl.config.failures_for_stuck
    ctrl._update_help(0)
    assert ctrl.stuck(0)
    s = RobotState(ctrl, 0)
    mask = nur.available(s, {})
    assert mask[-1] is True and not any(mask[:-1])  # only LowHC
    req = ctrl.pending_requests()
    assert len(req) == 1 and req[0].reason == HelpReason.STUCK and req[0].robot == 0


def test_terminations():
    ctrl, _ = _controller()
    h = ctrl.hierarchy
    mem = ctrl.memory[0]
    s = RobotState(ctrl, 0)
    assert h.node("SSS").subtask.terminal(s, {})  # nothing bound yet
    mem.assigned = 0
    assert not h.node("SSS").subtask.terminal(s, {})
    mem.exited = True  # ESS executed
    assert h.node("SSS").subtask.terminal(s, {})
    mem.exited = False
    assert not h.node("NUR").subtask.terminal(s, {})
    mem.standby = True  # Standby ends NUR
    assert h.node("NUR").subtask.terminal(s, {})
    ng = h.node("NG(step=0)")
    mem.target = 5
    mem.moves = 0
    assert not ng.subtask.terminal(s, ng.params)
    mem.moves = 1  # moved one cell: NG(step=0) ends, NG(step=1) can start
    assert ng.subtask.terminal(s, ng.params)
    ng1 = h.node("NG(step=1)")
    assert not ng1.subtask.terminal(s, ng1.params)
    mem.target = -1
    assert ng1.subtask.terminal(s, ng1.params)


def test_reward_table_has_the_papers_values():
    t = DEFAULT_REWARDS
    assert t.exit_explored == 50 and t.exit_premature == -10
    assert t.all_searched_pseudo == 100 and t.standby_done == 10
    assert t.avoid_obstacle == 10 and t.unvisited_desired == 10
    assert t.visited == -1 and t.collision == -25
    names = [n for n, _ in t.as_rows()]
    assert "tag_victim" in names and "progress" in names
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.collision = 0  # type: ignore[misc]


def test_ng_reward_reproduces_the_papers_example():
    # Non-climbable cell in front, open cells left/right/back, unvisited region to the left.
    common = dict(front_blocked_before=True, bonus_used=False, desired_direction=3)
    rotate = ng_reward(
        Primitive.ROTATE_LEFT,
        heading_after=3,
        collided=False,
        entered_unvisited=False,
        moved_in_desired_direction=False,
        faced_unvisited=True,
        **common,
    )
    forward = ng_reward(
        Primitive.FORWARD,
        heading_after=2,
        collided=True,
        entered_unvisited=False,
        moved_in_desired_direction=False,
        faced_unvisited=False,
        **common,
    )
    backward = ng_reward(
        Primitive.BACKWARD,
        heading_after=2,
        collided=False,
        entered_unvisited=False,
        moved_in_desired_direction=False,
        faced_unvisited=False,
        bonus_used=False,
        front_blocked_before=True,
        desired_direction=None,
    )
    assert rotate == 19.0  # +10 avoid, +10 unvisited desired, -1 rotation
    assert forward == -25.0
    assert backward == 9.0  # +10 avoid, -1 visited


def test_ng_reward_pays_no_cycle():
    t = RewardTable()
    away = ng_reward(
        Primitive.ROTATE_LEFT,
        heading_after=1,
        desired_direction=0,
        collided=False,
        front_blocked_before=False,
        entered_unvisited=False,
        moved_in_desired_direction=False,
        faced_unvisited=False,
        bonus_used=True,
        turn_progress_steps=-1,
        table=t,
    )
    back = ng_reward(
        Primitive.ROTATE_RIGHT,
        heading_after=0,
        desired_direction=0,
        collided=False,
        front_blocked_before=False,
        entered_unvisited=False,
        moved_in_desired_direction=False,
        faced_unvisited=False,
        bonus_used=True,
        turn_progress_steps=1,
        table=t,
    )
    assert away + back < 0
    fwd = ng_reward(
        Primitive.FORWARD,
        heading_after=0,
        desired_direction=0,
        collided=False,
        front_blocked_before=False,
        entered_unvisited=False,
        moved_in_desired_direction=True,
        faced_unvisited=False,
        bonus_used=True,
        path_progress_cells=1.0,
        table=t,
    )
    bwd = ng_reward(
        Primitive.BACKWARD,
        heading_after=0,
        desired_direction=0,
        collided=False,
        front_blocked_before=False,
        entered_unvisited=False,
        moved_in_desired_direction=False,
        faced_unvisited=False,
        bonus_used=True,
        table=t,
    )
    assert fwd > 0 > fwd + bwd
    assert heading_error(0, 7) == 1 and heading_error(2, 6) == 4
    with pytest.raises(ValueError, match="ng_outcome needs"):
        ng_reward(
            Primitive.TAG,
            heading_after=0,
            desired_direction=None,
            collided=False,
            front_blocked_before=False,
            entered_unvisited=False,
            moved_in_desired_direction=False,
            faced_unvisited=False,
            bonus_used=False,
        )


def test_leaving_a_sub_scene_is_the_sub_teams_decision():
    ctrl, _ = _controller(n_robots=2)
    h = ctrl.hierarchy
    sss = h.node("SSS").subtask
    for m in ctrl.memory:
        m.assigned = 0
        m.moves_in_sss = 1  # a premature ESS is allowed
    ctrl.team.set_group(0, 0)
    ctrl.team.set_group(1, 0)
    assert ctrl.joint_exit_choice(0) in ("NUR", "ESS")
    # Make ESS worth more than exploring for the sub-team (eq. 12: sum of the members' Q).
    ess = h.index("ESS")
    for key in [(e, k) for e in (0, 1) for k in (1, 2, 3)]:
        ctrl.tables.V[ess][key] = 100.0
    assert ctrl.joint_exit_choice(0) == "ESS"
    assert sss.available(RobotState(ctrl, 0), {})[:3] == [False, False, True]
    ctrl.memory[1].assigned = 1  # alone in sub-scene 0: the robot decides by itself
    assert ctrl.joint_exit_choice(0) is None
