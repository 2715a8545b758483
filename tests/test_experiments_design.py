"""Study designs: counterbalancing, size orders, layouts, seeds, fingerprints; the help queue."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace

import numpy as np
import pytest

from usarteam.experiments.design import (
    BaselineConfig,
    RatioConfig,
    ScaleConfig,
    baseline_design,
    ratio_design,
    scale_design,
    scene_name_for_size,
)
from usarteam.experiments.metrics import help_queue


@dataclass(frozen=True)
class _Profile:
    """A participant double: the design only stores profiles and fingerprints their dicts."""

    skill: float

    def to_dict(self) -> dict:
        return {"skill": self.skill}

    def at_trial(self, order: int) -> _Profile:
        return self


def _sampler(n: int, rng: np.random.Generator) -> list[_Profile]:
    return [_Profile(float(x)) for x in rng.random(n)]


# The two-mode design with modes every build has; the ratio study proper is (semi, teleop).
RATIO = RatioConfig(participants=21, modes=("semi", "frontier"), seed=3)


def test_ratio_design_counterbalances_modes_and_randomises_size_orders() -> None:
    d = ratio_design(RATIO, sampler=_sampler)
    assert len(d.trials) == 21 * 2 * 4
    by_p: dict[str, list] = {}
    for t in d.trials:
        by_p.setdefault(t.participant, []).append(t)
    assert len(by_p) == 21
    first = Counter()
    size_orders = set()
    for trials in by_p.values():
        assert [t.order for t in trials] == list(range(8))
        modes = [t.mode for t in trials]
        # one block per mode, never interleaved
        assert modes[:4] == [modes[0]] * 4 and modes[4:] == [modes[4]] * 4
        assert modes[0] != modes[4]
        first[modes[0]] += 1
        for block in (trials[:4], trials[4:]):
            sizes = [t.robots for t in block]
            assert sorted(sizes) == [5, 10, 15, 20]
            size_orders.add(tuple(sizes))
        assert len({t.profile for t in trials}) == 1
    # 21 participants: 11 start with one mode, 10 with the other (half and half)
    assert sorted(first.values()) == [10, 11]
    # randomised per participant and mode: many different orders among 42 blocks
    assert len(size_orders) > 10
    assert {t.scene for t in d.trials} == {"study-5", "study-10", "study-15", "study-20"}


def test_ratio_design_is_a_function_of_its_seed() -> None:
    a = ratio_design(RATIO, sampler=_sampler)
    b = ratio_design(RATIO, sampler=_sampler)
    assert a.trials == b.trials and a.fingerprint == b.fingerprint
    c = ratio_design(replace(RATIO, seed=4), sampler=_sampler)
    assert c.fingerprint != a.fingerprint
    assert {t.scene_seed for t in c.trials}.isdisjoint({t.scene_seed for t in a.trials})
    seeds = [t.seed for t in a.trials]
    assert len(set(seeds)) == len(seeds)  # every mission its own seed


def test_a_trials_seed_does_not_depend_on_the_order_it_runs_in() -> None:
    # The same (participant, mode, size) gets the same mission seed whatever order the design
    # draws for it: the order stream is separate from the trial stream.
    a = {t.key: t for t in ratio_design(RATIO, sampler=_sampler).trials}
    fewer = ratio_design(replace(RATIO, sizes=(10, 5, 15, 20)), sampler=_sampler)
    for t in fewer.trials:
        if t.robots in (15, 20):
            assert a[t.key].seed == t.seed


def test_shared_layouts_are_one_per_size_and_per_participant_layouts_are_paired() -> None:
    shared = ratio_design(RATIO, sampler=_sampler)
    per_size: dict[int, set] = {}
    for t in shared.trials:
        per_size.setdefault(t.robots, set()).add(t.scene_seed)
    assert all(len(v) == 1 for v in per_size.values())
    assert len({next(iter(v)) for v in per_size.values()}) == 4
    # never the built-ins' default layouts (seed = team size)
    assert all(next(iter(per_size[n])) != n for n in per_size)
    fresh = ratio_design(replace(RATIO, layouts="per-participant"), sampler=_sampler)
    layout: dict[tuple[str, int], set] = {}
    for t in fresh.trials:
        layout.setdefault((t.participant, t.robots), set()).add(t.scene_seed)
    assert all(len(v) == 1 for v in layout.values())  # the same in both modes
    assert len({next(iter(v)) for v in layout.values()}) == 21 * 4
    assert fresh.fingerprint != shared.fingerprint


def test_baseline_design_runs_autonomous_modes_per_layout_and_people_per_participant() -> None:
    cfg = BaselineConfig(
        participants=13, autonomous_modes=("frontier",), person_modes=("semi",), scene_seeds=5
    )
    d = baseline_design(cfg, sampler=_sampler)
    auto = [t for t in d.trials if t.participant is None]
    people = [t for t in d.trials if t.participant is not None]
    assert len(auto) == 2 * 5 and len(people) == 13 * 2
    assert {t.scene for t in d.trials} == {"cluttered-96"}
    assert {t.robots for t in d.trials} == {1, 4}
    assert len({t.scene_seed for t in auto}) == 5
    # participants spread over the 5 layouts
    assert Counter(t.scene_seed for t in people if t.robots == 1).most_common(1)[0][1] == 3
    assert all(t.order == -1 for t in auto)


def test_scale_design_grows_scenes_with_the_team() -> None:
    cfg = ScaleConfig(participants=2, modes=("semi", "frontier"), sizes=(5, 10, 50, 100))
    d = scale_design(cfg, sampler=_sampler)
    assert len(d.trials) == 4 + 2 * 4
    assert {t.scene for t in d.trials} == {"study-5", "study-10", "grown-50", "grown-100"}
    assert scene_name_for_size(15) == "study-15" and scene_name_for_size(7) == "grown-7"
    people = [t for t in d.trials if t.participant == "P01"]
    assert sorted(t.order for t in people) == [0, 1, 2, 3]
    assert all(t.max_time_s == cfg.max_time_s for t in d.trials)


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: RatioConfig(participants=0), "participants must be a positive integer"),
        (lambda: RatioConfig(sizes=(5, 5)), "distinct"),
        (lambda: RatioConfig(sizes=()), "at least one team size"),
        (lambda: RatioConfig(seed=-1), "seed must be"),
        (lambda: RatioConfig(layouts="mixed"), "layouts must be"),
        (lambda: BaselineConfig(person_modes=("frontier",)), "not a mode with a person"),
        (lambda: ScaleConfig(modes=("semi", "semi")), "distinct modes"),
    ],
)
def test_bad_configs_are_one_clear_error(make, needle) -> None:
    with pytest.raises(ValueError, match=needle):
        make()


def test_an_unavailable_mode_is_named() -> None:
    with pytest.raises(ValueError, match="mode 'warp' is not available"):
        ratio_design(replace(RATIO, modes=("semi", "warp")), sampler=_sampler)


# ---------------------------------------------------------------------------- help queue


@dataclass
class _Req:
    id: int
    time_s: float


@dataclass
class _Iv:
    start_s: float
    request_ids: tuple[int, ...]


def test_help_queue_by_hand() -> None:
    # Requests 0 (t=10), 1 (t=12), 2 (t=13), 3 (t=50, withdrawn: never served).
    # Served: 0 at 11 (wait 1), 1 at 20 (wait 8), 2 at 20 with 1 (same robot: wait 7).
    # Waiting at once: 0 over [10, 11), 1 over [12, 20), 2 over [13, 20): at most 2.
    reqs = [_Req(0, 10.0), _Req(1, 12.0), _Req(2, 13.0), _Req(3, 50.0)]
    ivs = [_Iv(11.0, (0,)), _Iv(20.0, (1, 2)), _Iv(30.0, (1,))]
    q = help_queue(reqs, ivs, end_s=100.0)
    assert q.served == 3 and q.unserved == 1
    assert q.wait_mean_s == pytest.approx(16 / 3, abs=1e-3)
    assert q.wait_max_s == 8.0
    assert q.queue_mean == pytest.approx(16 / 100)
    assert q.queue_max == 2
    empty = help_queue([], [], end_s=0.0)
    assert (empty.served, empty.wait_mean_s, empty.queue_max) == (0, 0.0, 0)


def test_the_papers_ratio_study_with_the_simulated_population() -> None:
    from usarteam.operators import ParticipantProfile

    d = ratio_design(RatioConfig())
    assert len(d.trials) == 168
    assert {t.mode for t in d.trials} == {"semi", "teleop"}
    firsts = Counter(t.mode for t in d.trials if t.order == 0)
    assert firsts == {"semi": 11, "teleop": 10}
    for t in d.trials:
        assert isinstance(t.profile, ParticipantProfile)
        assert t.participant == f"P{t.profile.participant + 1:02d}"
        assert t.profile.at_trial(t.order).trial == t.order
    assert ratio_design(RatioConfig()).fingerprint == d.fingerprint


def test_the_baseline_and_scale_defaults() -> None:
    b = baseline_design()
    assert Counter(t.mode for t in b.trials) == {
        "direction": 10,
        "frontier": 10,
        "coordinated": 10,
        "semi": 26,
        "teleop": 26,
    }
    s = scale_design()
    assert Counter(t.mode for t in s.trials) == {"semi": 5, "teleop": 5, "auto": 5}
    assert max(t.robots for t in s.trials) == 100
