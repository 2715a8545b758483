"""Fixed results of today's missions, and the steppable Mission giving the same ones.

The digests below are of ``MissionMetrics.to_dict()``, the merged map and the trails of
missions run with the shipped model. A change that is meant to change mission results (a
retrained model, a new rule) updates them in the same commit and says why; a speed-up or a
refactor must leave them alone.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from usarteam.control.frontier import NearestFrontierExplorer
from usarteam.control.mission import Mission, MissionConfig, run_mission
from usarteam.experiments.trial import compute_metrics, make_controller, run_trial
from usarteam.scene import builtin_scene
from usarteam.world.types import Primitive

# (scene, robots, mode, seed) -> (metrics digest, map digest, trails digest)
DIGESTS = {
    ("default", 10, "semi", 0): ("30201c2d4c07a956", "100a4387b03eb5bf", "464002ba63e0a0b0"),
    ("default", 10, "frontier", 0): ("8a04b78ba724eb08", "8c17660d3a0a4dca", "1752430b81b4bf24"),
    ("study-5", 5, "semi", 1): ("6b8e084019aa9aae", "47eb17971d7f1f5e", "d444375ccf1c545b"),
}


def _digests(metrics: dict, outcome) -> tuple[str, str, str]:
    m = hashlib.sha256(json.dumps(metrics, sort_keys=True).encode()).hexdigest()[:16]
    t = hashlib.sha256(json.dumps(outcome.trails).encode()).hexdigest()[:16]
    return m, outcome.team_map.digest()[:16], t


@pytest.mark.parametrize("case", sorted(DIGESTS))
def test_missions_match_the_recorded_digests(case) -> None:
    name, n, mode, seed = case
    trial = run_trial(builtin_scene(name), n, mode, seed)
    assert _digests(trial.metrics.to_dict(), trial.outcome) == DIGESTS[case]


def test_advance_to_in_slices_gives_the_run_mission_result() -> None:
    scene = builtin_scene("study-5")
    ref = run_trial(scene, 5, "semi", 1)
    controller, operator = make_controller("semi")
    mission = Mission(scene, 5, controller, seed=np.random.default_rng(1), operator=operator)
    t = 0.0
    while not mission.done:
        t += 0.7
        mission.advance_to(t)
        assert mission.time_s <= mission.now_s <= t + 1e-9
    outcome = mission.outcome()
    got = compute_metrics(outcome, "semi", 1)
    assert got.to_dict() == ref.metrics.to_dict()
    assert outcome.trails == ref.outcome.trails
    assert outcome.team_map.digest() == ref.outcome.team_map.digest()


def test_commands_between_calls_are_taken_in_order() -> None:
    scene = builtin_scene("cluttered-96")
    mission = Mission(
        scene,
        2,
        NearestFrontierExplorer(),
        seed=0,
        config=MissionConfig(teleoperation=True),
    )
    assert mission.advance_to(3.0) == 0  # everybody waits for the operator
    assert mission.now_s == pytest.approx(3.0)
    assert mission.time_s == 0.0  # no event yet: the world clock moves when a command comes
    console = mission.console
    start = (int(mission.world.rows[0]), int(mission.world.cols[0]), int(mission.world.headings[0]))
    console.take_control(0)
    console.drive(0, Primitive.ROTATE_LEFT)
    console.drive(0, Primitive.ROTATE_RIGHT)
    mission.advance_to(10.0)
    assert mission.primitives == 2
    assert mission.world.headings[0] == start[2]  # left then right: back to the start heading
    assert [e[1] for e in console.log.events] == ["take_control", "drive", "drive"]
    assert console.log.events[0][0] == pytest.approx(3.0)
    assert not mission.done
    console.end_mission()
    mission.advance_to(11.0)
    assert mission.done and mission.ended_by == "operator"
    out = mission.outcome()
    # Ended when end_mission was given (at 10 s), controlled since the takeover at 3 s.
    assert out.time_s == pytest.approx(10.0)
    assert out.log.control_time_s(out.time_s) == pytest.approx(7.0)


def test_teleop_map_view_shows_only_visited_cells_and_tags() -> None:
    scene = builtin_scene("cluttered-96")
    mission = Mission(scene, 2, NearestFrontierExplorer(), seed=0)
    semi_view = mission.console.map_view()
    assert (semi_view != 0).sum() > mission.team_map.visited_any.sum()
    tele = Mission(
        scene, 2, NearestFrontierExplorer(), seed=0, config=MissionConfig(teleoperation=True)
    )
    grid = tele.console.map_view()
    assert set(np.unique(grid).tolist()) <= {0, 1, 4}
    assert np.array_equal(grid == 1, tele.team_map.visited_any)


def test_advance_to_refuses_the_past_and_stops_at_the_time_limit() -> None:
    scene = builtin_scene("cluttered-96")
    mission = Mission(
        scene, 1, NearestFrontierExplorer(), seed=0, config=MissionConfig(max_time_s=4.0)
    )
    mission.advance_to(2.0)
    with pytest.raises(ValueError, match="before the mission clock"):
        mission.advance_to(1.0)
    with pytest.raises(ValueError, match="finite"):
        mission.advance_to(float("nan"))
    mission.advance_to(100.0)
    assert mission.done and mission.ended_by == "time_limit"
    with pytest.raises(RuntimeError):
        Mission(scene, 1, NearestFrontierExplorer(), seed=0).outcome()


def test_run_mission_without_operator_in_teleop_stalls() -> None:
    out = run_mission(
        builtin_scene("cluttered-96"),
        2,
        NearestFrontierExplorer(),
        seed=0,
        config=MissionConfig(teleoperation=True),
    )
    assert out.ended_by == "stalled"
    assert out.primitives == 0
