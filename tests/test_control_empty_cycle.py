"""The empty-cycle rule: a robot whose every Root option ends at once waits instead of looping.

A robot can reach the state where Select -> Standby -> ESS ends at once over and over (no
simulated time passing): the rule turns it into waits and lets the mission finish. With the
shipped model and the default ``SemiConfig``, the 15-robot mission on ``study-15`` layout 7
(scene and mission seed 7, the scripted operator) reaches that state (10 times). A change of
the model or of what perception maps can move the state to another mission;
``controller.empty_cycles`` finds it.
"""

from __future__ import annotations

from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.experiments.metrics import coverage_pct
from usarteam.operators.scripted import ScriptedOperator
from usarteam.scene import builtin_scene


def test_a_mission_that_reaches_the_empty_cycle_finishes() -> None:
    scene = builtin_scene("study-15", seed=7)
    controller = SemiAutonomousController(SemiConfig())
    out = run_mission(
        scene,
        15,
        controller,
        seed=7,
        operator=ScriptedOperator(),
        config=MissionConfig(max_time_s=1500.0, record_trails=False),
    )
    assert controller.empty_cycles >= 1  # the rule fired where the zero-time guard would stop
    assert out.ended_by == "controller"
    assert coverage_pct(scene, out.team_map.merged) == 100.0
