"""The empty-cycle rule: a robot whose every Root option ends at once waits instead of looping.

Regression test from the ratio study: trial ``P02/semi/15`` of the default design once stopped
on the controller's zero-time guard (Select -> Standby -> ESS over and over). The trial is
replayed as it ran then, without the camera's ``look_sides`` rule (which changes what the
camera renders, hence the mission, and no longer leads this trial there).
"""

from __future__ import annotations

from usarteam.control.mission import MissionConfig
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.experiments.design import design_for, experiment_scene
from usarteam.experiments.trial import run_trial
from usarteam.operators import make_operator


def test_the_study_trial_that_looped_now_finishes() -> None:
    spec = next(s for s in design_for("ratio").trials if s.key == "P02/semi/15")
    controller = SemiAutonomousController(SemiConfig(look_sides=False))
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
