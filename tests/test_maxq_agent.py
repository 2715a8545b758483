"""MAXQ-Q on the resumable stack: exact updates, discounting, masks, external control."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.maxq import (
    AgentConfig,
    Boltzmann,
    Constant,
    EpsilonGreedy,
    Hierarchy,
    MaxQAgent,
    Primitive,
    StackError,
    Subtask,
    constant_key,
)
from usarteam.maxq.examples.taxi import TaxiRun, taxi_model, train_maxq

# A chain 0 -> 1 -> 2 -> 3: Go (Step, Step) to 2, then Finish (+5) ends the episode.


def chain(pseudo: bool = False) -> Hierarchy:
    return Hierarchy(
        "Root",
        [
            Subtask(
                "Root",
                children=["Go", "Finish"],
                terminal=lambda s, p: s == 3,
                abstraction=lambda s, p: s,
                available=lambda s, p: (True, s == 2),
            ),
            Subtask(
                "Go",
                children=["Step"],
                terminal=lambda s, p: s >= 2,
                abstraction=lambda s, p: s,
                pseudo_reward=(lambda s, p: 10.0) if pseudo else None,
            ),
            Primitive("Step"),
            Primitive("Finish"),
        ],
    )


def chain_step(s: int, action: str) -> tuple[int, float, bool]:
    if action == "Step":
        return s + 1, -1.0, False
    return (3, 5.0, True) if s == 2 else (s, 0.0, False)


def run_chain_episode(agent: MaxQAgent, duration: float = 1.0) -> None:
    s = 0
    done = False
    while not done:
        a = agent.act(s).action
        s, r, done = chain_step(s, a)
        agent.observe(r, s, duration, done)


def exact_config(gamma: float = 0.5, **kw) -> AgentConfig:
    return AgentConfig(
        gamma=gamma, learning_rate=Constant(1.0), exploration=EpsilonGreedy(Constant(0.0)), **kw
    )


def test_completion_updates_are_exact_with_all_states_updating() -> None:
    h = chain()
    agent = MaxQAgent(h, exact_config(), np.random.default_rng(0))
    run_chain_episode(agent)
    run_chain_episode(agent)
    t = agent.tables
    root, go = h.index("Root"), h.index("Go")
    assert t.V[h.index("Step")] == {0: -1.0, 1: -1.0}
    assert t.V[h.index("Finish")] == {2: 5.0}
    assert t.C[go][0] == {0: pytest.approx(-0.5), 1: 0.0}
    # Go ran from states 0 and 1 and ended at time 2: gamma^2 and gamma^1 of V(Finish, 2) = 5.
    assert t.C[root][0] == {0: pytest.approx(1.25), 1: pytest.approx(2.5)}
    assert t.C[root][1] == {2: 0.0}
    # V(Root, 0) equals the true discounted return -1 - 0.5 + 0.25 * 5.
    assert agent.value("Root", 0) == pytest.approx(-0.25)
    assert agent.q_values("Root", 0) == {"Go": pytest.approx(-0.25)}


def test_durations_discount_as_gamma_to_the_elapsed_time() -> None:
    h = chain()
    agent = MaxQAgent(h, exact_config(), np.random.default_rng(0))
    run_chain_episode(agent, duration=2.0)
    run_chain_episode(agent, duration=2.0)
    t = agent.tables
    assert t.C[h.index("Go")][0][0] == pytest.approx(0.25 * -1.0)
    assert t.C[h.index("Root")][0] == {0: pytest.approx(0.0625 * 5), 1: pytest.approx(0.25 * 5)}


def test_start_state_only_updating() -> None:
    h = chain()
    agent = MaxQAgent(h, exact_config(all_states_updating=False), np.random.default_rng(0))
    run_chain_episode(agent)
    run_chain_episode(agent)
    assert agent.tables.C[h.index("Root")][0] == {0: pytest.approx(1.25)}


def test_pseudo_reward_goes_to_c_tilde_only() -> None:
    h = chain(pseudo=True)
    agent = MaxQAgent(h, exact_config(), np.random.default_rng(0))
    run_chain_episode(agent)
    go = h.index("Go")
    assert agent.tables.has_pseudo(go)
    assert agent.tables.C[go][0][1] == 0.0
    assert agent.tables.C_tilde[go][0][1] == pytest.approx(0.5 * 10.0)
    assert agent.q_values("Go", 1, pseudo=True)["Step"] == pytest.approx(-1.0 + 5.0)
    assert agent.q_values("Go", 1)["Step"] == pytest.approx(-1.0)


def test_stack_is_inspectable_and_misuse_is_an_error() -> None:
    agent = MaxQAgent(chain(), exact_config(), np.random.default_rng(0))
    with pytest.raises(StackError, match="without a pending primitive"):
        agent.observe(0.0, 0)
    assert agent.act(0).name == "Step"
    assert agent.stack == ["Root", "Go", "Step"]
    assert agent.current_child("Root") == "Go"
    with pytest.raises(StackError, match="still pending"):
        agent.act(0)
    agent.observe(-1.0, 1)
    assert agent.stack == ["Root", "Go"]
    agent.act(1)
    agent.observe(-1.0, 2)
    assert agent.stack == ["Root"]  # Go ended in 2
    assert agent.act(2).name == "Finish"
    agent.observe(5.0, 3, terminated=True)
    assert agent.stack == []
    with pytest.raises(StackError, match="terminal"):
        agent.act(3)


def test_suspended_agent_learns_from_the_operator() -> None:
    h = chain()
    agent = MaxQAgent(h, exact_config(), np.random.default_rng(0))
    run_chain_episode(agent)  # V(Finish, 2) = 5 is known now
    agent.tables.C[h.index("Root")][0].clear()
    agent.act(0)
    agent.observe(-1.0, 1)
    agent.suspend()
    with pytest.raises(StackError, match="suspended"):
        agent.act(1)
    # The operator steps from 1 to 2: Go's Step is updated, Go ends, and Root's completion of
    # Go is updated for the agent's state 0 and the operator's state 1.
    agent.observe_external("Step", -2.0, 2)
    assert agent.tables.V[h.index("Step")][1] == -2.0
    assert agent.tables.C[h.index("Go")][0][1] == 0.0
    assert agent.tables.C[h.index("Root")][0] == {0: pytest.approx(1.25), 1: pytest.approx(2.5)}
    assert agent.stack == ["Root"]
    agent.observe_external("Finish", 5.0, 3, terminated=True)
    assert agent.stack == []
    agent.resume()
    assert not agent.suspended
    assert agent.act(0).name == "Step"


def test_operator_primitive_attaches_to_the_deepest_subtask_that_has_it() -> None:
    h = chain()
    agent = MaxQAgent(h, exact_config(), np.random.default_rng(0))
    agent.act(0)
    agent.observe(-1.0, 1)
    assert agent.stack == ["Root", "Go"]
    agent.suspend()
    with pytest.raises(StackError, match="needs suspend"):
        MaxQAgent(h).observe_external("Step", 0.0, 1, state=0)
    # Finish is Root's child, not Go's: Go is dropped and Root executes Finish.
    agent.observe_external("Finish", -3.0, 1)
    assert agent.tables.V[h.index("Finish")][1] == -3.0
    assert agent.stack == ["Root"]
    assert agent.tables.C[h.index("Root")][1][1] == pytest.approx(0.0)
    agent.resume(obs=1)
    assert agent.act(1).name == "Step"


def masked() -> Hierarchy:
    return Hierarchy(
        "Root",
        [
            Subtask(
                "Root",
                children=["A", "B", "C"],
                terminal=lambda s, p: False,
                abstraction=lambda s, p: (),
                available=lambda s, p: (False, True, s == 1),
            ),
            *(Primitive(n, abstraction=constant_key) for n in "ABC"),
        ],
    )


@pytest.mark.parametrize(
    "exploration", [EpsilonGreedy(Constant(1.0)), Boltzmann(Constant(100.0))], ids=["eps", "boltz"]
)
def test_availability_masks_hold_in_exploration_and_greedy(exploration) -> None:
    h = masked()
    cfg = AgentConfig(learning_rate=Constant(0.0), exploration=exploration)
    agent = MaxQAgent(h, cfg, np.random.default_rng(1))
    agent.tables.V[h.index("A")][()] = 100.0  # tempting but never available
    chosen = set()
    for _ in range(300):
        chosen.add(agent.act(0).name)
        agent.observe(0.0, 0)
    assert chosen == {"B"}
    seen = set()
    for _ in range(300):
        seen.add(agent.act(1).name)
        agent.observe(0.0, 1)
    assert seen == {"B", "C"}
    agent.tables.V[h.index("C")][()] = 1.0
    assert agent.greedy_primitive(0).name == "B"
    assert agent.greedy_primitive(1).name == "C"
    agent.training = False
    assert agent.act(1).name == "C"


def test_interrupt_makes_a_subtask_choose_again() -> None:
    agent = MaxQAgent(chain(), exact_config(), np.random.default_rng(0))
    agent.act(0)
    with pytest.raises(StackError, match="pending"):
        agent.interrupt("Root")
    agent.observe(-1.0, 1)
    agent.interrupt("Root")
    assert agent.stack == ["Root"]
    with pytest.raises(StackError, match="not on the stack"):
        agent.interrupt("Go")
    assert agent.act(1).name == "Step"
    assert agent.stack == ["Root", "Go", "Step"]


def test_snapshot_restore_round_trip() -> None:
    agent = MaxQAgent(chain(), exact_config(), np.random.default_rng(0))
    agent.act(0)
    agent.observe(-1.0, 1)
    snap = agent.snapshot()
    agent.reset()
    assert agent.stack == []
    agent.restore(snap, 1)
    assert agent.stack == ["Root", "Go"]
    assert agent.act(1).name == "Step"


def test_same_seed_same_tables() -> None:
    model = taxi_model()
    run = TaxiRun(max_steps=4_000, eval_every=4_000, stop_at_success=False)
    cfg = AgentConfig(learning_rate=Constant(0.3))
    a, _ = train_maxq(cfg, run, seed=7, model=model)
    b, _ = train_maxq(cfg, run, seed=7, model=model)
    c, _ = train_maxq(cfg, run, seed=8, model=model)
    assert a.tables.C == b.tables.C and a.tables.V == b.tables.V
    assert a.tables.C != c.tables.C


def test_max_update_states_caps_updates_and_memory() -> None:
    """A long child updates only its most recent states and the trajectory stays bounded."""
    h = Hierarchy(
        "Root",
        [
            Subtask(
                "Root",
                children=["Walk"],
                terminal=lambda s, p: s >= 50,
                abstraction=lambda s, p: s,
            ),
            Subtask(
                "Walk",
                children=["Step"],
                terminal=lambda s, p: s >= 50,
                abstraction=lambda s, p: s,
            ),
            Primitive("Step", abstraction=constant_key),
        ],
    )
    agent = MaxQAgent(h, exact_config(gamma=1.0, max_update_states=5), np.random.default_rng(0))
    for s in range(50):
        agent.act(s)
        assert len(agent._traj) <= 10
        agent.observe(-1.0, s + 1)
    # Walk ended in 50: only the last 5 states (45..49) got C(Root, s, Walk) updates.
    assert sorted(agent.tables.C[h.index("Root")][0]) == [45, 46, 47, 48, 49]


def test_update_counts_and_sample_average_step_sizes() -> None:
    h = chain()
    step, finish = h.index("Step"), h.index("Finish")
    go, root = h.index("Go"), h.index("Root")
    # Counts are kept whatever the step size: one per update of each entry.
    agent = MaxQAgent(h, exact_config(), np.random.default_rng(0))
    for _ in range(3):
        agent.reset()
        run_chain_episode(agent)
    assert agent.tables.NV[finish] == {2: 3}
    assert agent.tables.NV[step] == {0: 3, 1: 3}
    assert agent.tables.NC[go][0] == {0: 3, 1: 3}
    assert agent.tables.NC[root][1] == {2: 3}

    # A constant rate forgets a long history on one outlier; sample averages do not.
    def v_around_outlier(sample_average: bool) -> tuple[float, float]:
        cfg = AgentConfig(
            learning_rate=Constant(0.2),
            exploration=EpsilonGreedy(Constant(0.0)),
            sample_average=sample_average,
        )
        a = MaxQAgent(h, cfg, np.random.default_rng(0))
        before = 0.0
        for k in range(1000):
            before = a.tables.V[finish].get(2, 0.0)
            a.act(2)  # Root at s=2 can only run Finish
            a.observe(-25.0 if k == 999 else 1.0, 3, 1.0, True)
            a.reset()
        return before, a.tables.V[finish][2]

    before, after = v_around_outlier(False)
    assert before == pytest.approx(1.0) and after == pytest.approx(before + 0.2 * (-25.0 - before))
    before, after = v_around_outlier(True)
    # The first 1 / alpha updates run at alpha, then 1 / n: the 1000th moves 1 / 1000 of the way.
    assert before == pytest.approx(1.0, abs=0.01)
    assert after == pytest.approx(before + (-25.0 - before) / 1000)
