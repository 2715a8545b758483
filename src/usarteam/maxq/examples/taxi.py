"""Dietterich's Taxi hierarchy on Gymnasium's rainy Taxi, and exact policy evaluation.

Gymnasium's ``Taxi-v4`` (``is_rainy=True``): a 5x5 grid, landmarks R(0,0) G(0,4) Y(4,0)
B(4,3); a move goes where asked with probability 0.8 and to either side with 0.1 each (a move
into a wall stays put, no drift); -1 per step, -10 for an illegal pickup or drop-off, +20 for
delivering the passenger (episode ends). Unlike Dietterich's original, dropping the passenger
at a *wrong landmark* is legal (-1) and leaves them there. States are ints
``((row * 5 + col) * 5 + passenger) * 4 + destination``, passenger 4 = in the taxi.

The hierarchy (Dietterich 2000, Fig. 3) with his state abstractions::

    Root            key (passenger, destination)
      Get           terminal: passenger in taxi
        Navigate(t) for t in 0..3     C key: passenger location (taxi ends at t)
        Pickup                        C key: (row, col, passenger)
      Put           terminal: passenger not in taxi
        Navigate(t) for t in 0..3     C key: destination
        Putdown                       C key: (row, col, destination)
    Navigate(t)     terminal: taxi at landmark t; key (row, col)
      North, South, East, West        V: constant (always -1)
    Pickup          V key (row, col, passenger); Putdown V key (row, col, passenger, dest)

Exact evaluation: :func:`taxi_model` turns ``env.unwrapped.P`` into arrays;
:func:`evaluate_policy` computes the expected undiscounted return of a deterministic policy
(state -> action) over the env's 200-step time limit from every state, and
:func:`optimal_values` the optimum over the same horizon by value iteration.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from usarteam.maxq.agent import AgentConfig, MaxQAgent
from usarteam.maxq.flat import FlatQConfig, FlatQLearner
from usarteam.maxq.hierarchy import Call, Hierarchy, Primitive, Subtask, constant_key
from usarteam.maxq.schedules import Constant, EpsilonGreedy, ExponentialDecay, UniformStream

N_STATES = 500
N_ACTIONS = 6
LANDMARKS: tuple[tuple[int, int], ...] = ((0, 0), (0, 4), (4, 0), (4, 3))
"""Landmark (row, col) by index: R, G, Y, B."""
IN_TAXI = 4
"""Passenger index meaning "in the taxi"."""
TIME_LIMIT = 200
"""Gymnasium's TimeLimit for Taxi: the evaluation horizon."""


MAXQ_TAXI_CONFIG = AgentConfig(
    gamma=1.0,
    learning_rate=ExponentialDecay(1.0, 0.99996, 0.02),
    exploration=EpsilonGreedy(Constant(0.1)),
)
"""MAXQ-Q's hyperparameters on rainy Taxi: the best median of the tuning grid (docs/maxq.md)."""
FLAT_TAXI_CONFIG = FlatQConfig(
    gamma=1.0,
    learning_rate=Constant(0.3),
    exploration=EpsilonGreedy(Constant(0.1)),
)
"""Flat Q's hyperparameters on rainy Taxi: the best median of the same grid."""


def decode(state: int) -> tuple[int, int, int, int]:
    """``(row, col, passenger, destination)`` of a Taxi state."""
    dest = state % 4
    state //= 4
    passenger = state % 5
    state //= 5
    return state // 5, state % 5, passenger, dest


_DEC = [decode(s) for s in range(N_STATES)]
_POS = [(r, c) for r, c, _, _ in _DEC]
_PASS = [p for _, _, p, _ in _DEC]
_DEST = [d for _, _, _, d in _DEC]
_POS_PASS = [(r, c, p) for r, c, p, _ in _DEC]
_POS_DEST = [(r, c, d) for r, c, _, d in _DEC]
_PASS_DEST = [(p, d) for _, _, p, d in _DEC]


