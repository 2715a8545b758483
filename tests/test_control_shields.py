"""Shields (the named rules on the hierarchy's choices), the configurations' identity in model
files, and the learned-choice counter."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from usarteam.control.choices import ChoiceCounter
from usarteam.control.features import BLOCKED, FREE, ROBOT
from usarteam.control.hierarchy import (
    CONFIGS,
    PAPER_CONFIG,
    SHIELDED,
    SHIELDED_CONFIG,
    SHIELDS,
    HierarchyConfig,
    RobotState,
    build_hierarchy,
)
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.model import load_model, save_model
from usarteam.control.rewards import DEFAULT_REWARDS, PAPER_REWARDS, ng_reward
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.maxq import MaxQTables
from usarteam.maxq.errors import CheckpointError
from usarteam.scene import generate_scene
from usarteam.world.types import Primitive


def test_every_shield_is_documented_and_switchable():
    assert set(SHIELDS) == SHIELDED and all(len(doc) > 40 for doc in SHIELDS.values())
    assert SHIELDED_CONFIG.shields == SHIELDED and PAPER_CONFIG.shields == frozenset()
    assert set(CONFIGS) == {"shielded", "paper"}
    with pytest.raises(ValueError, match=r"unknown shield\(s\) \['nearest_frontier'\]"):
        HierarchyConfig(shields=frozenset({"nearest_frontier"}))
    with pytest.raises(ValueError, match="unknown shield 'x'"):
        SHIELDED_CONFIG.shield("x")
    some = HierarchyConfig(shields=frozenset({"no_undo_turn"}), name="x")
    assert HierarchyConfig.from_identity(some.identity()) == some
    assert HierarchyConfig.from_identity(PAPER_CONFIG.identity()) == PAPER_CONFIG


def test_the_reward_table_belongs_to_the_configuration(tmp_path):
    # The paper configuration learns without the heading shaping; its model records the
    # table, so a model trained with another table is refused.
    assert PAPER_CONFIG.rewards == PAPER_REWARDS and PAPER_REWARDS.turn == 0.0
    assert (
        SHIELDED_CONFIG.rewards == DEFAULT_REWARDS and "rewards" not in SHIELDED_CONFIG.identity()
    )
    assert PAPER_CONFIG.identity()["rewards"]["turn"] == 0.0
    # Backing into an unvisited cell along D_E: the bonus in the shielded table, a move within
    # visited cells (-1) in the paper's; forward earns it in both.
    facts = dict(
        heading_after=0,
        desired_direction=4,
        collided=False,
        front_blocked_before=False,
        entered_unvisited=True,
        moved_in_desired_direction=True,
        faced_unvisited=False,
        bonus_used=False,
        path_progress_cells=1.0,
    )
    assert ng_reward(Primitive.BACKWARD, **facts) == 12.0
    assert ng_reward(Primitive.BACKWARD, table=PAPER_REWARDS, **facts) == 1.0
    assert ng_reward(Primitive.FORWARD, table=PAPER_REWARDS, **facts) == 12.0
    # Turning towards D_E costs the rotation's -1 in the paper's table (+1 - 1 = 0 shaped).
    turn = dict(facts, faced_unvisited=False, turn_progress_steps=1)
    assert ng_reward(Primitive.ROTATE_LEFT, **turn) == 0.0
    assert ng_reward(Primitive.ROTATE_LEFT, table=PAPER_REWARDS, **turn) == -1.0
    ctrl = SemiAutonomousController(SemiConfig(hierarchy=PAPER_CONFIG), tables=None)
    assert ctrl.rewards == PAPER_REWARDS
    mine = SemiConfig(hierarchy=PAPER_CONFIG, rewards=DEFAULT_REWARDS)
    assert SemiAutonomousController(mine, tables=None).rewards == DEFAULT_REWARDS
    shaped = HierarchyConfig(nur_candidates=3, shields=frozenset(), name="paper")
    h = build_hierarchy(shaped)
    path = save_model(tmp_path / "m.maxq.json", MaxQTables(h), shaped, {})
    with pytest.raises(CheckpointError, match="trained with hierarchy configuration"):
        load_model(path, h, PAPER_CONFIG)
    with pytest.raises(ValueError, match="not a hierarchy configuration"):
        HierarchyConfig.from_identity({**PAPER_CONFIG.identity(), "rewards": {"tun": 1.0}})


def test_a_model_is_loaded_only_for_its_configuration(tmp_path):
    h = build_hierarchy(PAPER_CONFIG)
    path = save_model(tmp_path / "m.maxq.json", MaxQTables(h), PAPER_CONFIG, {"seed": 1})
    assert load_model(path, h, PAPER_CONFIG).metadata["seed"] == 1
    other = HierarchyConfig(nur_candidates=3, shields=frozenset({"forward_when_free"}), name="p")
    with pytest.raises(CheckpointError, match="trained with hierarchy configuration"):
        load_model(path, build_hierarchy(other), other)


def test_the_hierarchy_depends_on_queries_not_on_the_controller():
    src = Path(__file__).parents[1] / "src/usarteam/control/hierarchy.py"
    imported = {
        n.module
        for n in ast.walk(ast.parse(src.read_text()))
        if isinstance(n, ast.ImportFrom) and n.module
    }
    assert not any(m.startswith("usarteam.control.semi") for m in imported)


def _started(config: SemiConfig) -> SemiAutonomousController:
    scene = generate_scene(240, 4, seed=3)
    ctrl = SemiAutonomousController(config, tables=None)
    run_mission(scene, 2, ctrl, seed=0, config=MissionConfig(max_time_s=2.0))
    return ctrl


def test_ng_masks_are_shields():
    """With the NG shields off, NG may rotate, back up and wait wherever it likes."""
    ctrl = _started(SemiConfig(camera=False, hierarchy=HierarchyConfig(shields=frozenset())))
    ng = ctrl.hierarchy.node("NG(step=0)").subtask
    m = ctrl.memory[0]
    m.desired, m.last_turn, m.turn_desired = 3, 1, 3
    s = RobotState(ctrl, 0)
    s._ngkey = (0, FREE, 0, 0, 0, 0, 0)
    assert list(ng.available(s, {"step": 0})) == [True] * 5
    s = RobotState(ctrl, 0)
    s._ngkey = (4, BLOCKED, 0, 0, 0, 0, 0)
    s._local = (BLOCKED, BLOCKED, BLOCKED, BLOCKED, FREE, BLOCKED, BLOCKED, BLOCKED)
    assert list(ng.available(s, {"step": 0})) == [True] * 5
    # Only wait_only_for_robot on: Wait needs a robot in front.
    ctrl.hconfig = HierarchyConfig(shields=frozenset({"wait_only_for_robot"}))
    s = RobotState(ctrl, 0)
    s._ngkey = (0, FREE, 0, 0, 0, 0, 0)
    assert list(ng.available(s, {"step": 0})) == [True, True, True, True, False]
    s = RobotState(ctrl, 0)
    s._ngkey = (0, ROBOT, 0, 0, 0, 0, 0)
    assert list(ng.available(s, {"step": 0}))[4]


def test_help_is_a_learned_option_without_its_shield():
    ctrl = _started(SemiConfig(camera=False, hierarchy=HierarchyConfig(shields=frozenset())))
    nur = ctrl.hierarchy.node("NUR").subtask
    ctrl.stuck = lambda robot: True  # type: ignore[method-assign]
    mask = list(nur.available(RobotState(ctrl, 0), {}))
    assert mask[-1] and sum(mask) > 1  # LowHC next to other children
    ctrl.hconfig = SHIELDED_CONFIG
    assert list(nur.available(RobotState(ctrl, 0), {})) == [False] * (len(mask) - 1) + [True]


def test_choice_counter_counts_multi_option_choices_and_changed_ones():
    h = build_hierarchy()
    counter = ChoiceCounter(h)
    ng = h.index("NG(step=0)")
    counter.record(ng, [2], 2)  # one option left: a mask's choice
    counter.record(ng, [0, 2, 3], 0)  # the first: what zero tables choose
    counter.record(ng, [0, 2, 3], 3)  # the tables changed it
    counter.record(h.index("NG(step=1)"), [1, 2], 2)
    per = counter.per_node()
    assert set(per) == {"NG"}
    assert (per["NG"].total, per["NG"].multi, per["NG"].differs) == (4, 3, 2)
    assert counter.total().share == pytest.approx(2 / 3)
    other = ChoiceCounter(h)
    other.merge(counter)
    assert other.total().differs == 2
    with pytest.raises(ValueError, match="different hierarchies"):
        other.merge(ChoiceCounter(build_hierarchy(PAPER_CONFIG)))


def test_zero_tables_never_change_a_choice_and_the_shipped_ones_do():
    scene = generate_scene(160, 2, seed=5)
    zero = SemiAutonomousController(SemiConfig(camera=False, learn_online=False), tables=None)
    run_mission(scene, 2, zero, seed=0, config=MissionConfig(max_time_s=30.0))
    t = zero.choices.total()
    assert t.total > 100 and t.multi > 0 and t.differs == 0
    shipped = SemiAutonomousController(SemiConfig(camera=False, learn_online=False))
    run_mission(scene, 2, shipped, seed=0, config=MissionConfig(max_time_s=30.0))
    s = shipped.choices.total()
    assert s.differs > 0 and 0.0 < s.share < 1.0
    assert np.isclose(sum(c.total for c in shipped.choices.per_node().values()), s.total)


def test_an_aim_without_a_step_gives_its_target_up():
    """A bound target NG cannot step towards is left alone, so that the next Aim binds
    another one (no zero-time loop of Aims)."""
    from usarteam.control.hierarchy import Logical, LogicalAction

    ctrl = _started(SemiConfig(camera=False))
    f = ctrl.features
    ctrl.memory[0].assigned = int(f.search_region[int(f.rows[0]), int(f.cols[0])])
    ctrl.memory[0].clear_target()
    offered = ctrl.target_candidates(0)
    assert offered
    cell = offered[0][0]
    ctrl._set_target = lambda robot, c: ctrl.memory[robot].clear_target()  # type: ignore[method-assign]
    ctrl._logical(0, LogicalAction(Logical.AIM, 0))
    assert ctrl.avoid_until[0].ravel()[cell] > ctrl._view.time_s
    assert all(c != cell for c, _ in ctrl.target_candidates(0))
