"""Simulated study participants: per-person timings, errors and judgement, with practice.

Each participant is a :class:`ParticipantProfile` drawn by :func:`sample_participants` from
the distributions of a :class:`PopulationConfig`. ``docs/operators.md`` gives every
distribution with its formula and source, and says which values the literature supports and
which are modelling choices. In short:

* **times** (reaction to an alert, task switching, keystroke, mental preparation) are
  log-normal across people (a participant's median) and log-normal within a person (each
  event draws around that median): reaction-time distributions are right-skewed;
* **driving error** is the probability that a driving command sends a wrong primitive;
* **victim recognition** follows signal-detection theory: a sensitivity ``d'`` and a
  criterion ``c`` per person give the hit rate ``H = Phi(d'/2 - c)`` and the false-alarm rate
  ``F = Phi(-d'/2 - c)`` per judgement;
* **"the mission looks done"**: a patience (how long without seeing new space the person keeps
  going);
* **practice**: the power law of practice scales times and the error rate with the trial's
  position in the participant's sequence (:meth:`ParticipantProfile.at_trial`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_POPULATION",
    "OperatorTimings",
    "ParticipantProfile",
    "PopulationConfig",
    "median_participant",
    "sample_participants",
]


def _phi(x: float) -> float:
    """Standard normal CDF."""
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _check_non_negative(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class PopulationConfig:
    """Distributions the participants are drawn from (see ``docs/operators.md``).

    ``*_median_*`` is the population median of a log-normal across people and
    ``*_between_sigma`` its log-space standard deviation; ``within_sigma`` is the log-space
    standard deviation of one person's single events around that person's median.
    """

    reaction_median_s: float = 1.25
    """Reaction to an alert on the console (a help request appearing): Green (2000)'s
    perception-response time to an unexpected but common signal (1.25 s; 0.75 s expected,
    1.5 s surprise)."""
    reaction_between_sigma: float = 0.25
    """Spread across people of the reaction time (95 % of medians within 0.77-2.0 s, which
    spans Green's expected-to-surprise range). Modelling choice."""
    switch_median_s: float = 2.5
    """Task switching: from taking a robot over to its first command (finding its camera view
    and map position, regaining its situation). Multi-robot studies measure switch costs of
    seconds (Goodrich, Quigley & Cosenzo 2005; Squire et al. 2006); the value is a modelling
    choice within that range."""
    switch_between_sigma: float = 0.35
    """Spread across people of the switching time. Modelling choice."""
    keystroke_median_s: float = 0.28
    """Time per driving command, motor part: the keystroke-level model's K for an average
    non-secretary typist (Card, Moran & Newell 1980; 0.12 s good typist to 0.5 s random
    letters)."""
    keystroke_between_sigma: float = 0.35
    """Spread across people of K (95 % of medians within 0.14-0.56 s: CMN's range of skill)."""
    mental_median_s: float = 1.35
    """Mental preparation before a command that starts a new decision (a turn, a new leg, a
    tag): the keystroke-level model's M (Card, Moran & Newell 1980)."""
    mental_between_sigma: float = 0.2
    """Spread across people of M. Modelling choice."""
    within_sigma: float = 0.3
    """Log-space spread of one person's single events around their medians (a coefficient of
    variation ~0.3, typical of reaction-time distributions; Luce 1986). Modelling choice."""
    drive_error_median: float = 0.02
    """Probability that a driving command is a wrong primitive (a slip: another move or turn
    than meant). THERP's nominal error of selecting a wrong control is 0.001-0.003, times 2-5
    under moderate to high stress (Swain & Guttmann 1983); 0.02 for novices on a gamepad is a
    modelling choice above that range."""
    drive_error_between_sigma: float = 0.6
    """Spread across people of the driving-error probability (log-normal). Modelling choice."""
    drive_error_max: float = 0.2
    """Cap on a drawn driving-error probability."""
    d_prime_mean: float = 2.5
    """Mean sensitivity ``d'`` of recognising a victim on the camera frame (signal-detection
    theory, Green & Swets 1966; Macmillan & Creelman 2005). Modelling choice: a clear, close
    target in a 320x240 frame."""
    d_prime_sd: float = 0.5
    """Spread across people of ``d'`` (normal, clipped to ``[0.5, 4.5]``). Modelling choice."""
    criterion_mean: float = 0.0
    """Mean criterion ``c`` (0: unbiased; > 0 conservative). Modelling choice."""
    criterion_sd: float = 0.3
    """Spread across people of ``c`` (normal). Modelling choice."""
    patience_median_s: float = 90.0
    """"The mission looks done": how long a person keeps exploring without seeing any new
    space before stopping (satisficing, Simon 1955; leaving a patch when its yield drops,
    Charnov 1976, Pirolli & Card 1999). The value is a modelling choice."""
    patience_between_sigma: float = 0.5
    """Spread across people of the patience (log-normal). Modelling choice."""
    learning_alpha_mean: float = 0.4
    """Exponent of the power law of practice ``T_k = T_1 (1 + k / n0)^-alpha``: Card, Moran &
    Newell (1983) give alpha = 0.4 (range 0.2-0.6; Newell & Rosenbloom 1981)."""
    learning_alpha_sd: float = 0.1
    """Spread across people of alpha (normal, clipped to ``[0.2, 0.6]``)."""
    prior_practice_trials: float = 2.0
    """``n0``: practice before the first trial (the 10-minute training), in trial-equivalents.
    Modelling choice: larger values flatten the practice effect."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("criterion_mean",):
                if not (isinstance(value, int | float) and math.isfinite(value)):
                    raise ValueError(f"PopulationConfig.{f.name} must be finite, got {value!r}")
            elif f.name.endswith(("_sigma", "_sd")):
                _check_non_negative(f"PopulationConfig.{f.name}", value)
            else:
                _check_positive(f"PopulationConfig.{f.name}", value)
        if not self.drive_error_median < self.drive_error_max <= 1.0:
            raise ValueError(
                "PopulationConfig needs drive_error_median < drive_error_max <= 1, got "
                f"{self.drive_error_median!r} and {self.drive_error_max!r}"
            )


DEFAULT_POPULATION = PopulationConfig()


@dataclass(frozen=True)
class OperatorTimings:
    """What an operator model uses for one trial: a participant's values at that trial."""

    reaction_s: float
    """Median reaction time to an alert."""
    switch_s: float
    """Median task-switching time (take a robot over -> first command)."""
    keystroke_s: float
    """Median motor time of one driving command (K)."""
    mental_s: float
    """Median mental preparation before a new decision (M)."""
    within_sigma: float
    """Log-space spread of single events around these medians."""
    drive_error_p: float
    """Probability that a driving command is a wrong primitive."""
    hit_rate: float
    """P(says "victim" | a victim is there), per judgement."""
    false_alarm_rate: float
    """P(says "victim" | no victim there), per judgement."""
    patience_s: float
    """Stop exploring after this long without seeing new space."""

    def draw(self, median_s: float, rng: np.random.Generator) -> float:
        """One event's duration around ``median_s`` (log-normal with :attr:`within_sigma`)."""
        if self.within_sigma <= 0:
            return float(median_s)
        return float(median_s * math.exp(self.within_sigma * rng.standard_normal()))


@dataclass(frozen=True)
class ParticipantProfile:
    """One simulated participant: values at their first trial, and how practice changes them.

    Build with :func:`sample_participants`; :meth:`at_trial` gives the same person at a later
    trial, :meth:`timings` the values an operator model uses.
    """

    participant: int
    """Index in the sampled population (0-based)."""
    reaction_s: float
    """Median reaction time to an alert at the first trial."""
    switch_s: float
    """Median task-switching time at the first trial."""
    keystroke_s: float
    """Median K at the first trial."""
    mental_s: float
    """Median M at the first trial."""
    within_sigma: float
    """Log-space spread of single events."""
    drive_error_p: float
    """Driving-error probability at the first trial."""
    d_prime: float
    """Victim-recognition sensitivity."""
    criterion: float
    """Victim-recognition criterion (> 0: conservative)."""
    patience_s: float
    """Time without new space after which the person stops exploring."""
    learning_alpha: float
    """Exponent of the power law of practice."""
    prior_practice_trials: float
    """``n0`` of the power law (practice before the first trial, in trials)."""
    trial: int = 0
    """Position of the trial this profile is for in the participant's sequence (0: first)."""

    def __post_init__(self) -> None:
        if isinstance(self.trial, bool) or not isinstance(self.trial, int) or self.trial < 0:
            raise ValueError(f"ParticipantProfile.trial must be an int >= 0, got {self.trial!r}")
        for name in (
            "reaction_s",
            "switch_s",
            "keystroke_s",
            "mental_s",
            "patience_s",
            "prior_practice_trials",
        ):
            _check_positive(f"ParticipantProfile.{name}", getattr(self, name))
        for name in ("within_sigma", "learning_alpha", "d_prime"):
            _check_non_negative(f"ParticipantProfile.{name}", getattr(self, name))
        if not (isinstance(self.criterion, int | float) and math.isfinite(self.criterion)):
            raise ValueError(f"ParticipantProfile.criterion must be finite, got {self.criterion!r}")
        if not (isinstance(self.drive_error_p, int | float) and 0.0 <= self.drive_error_p <= 1.0):
            raise ValueError(
                f"ParticipantProfile.drive_error_p must be in [0, 1], got {self.drive_error_p!r}"
            )

    # ------------------------------------------------------------------ practice

    @property
    def practice_factor(self) -> float:
        """``(1 + trial / n0) ** -alpha``: the power law of practice at :attr:`trial`."""
        return float((1.0 + self.trial / self.prior_practice_trials) ** -self.learning_alpha)

    def at_trial(self, order: int) -> ParticipantProfile:
        """The same participant at position ``order`` (0-based) of their trial sequence.

        Times and the driving-error probability scale by :attr:`practice_factor` (see
        :meth:`timings`); recognition and patience do not change with practice.

        Raises:
            ValueError: ``order`` is not an int >= 0.
        """
        if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
            raise ValueError(f"trial order must be an int >= 0 (0 = first trial), got {order!r}")
        return replace(self, trial=int(order))

    def timings(self) -> OperatorTimings:
        """The values an operator model uses at this profile's :attr:`trial`."""
        f = self.practice_factor
        return OperatorTimings(
            reaction_s=self.reaction_s * f,
            switch_s=self.switch_s * f,
            keystroke_s=self.keystroke_s * f,
            mental_s=self.mental_s * f,
            within_sigma=self.within_sigma,
            drive_error_p=self.drive_error_p * f,
            hit_rate=_phi(self.d_prime / 2.0 - self.criterion),
            false_alarm_rate=_phi(-self.d_prime / 2.0 - self.criterion),
            patience_s=self.patience_s,
        )

    # ------------------------------------------------------------------ records

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values (the results records' ``operator`` field)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ParticipantProfile:
        """Inverse of :meth:`to_dict`.

        Raises:
            ValueError: Missing or unknown keys, or a bad value (the message names it).
        """
        if not isinstance(data, dict):
            raise ValueError(f"a participant profile must be a mapping, got {type(data).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"participant profile: unknown field(s) {unknown}")
        required = {f.name for f in fields(cls) if f.name != "trial"}
        missing = sorted(required - set(data))
        if missing:
            raise ValueError(f"participant profile: missing field(s) {missing}")
        return cls(**data)


def median_participant(config: PopulationConfig = DEFAULT_POPULATION) -> ParticipantProfile:
    """The population's median person (every parameter at its median or mean): the operator
    used when no participant is given."""
    c = config
    return ParticipantProfile(
        participant=-1,
        reaction_s=c.reaction_median_s,
        switch_s=c.switch_median_s,
        keystroke_s=c.keystroke_median_s,
        mental_s=c.mental_median_s,
        within_sigma=c.within_sigma,
        drive_error_p=c.drive_error_median,
        d_prime=c.d_prime_mean,
        criterion=c.criterion_mean,
        patience_s=c.patience_median_s,
        learning_alpha=c.learning_alpha_mean,
        prior_practice_trials=c.prior_practice_trials,
    )


def _lognormal(rng: np.random.Generator, median: float, sigma: float) -> float:
    return float(median * math.exp(sigma * rng.standard_normal()))


def sample_participants(
    n: int, rng: np.random.Generator, config: PopulationConfig = DEFAULT_POPULATION
) -> list[ParticipantProfile]:
    """Draw ``n`` participants.

    Participant ``i`` draws from its own child generator (``rng.spawn(n)``), so the first
    ``k`` participants are the same whether ``n`` is ``k`` or more.

    Args:
        n: How many participants.
        rng: The experiment's generator (one seed drives everything).
        config: The population's distributions.

    Raises:
        ValueError: ``n`` is not an int >= 0.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ValueError(f"number of participants must be an int >= 0, got {n!r}")
    c = config
    out = []
    for i, child in enumerate(rng.spawn(int(n))):
        err = min(_lognormal(child, c.drive_error_median, c.drive_error_between_sigma), 1.0)
        out.append(
            ParticipantProfile(
                participant=i,
                reaction_s=_lognormal(child, c.reaction_median_s, c.reaction_between_sigma),
                switch_s=_lognormal(child, c.switch_median_s, c.switch_between_sigma),
                keystroke_s=_lognormal(child, c.keystroke_median_s, c.keystroke_between_sigma),
                mental_s=_lognormal(child, c.mental_median_s, c.mental_between_sigma),
                within_sigma=c.within_sigma,
                drive_error_p=min(err, c.drive_error_max),
                d_prime=float(np.clip(child.normal(c.d_prime_mean, c.d_prime_sd), 0.5, 4.5)),
                criterion=float(child.normal(c.criterion_mean, c.criterion_sd)),
                patience_s=_lognormal(child, c.patience_median_s, c.patience_between_sigma),
                learning_alpha=float(
                    np.clip(child.normal(c.learning_alpha_mean, c.learning_alpha_sd), 0.2, 0.6)
                ),
                prior_practice_trials=c.prior_practice_trials,
            )
        )
    return out