def taxi_hierarchy() -> Hierarchy:
    """Dietterich's Taxi hierarchy for Gymnasium's Taxi (actions 0..5 = S, N, E, W, pickup,
    drop-off), with his state abstractions (see the module docstring)."""
    moves = [
        Primitive("South", action=0, abstraction=constant_key),
        Primitive("North", action=1, abstraction=constant_key),
        Primitive("East", action=2, abstraction=constant_key),
        Primitive("West", action=3, abstraction=constant_key),
    ]
    pickup = Primitive("Pickup", action=4, abstraction=lambda s: _POS_PASS[s])
    putdown = Primitive("Putdown", action=5, abstraction=lambda s: _DEC[s])
    navs = [Call("Navigate", {"t": t}) for t in range(4)]
    navigate = Subtask(
        "Navigate",
        children=["North", "South", "East", "West"],
        terminal=lambda s, p: _POS[s] == LANDMARKS[p["t"]],
        abstraction=lambda s, p: _POS[s],
        params=("t",),
    )
    get = Subtask(
        "Get",
        children=["Pickup", *navs],
        terminal=lambda s, p: _PASS[s] == IN_TAXI,
        abstraction=lambda s, p: _PASS[s],
        child_abstractions={"Pickup": lambda s, p: _POS_PASS[s]},
    )
    put = Subtask(
        "Put",
        children=["Putdown", *navs],
        terminal=lambda s, p: _PASS[s] != IN_TAXI,
        abstraction=lambda s, p: _DEST[s],
        child_abstractions={"Putdown": lambda s, p: _POS_DEST[s]},
    )
    root = Subtask(
        "Root",
        children=["Get", "Put"],
        terminal=lambda s, p: _PASS[s] == _DEST[s],
        abstraction=lambda s, p: _PASS_DEST[s],
    )
    return Hierarchy("Root", [root, get, put, navigate, *moves, pickup, putdown])


def is_delivered(state: int) -> bool:
    """Whether the passenger is at the destination (the absorbing end of an episode)."""
    return _PASS[state] == _DEST[state]


# -- the model ------------------------------------------------------------------------------


@dataclass(frozen=True)
class TabularModel:
    """A finite MDP as arrays; each (state, action) has ``K`` outcomes (padded with p = 0)."""

    next_state: np.ndarray
    """``(S, A, K)`` int64 successor states."""
    prob: np.ndarray
    """``(S, A, K)`` float64 probabilities (rows sum to 1)."""
    reward: np.ndarray
    """``(S, A, K)`` float64 rewards."""
    done: np.ndarray
    """``(S, A, K)`` bool: the transition ends the episode."""
    initial: np.ndarray
    """``(S,)`` initial-state distribution."""

    @property
    def n_states(self) -> int:
        return int(self.prob.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.prob.shape[1])


def model_from_transitions(
    P: dict[int, dict[int, list[tuple[float, int, float, bool]]]], initial: np.ndarray
) -> TabularModel:
    """Build a :class:`TabularModel` from Gymnasium's ``P[s][a] = [(p, s', r, done), ...]``."""
    n_s = len(P)
    n_a = len(P[0])
    k = max(len(P[s][a]) for s in range(n_s) for a in range(n_a))
    nxt = np.zeros((n_s, n_a, k), dtype=np.int64)
    prob = np.zeros((n_s, n_a, k))
    rew = np.zeros((n_s, n_a, k))
    done = np.zeros((n_s, n_a, k), dtype=bool)
    for s in range(n_s):
        for a in range(n_a):
            for j, (p, s2, r, d) in enumerate(P[s][a]):
                nxt[s, a, j] = s2
                prob[s, a, j] = p
                rew[s, a, j] = r
                done[s, a, j] = d
    sums = prob.sum(axis=2)
    if not np.allclose(sums, 1.0):
        bad = np.argwhere(~np.isclose(sums, 1.0))[0]
        raise ValueError(
            f"transition probabilities of (s, a) = {tuple(bad)} sum to {sums[tuple(bad)]}"
        )
    return TabularModel(nxt, prob, rew, done, np.asarray(initial, dtype=np.float64))


def taxi_model(rainy: bool = True) -> TabularModel:
    """The model of Gymnasium's ``Taxi-v4`` (``is_rainy=rainy``) from ``env.unwrapped.P``."""
    import gymnasium as gym

    env = gym.make("Taxi-v4", is_rainy=rainy)
    try:
        u: Any = env.unwrapped
        return model_from_transitions(u.P, u.initial_state_distrib)
    finally:
        env.close()


