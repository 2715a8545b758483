"""The NG-level comparison of benchmarks/ng_flat.py (its task: usarteam.control.ng_task): task
rewards, shared NG tables, learning."""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

import usarteam.control.ng_task as T  # noqa: N812
from usarteam.control.rewards import DEFAULT_REWARDS

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "ng_flat.py"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("ng_flat", _PATH)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {_PATH}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["ng_flat"] = mod  # dataclasses resolve their module by name
    spec.loader.exec_module(mod)
    return mod


N = _load()
TASK = T.TaskConfig()


@pytest.fixture(scope="module")
def scene() -> Any:
    return T.SceneMap(7, TASK)


@pytest.fixture(scope="module")
def eval_eps(scene: Any) -> list[Any]:
    rng = np.random.default_rng(11)
    return [scene.draw(rng) for _ in range(8)]


def test_planner_tags_and_exits_every_episode(scene: Any, eval_eps: list[Any]) -> None:
    env = T.IdentifyAndLeave(scene)
    for ep in eval_eps:
        s = env.reset(ep)
        total, tag_rewards = 0.0, []
        while True:
            a = T.planner_action(s)
            r, s, term, trunc = env.step(a)
            total += r
            if a == T.TAG:
                tag_rewards.append(r)
            if term or trunc:
                break
        assert term and s.tagged, "the planner must tag V and leave by E within the cap"
        assert tag_rewards == [DEFAULT_REWARDS.tag_victim]
        assert total > DEFAULT_REWARDS.tag_victim + DEFAULT_REWARDS.exit_explored


def test_tag_and_ess_rewards(scene: Any, eval_eps: list[Any]) -> None:
    rw = DEFAULT_REWARDS
    env = T.IdentifyAndLeave(scene)
    s = env.reset(eval_eps[0])
    assert not s.facing_v and not s.at_e
    r, s, term, _ = env.step(T.TAG)
    assert (r, s.tagged, term) == (rw.tag_false, False, False)
    r, s, term, _ = env.step(T.ESS)
    assert (r, term) == (rw.exit_premature, False)
    # Walk the planner to E, then leave: +50 only after the tag.
    while not s.at_e:
        r, s, term, _ = env.step(T.planner_action(s))
    r, s, term, _ = env.step(T.ESS)
    assert (r, term) == (rw.exit_explored, True)
    with pytest.raises(ValueError, match="after the episode ended"):
        env.step(T.WAIT)


def test_ng_completion_tables_are_shared_by_both_targets() -> None:
    h = T.build_maxq()
    tables = T.maxq_tables(h)
    ng = T.ng_nodes(h)
    assert [h.nodes[i].name for i in ng] == [
        "NG(step=0, t='V')",
        "NG(step=1, t='V')",
        "NG(step=0, t='E')",
        "NG(step=1, t='E')",
    ]
    assert all(tables.C[i] is tables.C[ng[0]] for i in ng)
    # Written through NG towards V, read through NG towards E (same relative state).
    agent = N.MaxQAgent(h, tables=tables)
    base = dict(
        tagged=False,
        done=False,
        moves=0,
        front=0,
        back_blocked=False,
        front_unvisited=True,
        v_step_unvisited=True,
        e_step_unvisited=True,
        bonus=False,
        facing_v=False,
        at_e=False,
        v_class=3,
        e_class=3,
    )
    s = T.NGState(rel_v=2, rel_e=2, **base)
    fwd = [n.name for n in h.nodes].index("Fwd")
    tables.C[ng[0]][h.nodes[ng[0]].children.index(fwd)][s.ng_key("V")] = 7.5
    q_v = agent.q_values("NG(step=0, t='V')", s)
    q_e = agent.q_values("NG(step=1, t='E')", s)
    assert q_v == q_e and q_v["Fwd"] == pytest.approx(7.5)


def _outcomes(scene: Any, eps: list[Any], policy: Any) -> tuple[list[float], int]:
    """Per-episode greedy returns and how many episodes tagged V and left by E."""
    out = N.greedy_outcomes(T.IdentifyAndLeave(scene), eps, policy)
    return [r for r, _ in out], sum(done for _, done in out)


@pytest.fixture(scope="module")
def trained(scene: Any, eval_eps: list[Any]) -> dict[str, Any]:
    learn = replace(N.LearnConfig(), primitives=20_000, eval_every=20_000)
    out = {}
    for name, cls in (("maxq", N.MaxQLearner), ("flat", N.FlatLearner)):
        learner = cls(learn, np.random.default_rng(3))
        before = _outcomes(scene, eval_eps, learner.greedy())
        curve = N.train(learner, scene, learn, 5, eval_eps)
        out[name] = (learner, curve, before, _outcomes(scene, eval_eps, learner.greedy()))
    return out


def test_both_learners_improve_over_untrained(trained: dict[str, Any]) -> None:
    for name, (_, curve, (r0, done0), (r1, done1)) in trained.items():
        assert [n for n, _ in curve.evals] == [0, 20_000]
        assert curve.evals[0][1] == pytest.approx(np.mean(r0))
        assert curve.evals[1][1] == pytest.approx(np.mean(r1))
        # Untrained (zero tables, first action on ties) nobody tags and leaves; after 20k
        # primitives both do on several episodes. The median, as one greedy loop to the cap
        # can sink the mean.
        assert done0 == 0
        assert done1 >= 3, f"{name}: {done1} of {len(r1)} episodes completed"
        assert np.median(r1) > np.median(r0) + 50.0, f"{name}: {r0} -> {r1}"
    assert trained["maxq"][1].evals[0] == trained["flat"][1].evals[0]
    assert trained["maxq"][3][1] >= trained["flat"][3][1]


def test_flat_state_has_more_keys_than_maxq_ng(trained: dict[str, Any]) -> None:
    ng_keys = trained["maxq"][1].keys
    flat_keys = trained["flat"][1].keys
    assert 0 < ng_keys < flat_keys
    assert ng_keys == T.ng_keys(trained["maxq"][0].agent)


def test_same_seed_same_curve(scene: Any, eval_eps: list[Any]) -> None:
    learn = replace(N.LearnConfig(), primitives=3_000, eval_every=1_500)
    curves = [
        N.train(N.MaxQLearner(learn, np.random.default_rng(9)), scene, learn, 2, eval_eps[:3])
        for _ in range(2)
    ]
    assert curves[0].evals == curves[1].evals
    assert curves[0].keys == curves[1].keys
