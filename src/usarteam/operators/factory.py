"""The operator of a study mode: who sits at the console."""

from __future__ import annotations

from usarteam.control.mission import Operator
from usarteam.operators.population import ParticipantProfile

OPERATOR_MODES = ("semi", "teleop")
"""Modes with somebody at the console; every other mode has nobody there."""


def make_operator(mode: str, profile: ParticipantProfile | None) -> Operator | None:
    """The simulated operator of ``mode`` for participant ``profile``.

    Args:
        mode: ``"teleop"``: a :class:`~usarteam.operators.teleop.Teleoperator` driving every
            robot; ``"semi"``: the :class:`~usarteam.operators.scripted.ScriptedOperator`
            serving help requests; any other mode (``"auto"``, the baselines): ``None``.
        profile: The participant at the trial (``profile.at_trial(order)``); ``None``: the
            teleoperator is the population's median person and the semi operator keeps its
            fixed default timings.

    Returns:
        The operator, or ``None`` when nobody is at the console in ``mode``.
    """
    if mode == "teleop":
        from usarteam.operators.teleop import Teleoperator

        return Teleoperator(profile)
    if mode == "semi":
        from usarteam.operators.scripted import ScriptedOperator

        return ScriptedOperator() if profile is None else ScriptedOperator.from_profile(profile)
    return None
