"""Simulated participants: drawn as documented (distribution checks), deterministic, records."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from usarteam.operators import (
    ParticipantProfile,
    PopulationConfig,
    make_operator,
    median_participant,
    sample_participants,
)
from usarteam.operators.scripted import ScriptedOperator
from usarteam.operators.teleop import Teleoperator

N = 4000


@pytest.fixture(scope="module")
def many() -> list[ParticipantProfile]:
    return sample_participants(N, np.random.default_rng(123))


def _log_stats(values: list[float]) -> tuple[float, float]:
    logs = np.log(np.asarray(values))
    return float(np.exp(np.median(logs))), float(np.std(logs))


@pytest.mark.parametrize(
    ("field", "median", "sigma"),
    [
        ("reaction_s", "reaction_median_s", "reaction_between_sigma"),
        ("switch_s", "switch_median_s", "switch_between_sigma"),
        ("keystroke_s", "keystroke_median_s", "keystroke_between_sigma"),
        ("mental_s", "mental_median_s", "mental_between_sigma"),
        ("patience_s", "patience_median_s", "patience_between_sigma"),
    ],
)
def test_times_are_lognormal_with_the_documented_median_and_spread(
    many: list[ParticipantProfile], field: str, median: str, sigma: str
) -> None:
    cfg = PopulationConfig()
    m, s = _log_stats([getattr(p, field) for p in many])
    # Standard errors at N = 4000: median ~2 %, log-sd ~1.1 %.
    assert m == pytest.approx(getattr(cfg, median), rel=0.06)
    assert s == pytest.approx(getattr(cfg, sigma), rel=0.06)


def test_driving_error_lognormal_and_capped(many: list[ParticipantProfile]) -> None:
    cfg = PopulationConfig()
    errs = np.array([p.drive_error_p for p in many])
    assert errs.max() <= cfg.drive_error_max
    assert float(np.median(errs)) == pytest.approx(cfg.drive_error_median, rel=0.06)
    # Capping touches only the far tail (log-sd 0.6: 0.2 is 3.8 sigma above the median).
    assert np.mean(errs == cfg.drive_error_max) < 0.001


def test_signal_detection_parameters_and_rates(many: list[ParticipantProfile]) -> None:
    cfg = PopulationConfig()
    d = np.array([p.d_prime for p in many])
    c = np.array([p.criterion for p in many])
    assert d.mean() == pytest.approx(cfg.d_prime_mean, abs=0.03)
    assert d.std() == pytest.approx(cfg.d_prime_sd, rel=0.06)
    assert c.mean() == pytest.approx(cfg.criterion_mean, abs=0.02)
    assert c.std() == pytest.approx(cfg.criterion_sd, rel=0.06)
    # H = Phi(d'/2 - c), F = Phi(-d'/2 - c): for d' = 2.5, c = 0, H = 0.894, F = 0.106.
    t = median_participant().timings()
    assert t.hit_rate == pytest.approx(0.8944, abs=1e-4)
    assert t.false_alarm_rate == pytest.approx(0.1056, abs=1e-4)
    # z(H) - z(F) gives d' back for every participant.
    from statistics import NormalDist

    z = NormalDist().inv_cdf
    for p in many[:50]:
        tm = p.timings()
        assert z(tm.hit_rate) - z(tm.false_alarm_rate) == pytest.approx(p.d_prime, abs=1e-6)


def test_learning_alpha_in_the_power_law_range(many: list[ParticipantProfile]) -> None:
    a = np.array([p.learning_alpha for p in many])
    assert a.min() >= 0.2 and a.max() <= 0.6
    assert a.mean() == pytest.approx(0.4, abs=0.01)


def test_at_trial_follows_the_power_law_of_practice() -> None:
    p = sample_participants(1, np.random.default_rng(5))[0]
    first = p.at_trial(0).timings()
    for k in range(1, 8):
        later = p.at_trial(k)
        f = (1 + k / p.prior_practice_trials) ** -p.learning_alpha
        t = later.timings()
        assert later.practice_factor == pytest.approx(f)
        assert t.reaction_s == pytest.approx(first.reaction_s * f)
        assert t.switch_s == pytest.approx(first.switch_s * f)
        assert t.keystroke_s == pytest.approx(first.keystroke_s * f)
        assert t.mental_s == pytest.approx(first.mental_s * f)
        assert t.drive_error_p == pytest.approx(first.drive_error_p * f)
        # Recognition and patience do not change with practice.
        assert t.hit_rate == first.hit_rate and t.patience_s == first.patience_s
    # at_trial is from the participant, not cumulative.
    assert p.at_trial(3).at_trial(5) == p.at_trial(5)
    with pytest.raises(ValueError, match="trial order"):
        p.at_trial(-1)


def test_within_person_events_spread_as_documented() -> None:
    t = median_participant().timings()
    rng = np.random.default_rng(9)
    draws = np.array([t.draw(2.0, rng) for _ in range(N)])
    m, s = _log_stats(list(draws))
    assert m == pytest.approx(2.0, rel=0.03)
    assert s == pytest.approx(PopulationConfig().within_sigma, rel=0.06)


def test_same_seed_same_participants_and_prefix_stable() -> None:
    a = sample_participants(21, np.random.default_rng(42))
    b = sample_participants(21, np.random.default_rng(42))
    c = sample_participants(13, np.random.default_rng(42))
    assert a == b
    assert a[:13] == c
    assert sample_participants(21, np.random.default_rng(43)) != a
    assert [p.participant for p in a] == list(range(21))


def test_profile_round_trips_through_json() -> None:
    p = sample_participants(3, np.random.default_rng(1))[2].at_trial(4)
    back = ParticipantProfile.from_dict(json.loads(json.dumps(p.to_dict())))
    assert back == p
    d = p.to_dict()
    d["bogus"] = 1
    with pytest.raises(ValueError, match="unknown field"):
        ParticipantProfile.from_dict(d)
    d = p.to_dict()
    del d["d_prime"]
    with pytest.raises(ValueError, match="missing field"):
        ParticipantProfile.from_dict(d)
    d = p.to_dict()
    d["reaction_s"] = -1.0
    with pytest.raises(ValueError, match="reaction_s"):
        ParticipantProfile.from_dict(d)


def test_bad_population_settings_are_one_clear_error() -> None:
    with pytest.raises(ValueError, match="reaction_median_s"):
        PopulationConfig(reaction_median_s=0.0)
    with pytest.raises(ValueError, match="drive_error"):
        PopulationConfig(drive_error_median=0.5, drive_error_max=0.2)
    with pytest.raises(ValueError, match="number of participants"):
        sample_participants(-1, np.random.default_rng(0))
    assert math.isfinite(PopulationConfig().criterion_mean)


def test_make_operator_by_mode() -> None:
    p = sample_participants(1, np.random.default_rng(2))[0].at_trial(2)
    tele = make_operator("teleop", p)
    assert isinstance(tele, Teleoperator) and tele.profile == p
    assert isinstance(make_operator("teleop", None), Teleoperator)
    semi = make_operator("semi", p)
    assert isinstance(semi, ScriptedOperator) and semi.timings == p.timings()
    plain = make_operator("semi", None)
    assert isinstance(plain, ScriptedOperator) and plain.timings is None
    for mode in ("auto", "frontier", "direction", "coordinated", "anything"):
        assert make_operator(mode, p) is None
