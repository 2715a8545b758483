"""The semi-autonomous controller: help requests, takeover / hand-back, learning from the
operator, victim verdicts, and a short deterministic mission end to end."""

from __future__ import annotations

import numpy as np

from usarteam.control.base import HelpLevel, HelpReason, Mode
from usarteam.control.console import Console
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.semi import BAND_HIGH, BAND_UNCERTAIN, SemiAutonomousController, SemiConfig
from usarteam.scene import generate_scene
from usarteam.world.types import Primitive


def _scene():
    return generate_scene(96, 2, seed=11, name="tiny")


class _DriveOperator:
    """Takes robot 0 over at ``start_s``, sends ``n`` primitives, then hands it back."""

    def __init__(self, start_s: float = 4.0, n: int = 6) -> None:
        self.start_s = start_s
        self.n = n
        self.sent = 0
        self.stage = "wait"
        self.next_s = start_s
        self.updates_at_takeover = -1
        self.updates_at_handback = -1
        self.suspended_while_man: list[bool] = []

    def reset(self, console: Console, rng: np.random.Generator) -> None:
        self.console = console

    def next_event_s(self) -> float:
        return self.next_s

    def on_event(self, console: Console) -> None:
        ctrl = console._controller  # the test looks inside on purpose
        if self.stage == "wait":
            console.take_control(0)
            self.updates_at_takeover = ctrl.agents[0].updates
            self.stage = "drive"
            self.next_s = console.time_s + 0.5
        elif self.stage == "drive":
            if console.robot_idle(0):
                if self.sent >= self.n:
                    self.updates_at_handback = ctrl.agents[0].updates
                    console.hand_back(0)
                    self.stage = "done"
                    self.next_s = float("inf")
                    return
                self.suspended_while_man.append(ctrl.agents[0].suspended)
                prim = [Primitive.ROTATE_LEFT, Primitive.FORWARD][self.sent % 2]
                console.drive(0, prim)
                self.sent += 1
            self.next_s = console.time_s + 0.5

    def notify(self, console: Console) -> None:
        return None


def test_takeover_hand_back_and_learning_from_the_operator():
    op = _DriveOperator()
    ctrl = SemiAutonomousController(SemiConfig(camera=False), tables=None)
    out = run_mission(_scene(), 2, ctrl, seed=0, operator=op, config=MissionConfig(max_time_s=40.0))
    assert op.stage == "done"
    # MAN while driven, AUTO again after the hand-back.
    modes = [m for t, r, m in out.mode_changes if r == 0]
    assert Mode.MAN in modes and modes[-1] == Mode.AUTO
    assert ctrl.mode(0) == Mode.AUTO
    assert any(op.suspended_while_man) and not ctrl.agents[0].suspended
    # Every operator primitive (after the one the agent had started) trained the tables.
    learned = op.updates_at_handback - op.updates_at_takeover
    assert learned >= op.n - 1


def test_stuck_request_times_out_and_robot_carries_on():
    ctrl = SemiAutonomousController(SemiConfig(camera=False, help_timeout_s=3.0), tables=None)
    scene = _scene()
    # Force the trigger right after reset through a wrapped act.
    orig_act = ctrl.act
    fired = {"done": False}

    def act(robot, view):
        if robot == 1 and not fired["done"]:
            fired["done"] = True
            ctrl.memory[1].fail_streak = ctrl.config.failures_for_stuck
        return orig_act(robot, view)

    ctrl.act = act  # type: ignore[method-assign]
    run_mission(scene, 2, ctrl, seed=1, config=MissionConfig(max_time_s=30.0))
    assert ctrl.help_counts["STUCK"] >= 1
    assert not any(r.robot == 1 and r.reason == HelpReason.STUCK for r in ctrl.pending_requests())


