"""The mission loop and the nearest-frontier baseline, end to end."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.control.base import Command, Mode, TeamController, TeamView
from usarteam.control.console import Console, ConsoleError
from usarteam.control.frontier import FrontierConfig, NearestFrontierExplorer, primitive_towards
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.experiments.metrics import coverage_pct
from usarteam.scene import builtin_scene
from usarteam.world.types import Primitive


@pytest.fixture(scope="module")
def small_scene():
    return builtin_scene("cluttered-96")


def test_primitive_towards_turns_the_short_way() -> None:
    assert primitive_towards(0, 0) == Primitive.FORWARD
    assert primitive_towards(0, 4) == Primitive.BACKWARD
    assert primitive_towards(0, 1) == Primitive.ROTATE_LEFT
    assert primitive_towards(0, 3) == Primitive.ROTATE_LEFT
    assert primitive_towards(0, 7) == Primitive.ROTATE_RIGHT
    assert primitive_towards(6, 0) == Primitive.ROTATE_LEFT


def test_frontier_explorer_covers_the_scene(small_scene) -> None:
    out = run_mission(small_scene, 2, NearestFrontierExplorer(), seed=3)
    assert out.ended_by == "controller"
    assert coverage_pct(small_scene, out.team_map.merged) >= 95.0
    assert out.primitives > 50
    assert out.world.time_s > 0
    # No reachable frontier is left at the end.
    assert not NearestFrontierExplorer().reachable_frontier(
        TeamView(
            out.world.time_s + 1,
            out.world.rows,
            out.world.cols,
            out.world.headings,
            out.team_map,
            out.world.render_camera,
        )
    )


def test_same_seed_same_mission(small_scene) -> None:
    a = run_mission(small_scene, 3, NearestFrontierExplorer(), seed=11)
    b = run_mission(small_scene, 3, NearestFrontierExplorer(), seed=11)
    assert a.primitives == b.primitives
    assert a.trails == b.trails
    assert a.team_map.digest() == b.team_map.digest()
    assert a.world.time_s == b.world.time_s


class _Spinner(TeamController):
    """Rotates for ever: used to check the limits."""

    def reset(self, view: TeamView, rng: np.random.Generator) -> None:
        pass

    def act(self, robot: int, view: TeamView) -> Command:
        return Command(Primitive.ROTATE_LEFT)

    def finished(self, view: TeamView) -> bool:
        return False


def test_time_and_primitive_limits(small_scene) -> None:
    out = run_mission(small_scene, 2, _Spinner(), seed=0, config=MissionConfig(max_time_s=5.0))
    assert out.ended_by == "time_limit"
    assert 5.0 <= out.world.time_s < 6.0
    out = run_mission(small_scene, 2, _Spinner(), seed=0, config=MissionConfig(max_primitives=7))
    assert out.ended_by == "primitive_limit"
    assert 7 <= out.primitives <= 8


class _Driver:
    """A scripted operator for the test: takes robot 1 at t=2 s, drives, hands back."""

    def __init__(self) -> None:
        self.t = 2.0
        self.stage = 0

    def reset(self, console: Console, rng: np.random.Generator) -> None:
        self.stage = 0

    def next_event_s(self) -> float:
        return self.t if self.stage < 2 else float("inf")

    def on_event(self, console: Console) -> None:
        if self.stage == 0:
            console.take_control(1)
            for _ in range(4):
                console.drive(1, Primitive.ROTATE_RIGHT)
            with pytest.raises(ConsoleError, match="still controls robot 1"):
                console.take_control(0)
            with pytest.raises(ConsoleError, match="AUTO"):
                console.drive(0, Primitive.FORWARD)
            self.stage, self.t = 1, 6.0
        else:
            console.hand_back(1)
            self.stage = 2

    def notify(self, console: Console) -> None:
        pass


def test_operator_takes_over_and_hands_back(small_scene) -> None:
    out = run_mission(
        small_scene,
        2,
        _Spinner(),
        seed=0,
        operator=_Driver(),
        config=MissionConfig(max_time_s=12.0),
    )
    changes = [(t, r, m) for t, r, m in out.mode_changes if r == 1]
    assert [m for _, _, m in changes] == [Mode.AUTO, Mode.MAN, Mode.AUTO]
    assert changes[1][0] == pytest.approx(2.0)
    assert changes[2][0] == pytest.approx(6.0)
    assert out.log.control_time_s(out.world.time_s) == pytest.approx(4.0)
    assert out.log.commands == 4
    with pytest.raises(ConsoleError, match="no robot 5"):
        out.console.take_control(5)


def test_a_bump_makes_the_cell_an_obstacle_in_the_map() -> None:
    from usarteam.mapping import TeamMap
    from usarteam.perception.terrain import TerrainObservation
    from usarteam.scene.cells import CellClass

    tm = TeamMap((4, 4), 2)
    i32 = np.array([0, 0, 1], dtype=np.int32)
    obs = TerrainObservation(
        robot=i32,
        row=np.array([1, 2, 1], dtype=np.int32),
        col=np.array([1, 2, 1], dtype=np.int32),
        cls=np.full(3, CellClass.OPEN, dtype=np.uint8),
        n_points=np.full(3, 9, dtype=np.int32),
        slope_deg=np.zeros(3, dtype=np.float32),
        step_m=np.zeros(3, dtype=np.float32),
        height_m=np.zeros(3, dtype=np.float32),
    )
    for _ in range(10):
        tm.update(obs)
    assert tm.merged[1, 1] == CellClass.OPEN
    tm.mark_blocked(np.array([1]), np.array([1]), np.array([1]))
    assert tm.merged[1, 1] == CellClass.NON_CLIMBABLE
    assert tm.robot_map(1)[1, 1] == CellClass.NON_CLIMBABLE
    assert tm.merged[2, 2] == CellClass.OPEN
    tm.mark_blocked(np.array([0]), np.array([-1]), np.array([9]))  # off the grid: ignored


def test_frontier_baseline_tags_confident_victims_only() -> None:
    from usarteam.experiments.trial import run_trial

    scene = builtin_scene("cluttered-96", seed=1)
    trial = run_trial(scene, 2, "frontier", 3)
    assert trial.metrics.false_tags == 0
    assert trial.metrics.victims_found_pct > 0
    assert trial.outcome.controller.camera_frames > 0
    off = run_trial(
        scene,
        2,
        "frontier",
        3,
        controller=NearestFrontierExplorer(FrontierConfig(identify_victims=False)),
    )
    assert off.metrics.victims_found_pct == 0 and not off.outcome.world.tags
