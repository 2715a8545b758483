"""The simulated teleoperator: finishes with plausible coverage, one robot at a time, reads no
ground truth beyond the console's stand-in for human eyes; the semi operator as a participant."""

from __future__ import annotations

from dataclasses import replace
from itertools import pairwise

import numpy as np
import pytest

from usarteam.control.base import Mode
from usarteam.control.mission import MissionConfig, Operator, run_mission
from usarteam.experiments.metrics import coverage_pct
from usarteam.experiments.trial import MODES, run_trial
from usarteam.operators import make_operator, median_participant, sample_participants
from usarteam.operators.teleop import MentalMap, NoAutonomy, TeleopConfig, Teleoperator
from usarteam.scene import builtin_scene
from usarteam.world import World


@pytest.fixture(scope="module")
def small():
    return builtin_scene("cluttered-96")


@pytest.fixture(scope="module")
def study5():
    return builtin_scene("study-5")


# ---------------------------------------------------------------- what the person may read


class _ForbiddenReadError(AssertionError):
    pass


class _PoseView:
    """The team view as the teleoperation console shows it: robot poses on the map only."""

    _ALLOWED = ("rows", "cols", "headings", "n_robots", "cell_size_m", "time_s")

    def __init__(self, view) -> None:
        object.__setattr__(self, "_view", view)

    def __getattr__(self, name: str):
        if name in self._ALLOWED:
            return getattr(self._view, name)
        raise _ForbiddenReadError(f"the teleoperator read view.{name}")


class _AuditConsole:
    """A console that lets through only the documented operator calls, and records the cells
    the stand-in for human eyes was asked about."""

    _ALLOWED = (
        "time_s",
        "n_robots",
        "map_view",
        "camera",
        "robot_idle",
        "take_control",
        "drive",
        "tag",
        "end_mission",
        "teleoperation",
    )

    def __init__(self, console, asked: list) -> None:
        object.__setattr__(self, "_console", console)
        object.__setattr__(self, "_asked", asked)

    @property
    def view(self):
        return _PoseView(self._console.view)

    def looks_like_victim(self, cell, radius_cells: int = 1) -> bool:
        self._asked.append(tuple(cell))
        return self._console.looks_like_victim(cell, radius_cells)

    def __getattr__(self, name: str):
        if name in self._ALLOWED:
            return getattr(self._console, name)
        raise _ForbiddenReadError(f"the teleoperator read console.{name}")


class _Audited:
    """Runs an operator against the audit console."""

    def __init__(self, inner: Operator) -> None:
        self.inner = inner
        self.asked: list[tuple[int, int]] = []

    def _wrap(self, console):
        return _AuditConsole(console, self.asked)

    def reset(self, console, rng) -> None:
        self.inner.reset(self._wrap(console), rng)

    def next_event_s(self) -> float:
        return self.inner.next_event_s()

    def on_event(self, console) -> None:
        self.inner.on_event(self._wrap(console))

    def notify(self, console) -> None:
        self.inner.notify(self._wrap(console))


def test_teleoperator_reads_no_ground_truth_beyond_the_stand_in(study5) -> None:
    op = Teleoperator()
    audited = _Audited(op)
    out = run_mission(
        study5,
        5,
        NoAutonomy(),
        seed=4,
        operator=audited,
        config=MissionConfig(teleoperation=True),
    )
    assert out.ended_by == "operator"
    assert op.looks > 0 and audited.asked
    # Every question to the stand-in was about a skin-coloured patch the person judged
    # (one per judgement), never a sweep of the map.
    assert len(audited.asked) == op.judged_victims + op.judged_others
    for r, c in audited.asked:
        assert 0 <= r < study5.shape[0] and 0 <= c < study5.shape[1]


def test_the_audit_console_catches_a_peek() -> None:
    class Peeker(Teleoperator):
        def reset(self, console, rng) -> None:
            _ = console.view.team_map.merged

    scene = builtin_scene("cluttered-96")
    with pytest.raises(_ForbiddenReadError, match="team_map"):
        run_mission(
            scene,
            2,
            NoAutonomy(),
            seed=0,
            operator=_Audited(Peeker()),
            config=MissionConfig(teleoperation=True),
        )


# ---------------------------------------------------------------- missions