def test_uncertain_victim_raises_high_level_request_fifo_and_verdicts():
    ctrl = SemiAutonomousController(SemiConfig(camera=False), tables=None)
    scene = _scene()
    run_mission(scene, 2, ctrl, seed=2, config=MissionConfig(max_time_s=2.0))
    high, low = ctrl._bands
    mid = 0.5 * (high + low)

    class Cand:
        def __init__(self, row, col, conf):
            self.row, self.col, self.confidence = row, col, conf

    r0, c0 = int(ctrl.features.rows[0]), int(ctrl.features.cols[0])
    ctrl._add_candidate(0, Cand(r0, c0 + 2, mid))
    ctrl._add_candidate(1, Cand(r0 + 3, c0, mid))
    ctrl._add_candidate(1, Cand(r0 + 3, c0 + 1, low / 2))  # same cell area, low: merged
    assert [c.band for c in ctrl.candidates] == [BAND_UNCERTAIN, BAND_UNCERTAIN]
    assert ctrl.victim_uncertain(0) and ctrl.victim_uncertain(1)
    ctrl._update_help(0)
    ctrl._update_help(1)
    reqs = ctrl.pending_requests()
    assert [r.robot for r in reqs] == [0, 1]  # first come, first served
    assert all(r.level == HelpLevel.HIGH and r.reason == HelpReason.VICTIM_UNCERTAIN for r in reqs)
    # Confirm robot 0's candidate: it becomes a tag job; reject robot 1's: discarded.
    ctrl.resolve_victim(0, (r0, c0 + 2), True)
    ctrl.resolve_victim(1, (r0 + 3, c0), False)
    assert ctrl.claimed_candidate(0) is not None and ctrl.claimed_candidate(0).band == BAND_HIGH
    assert not ctrl.victim_uncertain(1) and ctrl.claimed_candidate(1) is None
    assert ctrl.pending_requests() == []


def _mission(seed: int):
    ctrl = SemiAutonomousController(SemiConfig(), tables=None)
    out = run_mission(_scene(), 2, ctrl, seed=seed, config=MissionConfig(max_time_s=60.0))
    return out, ctrl


def test_short_mission_is_deterministic():
    a, ca = _mission(5)
    b, cb = _mission(5)
    assert a.primitives == b.primitives > 0
    assert a.time_s == b.time_s
    assert a.team_map.digest() == b.team_map.digest()
    assert ca.reward_log == cb.reward_log
    assert ca.tables.size() == cb.tables.size() > 0


def test_unserved_uncertain_request_is_deferred_for_the_operator_then_settled():
    ctrl = SemiAutonomousController(
        SemiConfig(camera=False, help_timeout_s=2.0, defer_uncertain_s=30.0), tables=None
    )
    run_mission(_scene(), 2, ctrl, seed=2, config=MissionConfig(max_time_s=2.0))
    assert not ctrl.operator_present  # the mission had no operator
    _, low = ctrl._bands

    class Cand:
        def __init__(self, row, col, conf):
            self.row, self.col, self.confidence = row, col, conf

    r0, c0 = int(ctrl.features.rows[0]), int(ctrl.features.cols[0])
    # Nobody at the console: an unserved request is decided at once, never deferred.
    ctrl._add_candidate(1, Cand(r0 - 3, c0, low + 0.01))
    ctrl._update_help(1)
    alone = ctrl.candidates[-1]
    ctrl._view.time_s += 2.5  # type: ignore[misc]
    ctrl._update_help(1)
    assert alone.resolved and alone.deferred_until_s is None and ctrl.pending_requests() == []
    ctrl._view.time_s -= 2.5  # type: ignore[misc]
    ctrl.operator_present = True
    ctrl._add_candidate(0, Cand(r0, c0 + 2, low + 0.01))  # lower half of the band
    ctrl._update_help(0)
    assert ctrl.memory[0].help is not None
    # Nobody serves it in time: the robot carries on, the request stays queued.
    view = ctrl._view
    t0 = view.time_s
    view.time_s = t0 + 2.5  # type: ignore[misc]
    ctrl._update_help(0)
    cand = ctrl.candidates[-1]
    assert ctrl.memory[0].help is None and not ctrl.victim_uncertain(0)
    assert cand.deferred_until_s == t0 + 2.5 + 30.0 and not cand.resolved
    assert [r.cell for r in ctrl.pending_requests()] == [(r0, c0 + 2)]
    # An operator taking the robot over serves it (no longer pending); handing back
    # without a verdict puts it back in the queue.
    ctrl.take_control(0, view)
    assert ctrl.pending_requests() == []
    ctrl.hand_back(0, view)
    assert len(ctrl.pending_requests()) == 1
    # The operator's verdict settles it and removes the request.
    ctrl.take_control(0, view)
    ctrl.resolve_victim(0, (r0, c0 + 2), True)
    assert cand.band == BAND_HIGH and cand.deferred_until_s is None
    assert ctrl.pending_requests() == [] and ctrl._requests == []
    ctrl.hand_back(0, view)
    # A second one nobody ever judges: settled by its confidence once its time is up.
    ctrl._add_candidate(1, Cand(r0 + 3, c0, low + 0.01))
    ctrl._update_help(1)
    view.time_s = t0 + 5.0  # type: ignore[misc]
    ctrl._update_help(1)
    other = ctrl.candidates[-1]
    assert other.deferred_until_s is not None and len(ctrl.pending_requests()) == 1
    view.time_s = other.deferred_until_s  # type: ignore[misc]
    ctrl._expire_deferred()
    assert other.resolved and ctrl.pending_requests() == []  # lower half: discarded