def evaluate_policy(
    model: TabularModel, policy: np.ndarray, horizon: int = TIME_LIMIT, gamma: float = 1.0
) -> np.ndarray:
    """Expected return of a deterministic ``policy`` (state -> action) over ``horizon`` steps.

    Exact: ``horizon`` backups ``V_h = sum_k p (r + gamma (1 - done) V_{h-1}(s'))``. A policy
    that never finishes simply collects ``horizon`` step costs, like under the env's TimeLimit.
    """
    s = np.arange(model.n_states)
    policy = np.asarray(policy, dtype=np.int64)
    nxt = model.next_state[s, policy]
    p = model.prob[s, policy]
    r = (p * model.reward[s, policy]).sum(axis=1)
    cont = p * gamma * (~model.done[s, policy])
    v = np.zeros(model.n_states)
    for _ in range(horizon):
        v = r + (cont * v[nxt]).sum(axis=1)
    return v


def optimal_values(
    model: TabularModel, horizon: int = TIME_LIMIT, gamma: float = 1.0
) -> np.ndarray:
    """Optimal expected return over ``horizon`` steps from every state (value iteration)."""
    r = (model.prob * model.reward).sum(axis=2)
    cont = model.prob * gamma * (~model.done)
    v = np.zeros(model.n_states)
    for _ in range(horizon):
        v = (r + (cont * v[model.next_state]).sum(axis=2)).max(axis=1)
    return v


def mean_initial_return(model: TabularModel, values: np.ndarray) -> float:
    """Mean of ``values`` under the initial-state distribution."""
    return float(model.initial @ values)


def maxq_policy(agent: MaxQAgent) -> np.ndarray:
    """The hierarchically greedy policy as a state -> action array.

    Each state gets the primitive chosen by a fresh greedy descent from the root
    (:meth:`MaxQAgent.greedy_primitive`); delivered (absorbing) states get action 0.
    """
    out = np.zeros(N_STATES, dtype=np.int64)
    for s in range(N_STATES):
        if not is_delivered(s):
            out[s] = agent.greedy_primitive(s).action
    return out


def stack_policy_values(
    agent: MaxQAgent, model: TabularModel, horizon: int = TIME_LIMIT, gamma: float = 1.0
) -> np.ndarray:
    """Exact expected return of the agent's greedy policy *as its stack executes it*.

    The greedy agent (``training=False``) is deterministic given the environment state and its
    stack, so it is a policy on (state, stack) pairs. Starting from every initial state with an
    empty stack, the reachable (state, stack) pairs are enumerated by branching the agent over
    every outcome in the model (:meth:`MaxQAgent.snapshot` / :meth:`MaxQAgent.restore`), and the
    resulting Markov chain is evaluated with ``horizon`` exact backups, as in
    :func:`evaluate_policy`. Returns the values of the fresh-stack starts per state (0 for
    states with zero initial probability). The agent's stack is reset afterwards and its
    tables are not touched.
    """
    was_training = agent.training
    agent.training = False
    agent.reset()
    index: dict[tuple[int, Any], int] = {}
    todo: list[tuple[int, Any]] = []
    starts = [int(s) for s in np.flatnonzero(model.initial > 0)]
    for s in starts:
        index[(s, ())] = len(index)
        todo.append((s, ()))
    k_max = model.prob.shape[2]
    rows: list[list[tuple[float, float, int]]] = []
    try:
        while todo:
            s, frames = todo.pop()
            agent.restore((frames, -1, ()), s)
            prim = agent.act(s)
            after = agent.snapshot()
            a = prim.action
            row = []
            for j in range(k_max):
                p = float(model.prob[s, a, j])
                if p <= 0.0:
                    continue
                s2 = int(model.next_state[s, a, j])
                r = float(model.reward[s, a, j])
                done = bool(model.done[s, a, j])
                agent.restore(after, s)
                agent.observe(r, s2, 1.0, done)
                if done:
                    row.append((p, r, -1))
                    continue
                key = (s2, agent.snapshot()[0])
                if key not in index:
                    index[key] = len(index)
                    todo.append(key)
                row.append((p, r, index[key]))
            rows.append((index[(s, frames)], row))  # type: ignore[arg-type]
    finally:
        agent.reset()
        agent.training = was_training
    n = len(index)
    nxt = np.zeros((n, k_max), dtype=np.int64)
    cont = np.zeros((n, k_max))
    rew = np.zeros(n)
    for i, row in rows:  # type: ignore[misc]
        for j, (p, r, t) in enumerate(row):
            rew[i] += p * r
            if t >= 0:
                nxt[i, j] = t
                cont[i, j] = p * gamma
    v = np.zeros(n)
    for _ in range(horizon):
        v = rew + (cont * v[nxt]).sum(axis=1)
    out = np.zeros(model.n_states)
    for s in starts:
        out[s] = v[index[(s, ())]]
    return out


