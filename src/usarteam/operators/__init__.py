"""Operators acting through the console: the scripted supervisor, the simulated teleoperator,
and the population of simulated participants they are drawn from."""

from usarteam.operators.factory import OPERATOR_MODES, make_operator
from usarteam.operators.population import (
    OperatorTimings,
    ParticipantProfile,
    PopulationConfig,
    median_participant,
    sample_participants,
)

__all__ = [
    "OPERATOR_MODES",
    "OperatorTimings",
    "ParticipantProfile",
    "PopulationConfig",
    "make_operator",
    "median_participant",
    "sample_participants",
]