def test_a_tag_next_to_a_candidate_settles_it():
    ctrl = SemiAutonomousController(SemiConfig(camera=False), tables=None)
    run_mission(_scene(), 2, ctrl, seed=2, config=MissionConfig(max_time_s=2.0))
    high, _ = ctrl._bands

    class Cand:
        def __init__(self, row, col, conf):
            self.row, self.col, self.confidence = row, col, conf

    r0, c0 = int(ctrl.features.rows[0]), int(ctrl.features.cols[0])
    ctrl._add_candidate(0, Cand(r0, c0 + 2, high + 0.05))
    assert ctrl.claimed_candidate(0) is not None
    ctrl.features.tm.tag(r0, c0 + 3, 1)  # e.g. the operator tagged it through robot 1
    ctrl._settle_tagged()
    assert ctrl.claimed_candidate(0) is None and ctrl.candidates[0].resolved


class _GiveUpAll(SemiAutonomousController):
    """Its first end check finds every frontier given up by the whole team (as after help
    requests nobody served)."""

    gave_up_at_s: float | None = None

    def finished(self, view):
        if self.gave_up_at_s is None and view.time_s >= 5.0:
            self.gave_up_at_s = view.time_s
            self.features.refresh(view.rows, view.cols, view.time_s)
            self.features.dead[:] = True
            self.features.invalidate()
        return super().finished(view)


def test_revisit_given_up_opens_the_teams_given_up_frontiers_before_ending():
    from usarteam.scene.truth import coverage_pct

    scene = _scene()
    runs = {}
    for revisits in (0, 1):
        ctrl = _GiveUpAll(SemiConfig(camera=False, revisit_given_up=revisits), tables=None)
        out = run_mission(scene, 2, ctrl, seed=3, config=MissionConfig(max_time_s=400.0))
        runs[revisits] = (out, ctrl)
    off, ctrl_off = runs[0]
    on, ctrl_on = runs[1]
    # Off: the mission ends at the first check after the give-up, with the scene unexplored.
    assert off.ended_by == "controller"
    assert off.time_s < ctrl_off.gave_up_at_s + 2.0
    # On: the given-up frontiers were opened again once and explored.
    assert ctrl_on._revisits == 1
    assert not ctrl_on.features.dead.all()
    assert on.time_s > off.time_s + 20.0
    assert coverage_pct(scene, on.team_map.merged) > coverage_pct(scene, off.team_map.merged) + 10


def test_revisit_given_up_must_not_be_negative():
    import pytest

    with pytest.raises(ValueError, match="revisit_given_up must be >= 0, actual value: -1"):
        SemiConfig(revisit_given_up=-1)