def flat_policy(learner: FlatQLearner) -> np.ndarray:
    """The greedy policy of a flat Q-learner as a state -> action array."""
    return np.array([learner.greedy(s) for s in range(N_STATES)], dtype=np.int64)


# -- sampling ------------------------------------------------------------------------------


class TabularSimulator:
    """Samples episodes from a :class:`TabularModel` (same dynamics as ``env.step``, faster).

    Args:
        model: The MDP.
        rng: Source of randomness (one Generator, drawn in blocks).
    """

    def __init__(self, model: TabularModel, rng: np.random.Generator) -> None:
        self._u = UniformStream(rng)
        n_s, n_a, k = model.prob.shape
        self._out: list[list[list[tuple[float, int, float, bool]]]] = []
        for s in range(n_s):
            row = []
            for a in range(n_a):
                acc = 0.0
                outs = []
                for j in range(k):
                    p = float(model.prob[s, a, j])
                    if p <= 0.0:
                        continue
                    acc += p
                    outs.append(
                        (
                            acc,
                            int(model.next_state[s, a, j]),
                            float(model.reward[s, a, j]),
                            bool(model.done[s, a, j]),
                        )
                    )
                # Guard the last cumulative bound against rounding below 1.
                outs[-1] = (2.0, *outs[-1][1:])
                row.append(outs)
            self._out.append(row)
        cum = np.cumsum(model.initial)
        # Past the last state with positive probability nothing may be drawn, even by rounding.
        cum[int(np.flatnonzero(model.initial > 0)[-1]) :] = 2.0
        self._init_cum = cum.tolist()
        self.state = 0

    def reset(self) -> int:
        """Draw a start state from the initial distribution."""
        x = self._u.next()
        cum = self._init_cum
        lo, hi = 0, len(cum) - 1
        while lo < hi:
            mid = (lo + hi) // 2
            if x < cum[mid]:
                hi = mid
            else:
                lo = mid + 1
        self.state = lo
        return lo

    def step(self, action: int) -> tuple[int, float, bool]:
        """``(next state, reward, terminated)`` of ``action`` in the current state."""
        x = self._u.next()
        for cum, s2, r, d in self._out[self.state][action]:
            if x < cum:
                self.state = s2
                return s2, r, d
        raise AssertionError("unreachable: the last bound is 2.0")


# -- training runs -------------------------------------------------------------------------


@dataclass(frozen=True)
class TaxiRun:
    """How a training run on Taxi is judged."""

    max_steps: int = 200_000
    """Primitive steps before giving up."""
    eval_every: int = 2_000
    """Evaluate the greedy policy exactly every this many primitive steps."""
    tolerance: float = 0.5
    """Success: mean expected return over the initial states within this of the optimum."""
    time_limit: int = TIME_LIMIT
    """Episode truncation during training (and the evaluation horizon)."""
    stop_at_success: bool = True
    """Stop the run at the first successful evaluation."""
    maxq_evaluation: str = "stack"
    """How MAXQ's greedy policy is judged: ``"stack"``, as the agent's stack executes it from a
    fresh stack at each initial state (:func:`stack_policy_values`), or ``"polling"``, a fresh
    greedy descent from the root at every state (:func:`maxq_policy`)."""

    def __post_init__(self) -> None:
        if self.maxq_evaluation not in ("stack", "polling"):
            raise ValueError(
                "TaxiRun.maxq_evaluation must be 'stack' or 'polling', "
                f"got {self.maxq_evaluation!r}"
            )


@dataclass
class RunResult:
    """Outcome of one training run."""

    steps_to_success: int | None
    """Primitive steps at the first successful evaluation (``None``: not reached)."""
    seconds_to_success: float | None
    """Training wall time (evaluations excluded) until then."""
    steps: int
    """Primitive steps taken."""
    train_seconds: float
    """Training wall time, evaluations excluded."""
    train_cpu_seconds: float = 0.0
    """Training CPU time of this process, evaluations excluded (robust to a busy machine)."""
    curve: list[tuple[int, float]] = field(default_factory=list)
    """``(steps, mean expected return)`` at every evaluation."""

    @property
    def updates_per_s(self) -> float:
        """Primitive learning updates (environment steps included) per wall second."""
        return self.steps / self.train_seconds if self.train_seconds > 0 else float("nan")

    @property
    def updates_per_cpu_s(self) -> float:
        """Primitive learning updates (environment steps included) per CPU second."""
        cpu = self.train_cpu_seconds
        return self.steps / cpu if cpu > 0 else float("nan")


