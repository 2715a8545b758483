"""One trial: a scene, a team, a mode, a seed -> a mission and its metrics."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from usarteam.control.base import TeamController
from usarteam.control.frontier import NearestFrontierExplorer
from usarteam.control.mission import MissionConfig, MissionOutcome, Operator, run_mission
from usarteam.experiments.metrics import (
    MissionMetrics,
    TagRecord,
    coverage_pct,
    match_tags,
    victims_found_pct,
)
from usarteam.scene.types import Scene
from usarteam.world import WorldConfig

MODES = ("frontier", "semi", "teleop", "auto", "direction", "coordinated")
"""Modes ``usarteam run`` knows: the nearest-frontier baseline; the MAXQ semi-autonomous
controller with a scripted operator serving its help requests (``semi``) or with nobody at
the console (``auto``); teleoperation (``teleop``: every robot MAN, driven one at a time by
the simulated teleoperator of :mod:`usarteam.operators.teleop`); the direction-based reactive
explorer and the coordinated (utility-based) frontier assignment (docs/baselines.md)."""

TELEOPERATED_MODES = ("teleop",)
"""Modes run with ``MissionConfig(teleoperation=True)``."""


def make_controller(mode: str) -> tuple[TeamController, Operator | None]:
    """The controller (and operator) of a mode.

    Raises:
        ValueError: Unknown mode.
    """
    if mode == "frontier":
        return NearestFrontierExplorer(), None
    if mode == "direction":
        from usarteam.control.direction import DirectionExplorer

        return DirectionExplorer(), None
    if mode == "coordinated":
        from usarteam.control.coordinated import CoordinatedExplorer

        return CoordinatedExplorer(), None
    if mode == "semi":
        from usarteam.control.semi import SemiAutonomousController
        from usarteam.operators.scripted import ScriptedOperator

        return SemiAutonomousController(), ScriptedOperator()
    if mode == "auto":
        from usarteam.control.semi import SemiAutonomousController

        return SemiAutonomousController(), None
    if mode == "teleop":
        from usarteam.operators.teleop import NoAutonomy, Teleoperator

        return NoAutonomy(), Teleoperator()
    raise ValueError(f"unknown mode {mode!r}; expected one of {', '.join(MODES)}")


def compute_metrics(outcome: MissionOutcome, mode: str, seed: int | None) -> MissionMetrics:
    """The paper's metrics of a finished mission."""
    scene = outcome.scene
    world = outcome.world
    tags = [TagRecord(t.robot, t.row, t.col, t.time_s) for t in world.tags]
    found, false_tags = match_tags(scene, tags)
    control_s = outcome.log.control_time_s(world.time_s)
    reasons = Counter(r.reason.name.lower() for r in outcome.log.requests)
    return MissionMetrics(
        scene=scene.name,
        robots=world.n_robots,
        mode=mode,
        seed=seed,
        coverage_pct=round(coverage_pct(scene, outcome.team_map.merged), 3),
        victims_found_pct=round(victims_found_pct(scene, found), 3),
        victims_total=len(scene.victims),
        false_tags=false_tags,
        collisions=int(world.collisions.sum()),
        collisions_environment=int(world.env_collisions.sum()),
        collisions_robot=int(world.robot_collisions.sum()),
        exploration_time_s=round(float(world.time_s), 3),
        operator_control_time_s=round(control_s, 3),
        interaction_effort=round(control_s / world.time_s, 5) if world.time_s > 0 else 0.0,
        primitives=outcome.primitives,
        help_requests=dict(sorted(reasons.items())),
        ended_by=outcome.ended_by,
    )


@dataclass
class Trial:
    """A finished trial: the raw outcome and its metrics."""

    outcome: MissionOutcome
    metrics: MissionMetrics


def run_trial(
    scene: Scene,
    n_robots: int,
    mode: str,
    seed: int,
    *,
    controller: TeamController | None = None,
    operator: Operator | None = None,
    world_config: WorldConfig | None = None,
    config: MissionConfig | None = None,
) -> Trial:
    """Run one mission in ``mode`` and compute its metrics.

    Args:
        scene: The scene.
        n_robots: Team size.
        mode: One of :data:`MODES` (ignored for the controller when ``controller`` is given).
        seed: The trial's one seed.
        controller: Use this controller instead of the mode's default.
        operator: Use this operator instead of the mode's default.
        world_config: World settings.
        config: Mission limits (teleoperated modes always run with ``teleoperation=True``).
    """
    if controller is None:
        controller, default_op = make_controller(mode)
        operator = operator if operator is not None else default_op
    if mode in TELEOPERATED_MODES:
        config = replace(config if config is not None else MissionConfig(), teleoperation=True)
    outcome = run_mission(
        scene,
        n_robots,
        controller,
        seed=np.random.default_rng(seed),
        world_config=world_config,
        operator=operator,
        config=config if config is not None else MissionConfig(),
    )
    return Trial(outcome, compute_metrics(outcome, mode, seed))
