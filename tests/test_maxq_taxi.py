"""MAXQ-Q on Gymnasium's rainy Taxi with Dietterich's hierarchy, judged exactly on the model."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.maxq import (
    AgentConfig,
    Hierarchy,
    MaxQAgent,
    Primitive,
    Subtask,
)
from usarteam.maxq.examples.taxi import (
    MAXQ_TAXI_CONFIG,
    TaxiRun,
    decode,
    evaluate_policy,
    is_delivered,
    maxq_policy,
    mean_initial_return,
    optimal_values,
    stack_policy_values,
    taxi_hierarchy,
    taxi_model,
    train_maxq,
)


@pytest.fixture(scope="module")
def model():
    return taxi_model(rainy=True)


def test_model_is_rainy_taxi(model) -> None:
    # State 0 = taxi (0, 0), passenger at R, destination R; South goes where asked w.p. 0.8.
    assert decode(0) == (0, 0, 0, 0)
    probs = sorted(model.prob[0, 0][model.prob[0, 0] > 0].tolist())
    assert probs == pytest.approx([0.1, 0.1, 0.8])
    assert np.count_nonzero(model.initial) == 300


def test_optimal_policy_value_matches_value_iteration(model) -> None:
    v_opt = optimal_values(model)
    r = (model.prob * model.reward).sum(axis=2)
    q = r + (model.prob * ~model.done * v_opt[model.next_state]).sum(axis=2)
    greedy = q.argmax(axis=1)
    v_greedy = evaluate_policy(model, greedy)
    assert mean_initial_return(model, v_greedy) == pytest.approx(
        mean_initial_return(model, v_opt), abs=1e-6
    )


def test_hierarchy_shape() -> None:
    h = taxi_hierarchy()
    assert h.names[0] == "Root"
    assert [h.nodes[c].name for c in h.node("Get").children] == [
        "Pickup",
        "Navigate(t=0)",
        "Navigate(t=1)",
        "Navigate(t=2)",
        "Navigate(t=3)",
    ]
    # Get and Put share the Navigate nodes (and therefore their tables).
    assert h.node("Get").children[1:] == h.node("Put").children[1:]


def test_maxq_reaches_near_optimal_within_budget(model) -> None:
    # Flat Q needs about 80k steps (benchmarks/taxi.py); MAXQ-Q must be well inside 40k.
    _, result = train_maxq(MAXQ_TAXI_CONFIG, TaxiRun(max_steps=40_000), seed=0, model=model)
    assert result.steps_to_success is not None, result.curve[-5:]
    assert result.steps_to_success <= 40_000
    assert result.curve[-1][1] >= mean_initial_return(model, optimal_values(model)) - 0.5


def test_stack_evaluation_equals_map_evaluation_for_a_one_level_hierarchy(model) -> None:
    """With Root choosing primitives directly, executing the stack is the state -> action map."""
    names = ["South", "North", "East", "West", "Pickup", "Dropoff"]
    flat = Hierarchy(
        "Root",
        [
            Subtask(
                "Root",
                children=names,
                terminal=lambda s, p: is_delivered(s),
                abstraction=lambda s, p: s,
            ),
            *(Primitive(n, action=a) for a, n in enumerate(names)),
        ],
    )
    agent = MaxQAgent(flat, AgentConfig(), np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for s in range(500):
        for k in range(6):
            agent.tables.C[0][k][s] = float(rng.normal())
    by_stack = stack_policy_values(agent, model)
    by_map = evaluate_policy(model, maxq_policy(agent))
    init = model.initial > 0
    assert np.allclose(by_stack[init], by_map[init])
    assert mean_initial_return(model, by_map) < 0  # random values: a poor policy, not trivial


def test_agent_drives_the_real_gymnasium_env() -> None:
    """The loop of docs/maxq.md on gymnasium.make('Taxi-v4', is_rainy=True) itself."""
    import gymnasium as gym

    env = gym.make("Taxi-v4", is_rainy=True)
    agent = MaxQAgent(taxi_hierarchy(), MAXQ_TAXI_CONFIG, np.random.default_rng(0))
    s, _ = env.reset(seed=0)
    episodes = 0
    for _ in range(3_000):
        primitive = agent.act(s)
        assert agent.stack[-1] == primitive.name and agent.stack[0] == "Root"
        s, r, terminated, truncated, _ = env.step(primitive.action)
        agent.observe(float(r), s, 1.0, terminated)
        if terminated or truncated:
            episodes += terminated
            if truncated:
                agent.reset()
            s, _ = env.reset()
    env.close()
    assert episodes >= 10  # early training: long episodes, but they do end
    assert agent.updates == 3_000