def _run(
    model: TabularModel,
    run: TaxiRun,
    train_chunk: Callable[[int], None],
    values: Callable[[], np.ndarray],
) -> RunResult:
    target = mean_initial_return(model, optimal_values(model, run.time_limit)) - run.tolerance
    steps = 0
    train_s = 0.0
    cpu_s = 0.0
    curve: list[tuple[int, float]] = []
    found: tuple[int, float] | None = None
    while steps < run.max_steps:
        n = min(run.eval_every, run.max_steps - steps)
        t0, c0 = time.perf_counter(), time.process_time()
        train_chunk(n)
        train_s += time.perf_counter() - t0
        cpu_s += time.process_time() - c0
        steps += n
        value = mean_initial_return(model, values())
        curve.append((steps, value))
        if found is None and value >= target:
            found = (steps, train_s)
            if run.stop_at_success:
                break
    return RunResult(
        steps_to_success=None if found is None else found[0],
        seconds_to_success=None if found is None else found[1],
        steps=steps,
        train_seconds=train_s,
        train_cpu_seconds=cpu_s,
        curve=curve,
    )


def train_maxq(
    config: AgentConfig, run: TaxiRun, seed: int, model: TabularModel | None = None
) -> tuple[MaxQAgent, RunResult]:
    """Train MAXQ-Q with :func:`taxi_hierarchy` on (rainy) Taxi; returns the agent and result.

    One seed gives one Generator, split into the agent's and the simulator's streams.
    """
    model = model if model is not None else taxi_model()
    agent_rng, env_rng = np.random.default_rng(seed).spawn(2)
    agent = MaxQAgent(taxi_hierarchy(), config, agent_rng)
    sim = TabularSimulator(model, env_rng)
    state = [sim.reset(), 0]  # current state, steps in the episode

    def chunk(n: int) -> None:
        s, t = state
        act = agent.act
        observe = agent.observe
        step = sim.step
        for _ in range(n):
            a = act(s).action
            s, r, done = step(a)
            observe(r, s, 1.0, done)
            t += 1
            if done or t >= run.time_limit:
                if not done:
                    agent.reset()
                s = sim.reset()
                t = 0
        state[0], state[1] = s, t

    def values() -> np.ndarray:
        if run.maxq_evaluation == "stack":
            return stack_policy_values(agent, model, run.time_limit)
        return evaluate_policy(model, maxq_policy(agent), run.time_limit)

    result = _run(model, run, chunk, values)
    return agent, result


def train_flat(
    config: FlatQConfig, run: TaxiRun, seed: int, model: TabularModel | None = None
) -> tuple[FlatQLearner, RunResult]:
    """Train flat Q-learning on (rainy) Taxi under the same protocol as :func:`train_maxq`."""
    model = model if model is not None else taxi_model()
    agent_rng, env_rng = np.random.default_rng(seed).spawn(2)
    learner = FlatQLearner(N_ACTIONS, config, agent_rng)
    sim = TabularSimulator(model, env_rng)
    state = [sim.reset(), 0]

    def chunk(n: int) -> None:
        s, t = state
        act = learner.act
        observe = learner.observe
        step = sim.step
        for _ in range(n):
            a = act(s)
            s2, r, done = step(a)
            observe(s, a, r, s2, done)
            s = s2
            t += 1
            if done or t >= run.time_limit:
                s = sim.reset()
                t = 0
        state[0], state[1] = s, t

    result = _run(
        model, run, chunk, lambda: evaluate_policy(model, flat_policy(learner), run.time_limit)
    )
    return learner, result


__all__: Sequence[str] = [
    "FLAT_TAXI_CONFIG",
    "IN_TAXI",
    "LANDMARKS",
    "MAXQ_TAXI_CONFIG",
    "N_ACTIONS",
    "N_STATES",
    "TIME_LIMIT",
    "RunResult",
    "TabularModel",
    "TabularSimulator",
    "TaxiRun",
    "decode",
    "evaluate_policy",
    "flat_policy",
    "is_delivered",
    "maxq_policy",
    "mean_initial_return",
    "model_from_transitions",
    "optimal_values",
    "stack_policy_values",
    "taxi_hierarchy",
    "taxi_model",
    "train_flat",
    "train_maxq",
]