def test_teleop_mission_finishes_with_plausible_coverage(study5) -> None:
    trial = run_trial(study5, 5, "teleop", 1)
    m = trial.metrics
    out = trial.outcome
    assert m.ended_by == "operator"
    assert out.console.teleoperation
    assert all(mode == Mode.MAN for mode in out.console.modes())
    # A person exploring by camera alone covers most but not necessarily all of the scene.
    assert 70.0 <= m.coverage_pct <= 100.0
    assert m.victims_found_pct > 0
    assert m.primitives > 100
    # Everything was done by the operator: IE close to 1 in teleoperation.
    assert m.interaction_effort > 0.9
    assert m.exploration_time_s < MissionConfig().max_time_s


def test_teleop_drives_one_robot_at_a_time(small) -> None:
    busy_max = []

    def watch(result, view) -> None:
        busy_max.append(int(result.robots.size))

    op = Teleoperator()
    out = run_mission(
        small,
        2,
        NoAutonomy(),
        seed=2,
        operator=op,
        config=MissionConfig(teleoperation=True),
        on_advance=watch,
    )
    assert max(busy_max) == 1
    active = None
    for _, command, args in out.log.events:
        if command == "take_control":
            active = args["robot"]
        elif command in ("drive", "tag"):
            assert args["robot"] == active
    taken = [a["robot"] for _, cmd, a in out.log.events if cmd == "take_control"]
    assert set(taken) == {0, 1}  # both robots were driven, in turn
    # Control intervals do not overlap and follow each other.
    ivs = out.log.intervals
    assert all(a.end_s is not None and a.end_s <= b.start_s for a, b in pairwise(ivs))
    assert op.switches == len(taken)


def test_same_seed_same_teleop_mission(small) -> None:
    p = sample_participants(2, np.random.default_rng(3))[1].at_trial(1)
    a = run_trial(small, 2, "teleop", 5, operator=make_operator("teleop", p))
    b = run_trial(small, 2, "teleop", 5, operator=make_operator("teleop", p))
    assert a.metrics == b.metrics
    assert a.outcome.log.events == b.outcome.log.events
    c = run_trial(small, 2, "teleop", 6, operator=make_operator("teleop", p))
    assert c.outcome.log.events != a.outcome.log.events


def test_driving_slips_cause_collisions(small) -> None:
    base = median_participant()
    careful = run_trial(
        small, 2, "teleop", 7, operator=Teleoperator(replace(base, drive_error_p=0.0))
    )
    sloppy_op = Teleoperator(replace(base, drive_error_p=0.25))
    sloppy = run_trial(small, 2, "teleop", 7, operator=sloppy_op)
    assert sloppy_op.slips > 0
    assert sloppy.metrics.collisions > careful.metrics.collisions


def test_patience_ends_the_mission_early(small) -> None:
    impatient = Teleoperator(replace(median_participant(), patience_s=3.0))
    quick = run_trial(small, 2, "teleop", 1, operator=impatient)
    full = run_trial(small, 2, "teleop", 1)
    assert impatient.ended_because in ("patience", "no_unexplored_space")
    assert quick.metrics.exploration_time_s < full.metrics.exploration_time_s


def test_recognition_rates_decide_the_tags(study5) -> None:
    never = Teleoperator(replace(median_participant(), d_prime=0.0, criterion=6.0))
    t = run_trial(study5, 5, "teleop", 3, operator=never)
    assert never.judged_victims > 0
    assert never.hits == 0 and t.metrics.victims_found_pct == 0.0 and t.metrics.false_tags == 0
    keen = Teleoperator(replace(median_participant(), d_prime=0.0, criterion=-6.0))
    k = run_trial(study5, 5, "teleop", 3, operator=keen)
    # Says "victim" to every patch: every judged victim is tagged, and every distractor too.
    assert keen.hits == keen.judged_victims > 0
    assert keen.false_alarms == keen.judged_others
    assert k.metrics.false_tags >= 1 or keen.judged_others == 0


