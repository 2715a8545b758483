"""The cooperative extension: others' choices in the state, r/k rewards, sub-team Q."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.maxq import AgentConfig, Constant, EpsilonGreedy, ExponentialDecay, MaxQError
from usarteam.maxq.examples.clearing import (
    ClearingConfig,
    greedy_makespan,
    make_team,
    optimal_makespan,
    train,
)

CFG = ClearingConfig()
AGENT = AgentConfig(
    learning_rate=Constant(0.2),
    exploration=EpsilonGreedy(ExponentialDecay(0.3, 0.9995, 0.02)),
)


def test_team_sees_choices_within_groups_and_splits_rewards() -> None:
    team, (a, b) = make_team(CFG, True, AGENT, seed=0)
    a.act((1, 3, 3))
    b.act((3, 3, 3))
    h = a.hierarchy
    root = h.index("Root")
    ca, cb = a.current_child("Root"), b.current_child("Root")
    assert team.choices("Root") == {0: ca, 1: cb}
    assert team.others(0, root) == (cb,)
    assert team.others(1, root) == (ca,)
    # A_o is part of the completion key of the coordinated Root.
    assert a._keys(root, (1, 3, 3)) == [((1, False, False), (cb,))]
    team.set_group(1, "elsewhere")
    assert team.others(0, root) == ()
    team.set_group(1, None)
    k = len(team.executing(ca))  # both, if they chose the same region
    assert team.split_reward(6.0, ca) == pytest.approx(6.0 / k)
    assert k == (2 if ca == cb else 1)
    assert team.split_reward(6.0, "Root") == pytest.approx(3.0)  # both run Root


def test_team_q_is_the_sum_of_members_q_and_joint_choice_maximises_it() -> None:
    team, agents = make_team(CFG, False, AGENT, seed=1)
    train(CFG, team, agents, 300, np.random.default_rng(5))
    obs = {0: (1, 3, 3), 1: (3, 3, 3)}
    for child in ("Clear(r=0)", "Clear(r=1)"):
        expected = sum(agents[k].q_values("Root", obs[k])[child] for k in (0, 1))
        assert team.team_q("Root", child, obs) == pytest.approx(expected)
    best, value = team.joint_choice("Root", obs)
    assert value == max(team.team_q("Root", c, obs) for c in ("Clear(r=0)", "Clear(r=1)"))
    assert team.team_q("Root", best, obs) == value
    # Region 0 already clear: Clear(r=0) is terminal, so unavailable to the sub-team.
    done0 = {0: (1, 0, 3), 1: (3, 0, 3)}
    assert team.joint_choice("Root", done0)[0] == "Clear(r=1)"
    with pytest.raises(MaxQError, match="not available"):
        team.team_q("Root", "Clear(r=0)", done0)


def test_conditioning_on_the_other_agents_choice_gives_a_better_team() -> None:
    """Same seeds, same training: agents that see each other's Root choice clear faster."""
    spans = {}
    for coordinated in (False, True):
        runs = []
        for seed in (0, 1, 2):
            team, agents = make_team(CFG, coordinated, AGENT, seed)
            train(CFG, team, agents, 2000, np.random.default_rng(100 + seed))
            runs.append(greedy_makespan(CFG, team, agents))
        spans[coordinated] = float(np.mean(runs))
    best = optimal_makespan(CFG)
    assert best == pytest.approx(5.0)
    # Independent agents cannot tell where the other is heading: about 6.6 steps; with A_o in
    # the state the team comes close to the best split.
    assert spans[True] <= spans[False] - 0.75, spans
    assert spans[True] <= best + 0.75, spans
