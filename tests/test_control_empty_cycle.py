"""The empty-cycle rule: a robot whose every Root option ends at once waits instead of looping.

The ratio study's trials could stop on the controller's zero-time guard (Select -> Standby ->
ESS over and over). Trial ``P02/semi/10`` of that design, with the shipped model and the
default ``SemiConfig``, reaches that state (7 times): the rule must turn it into waits and let
the mission finish. A change of the model or of what perception maps can move the state to
another trial; ``controller.empty_cycles`` finds it.
"""

from __future__ import annotations

from usarteam.control.mission import MissionConfig
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.experiments.design import design_for, experiment_scene
from usarteam.experiments.trial import run_trial
from usarteam.operators import make_operator


def test_the_study_trial_that_looped_now_finishes() -> None:
    spec = next(s for s in design_for("ratio").trials if s.key == "P02/semi/10")
    controller = SemiAutonomousController(SemiConfig())
    operator = make_operator("semi", spec.profile.at_trial(spec.order))
    trial = run_trial(
        experiment_scene(spec.scene, spec.scene_seed),
        spec.robots,
        "semi",
        spec.seed,
        controller=controller,
        operator=operator,
        config=MissionConfig(max_time_s=spec.max_time_s, record_trails=False),
    )
    assert controller.empty_cycles >= 1  # the rule fired where the guard used to stop it
    assert trial.metrics.ended_by == "controller"
    assert trial.metrics.coverage_pct == 100.0