def test_mental_map_sees_floor_and_walls(small) -> None:
    world = World(small, 1, seed=0)
    world.reset(seed=0)
    cfg = TeleopConfig()
    mm = MentalMap(small.shape, small.cell_size_m)
    s = small.starts[0]
    for heading in range(8):
        mm.add_frame(world.render_view(s.row, s.col, heading), cfg)
    assert mm.seen.sum() > 20
    # What looked impassable rises above the camera's eye height in the scene.
    px = 5
    peak = small.heightmap_m.reshape(small.shape[0], px, small.shape[1], px).max(axis=(1, 3))
    assert mm.blocked.any()
    assert (peak[mm.blocked] > cfg.blocked_height_m).all()
    # Nothing seen lies beyond the see range.
    rows, cols = np.nonzero(mm.seen)
    reach = cfg.see_range_m / small.cell_size_m + 1
    assert (np.hypot(rows - s.row, cols - s.col) <= reach).all()
    # The ground truth agrees on most cells that looked drivable.
    from usarteam.scene.cells import CellClass

    drivable = mm.seen & ~mm.blocked
    assert (small.terrain[drivable] != CellClass.NON_CLIMBABLE).mean() > 0.8


def test_modes_registered_and_coverage_measured(small) -> None:
    assert {"teleop", "auto", "semi", "frontier"} <= set(MODES)
    auto = run_trial(small, 2, "auto", 1)
    assert auto.metrics.operator_control_time_s == 0.0
    assert auto.metrics.coverage_pct == pytest.approx(
        coverage_pct(small, auto.outcome.team_map.merged), abs=1e-3
    )


# ---------------------------------------------------------------- the semi operator


def test_semi_operator_with_a_profile_serves_requests(small) -> None:
    p = sample_participants(2, np.random.default_rng(7))[1]
    op = make_operator("semi", p)
    trial = run_trial(small, 2, "semi", 1, operator=op)
    log = trial.outcome.log
    assert log.requests and len(op.served) == len(log.requests)
    assert len(log.verdicts) >= 1
    # The delays are the person's, drawn per event: take-over follows the request after a
    # reaction time around the participant's median (not the fixed 2.0 s default).
    t = p.timings()
    first_req = log.requests[0]
    first_iv = log.intervals[0]
    lag = first_iv.start_s - first_req.time_s
    assert lag > 0
    assert t.reaction_s * np.exp(-5 * t.within_sigma) <= lag
    assert lag <= t.reaction_s * np.exp(5 * t.within_sigma) + 1.0
    # The fixed-time operator: 2.0 s after it notices the request (at the next clock advance).
    plain = run_trial(small, 2, "semi", 1)
    plain_lag = plain.outcome.log.intervals[0].start_s - plain.outcome.log.requests[0].time_s
    assert 2.0 <= plain_lag <= 3.0


def test_semi_operator_verdicts_follow_the_participants_rates(small) -> None:
    never = replace(median_participant(), d_prime=0.0, criterion=6.0)
    op = make_operator("semi", never)
    trial = run_trial(small, 2, "semi", 1, operator=op)
    verdicts = trial.outcome.log.verdicts
    assert verdicts and not any(v[3] for v in verdicts)
    sure = replace(median_participant(), d_prime=0.0, criterion=-6.0)
    op = make_operator("semi", sure)
    verdicts = run_trial(small, 2, "semi", 1, operator=op).outcome.log.verdicts
    assert verdicts and all(v[3] for v in verdicts)


def test_painted_samples_carry_the_top_height_the_pixels_show(small) -> None:
    world = World(small, 2, seed=0)
    world.reset(seed=0)
    s = small.starts[0]
    for heading in (0, 3, 6):
        frame = world.render_view(s.row, s.col, heading)
        p = frame.painted
        assert p is not None and p.z_m is not None and p.z_m.shape == p.pixels.shape
        sky = np.isnan(p.xy_m[:, 0])
        assert np.isnan(p.z_m[sky]).all() and np.isfinite(p.z_m[~sky]).all()
        # Every pixel of a sample shows a point at or below the sample's top.
        top = {}
        for (x, y), z in zip(p.xy_m[~sky].tolist(), p.z_m[~sky].tolist(), strict=True):
            top[(x, y)] = max(top.get((x, y), -np.inf), z)
        pts = frame.points_m.reshape(-1, 3)
        pts = pts[np.isfinite(pts[:, 0])]
        for x, y, z in pts[:: max(1, len(pts) // 2000)].tolist():
            assert z <= top[(x, y)] + 1e-5
