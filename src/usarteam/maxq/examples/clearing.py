"""Two agents, two regions to clear: a small domain for the cooperative extension.

A corridor of cells ``0 .. length - 1``; region 0 is cell 0, region 1 the last cell, each with
``work`` units to clear. Two agents start in the inner cells. Primitives: ``Left``, ``Right``,
``Work`` (one unit off the region the agent stands in, if any is left). Both agents act every
step (agent 0 chooses first, then agent 1, then the moves happen together); each agent gets -1
per step until both regions are clear, and the agents executing ``Clear(r)`` share
``clear_reward`` (r/k each, eq. 8) in the step region ``r`` becomes clear.

Hierarchy::

    Root          key (own cell, region 0 clear, region 1 clear)  [+ A_o if coordinated]
      Clear(r)    r in {0, 1}; terminal: region r clear; key (own cell, work left in r)
        Left, Right, Work   (available: only the move toward region r, Work once there)

Only the Root's choice is learned in earnest (which region to clear); ``Clear(r)`` is forced
by its availability mask, which also shows masks at work. An agent sees its own cell and
the work left, never the other agent's cell. With
``coordinated=True`` the Root's completion keys also hold the other agent's current Root
choice (the paper's A_o): agent 1 can then take the region agent 0 is *not* heading for, which
it cannot infer from its own observation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usarteam.maxq.agent import AgentConfig, MaxQAgent
from usarteam.maxq.hierarchy import Call, Hierarchy, Primitive, Subtask, constant_key, identity_key
from usarteam.maxq.team import Team

Obs = tuple[int, int, int]
"""An agent's observation: (own cell, work left in region 0, work left in region 1)."""


@dataclass(frozen=True)
class ClearingConfig:
    """The domain's size and rewards."""

    length: int = 5
    """Corridor cells; regions at both ends."""
    work: int = 3
    """Work units per region."""
    clear_reward: float = 6.0
    """Reward for clearing a region, shared by the agents clearing it."""
    step_limit: int = 40
    """Episode truncation."""


def _toward(cell: int, target: int) -> tuple[bool, bool, bool]:
    """Availability of (Left, Right, Work) in ``Clear``: head for the region, then work."""
    return (target < cell, target > cell, target == cell)


def clearing_hierarchy(config: ClearingConfig, coordinated: bool) -> Hierarchy:
    """The two-level hierarchy; ``coordinated`` adds the others' Root choices to Root's key."""
    last = config.length - 1

    def region_cell(r: int) -> int:
        return 0 if r == 0 else last

    return Hierarchy(
        "Root",
        [
            Subtask(
                "Root",
                children=[Call("Clear", {"r": 0}), Call("Clear", {"r": 1})],
                terminal=lambda o, p: o[1] == 0 and o[2] == 0,
                abstraction=lambda o, p: (o[0], o[1] == 0, o[2] == 0),
                coordination=identity_key if coordinated else None,
            ),
            Subtask(
                "Clear",
                children=["Left", "Right", "Work"],
                terminal=lambda o, p: o[1 + p["r"]] == 0,
                abstraction=lambda o, p: (o[0], o[1 + p["r"]]),
                available=lambda o, p: _toward(o[0], region_cell(p["r"])),
                params=("r",),
            ),
            Primitive("Left", action=-1, abstraction=constant_key),
            Primitive("Right", action=1, abstraction=constant_key),
            Primitive(
                "Work",
                action=0,
                abstraction=lambda o: (o[0] == 0 and o[1] > 0) or (o[0] == last and o[2] > 0),
            ),
        ],
    )


class ClearingEnv:
    """The joint environment of the two agents."""

    def __init__(self, config: ClearingConfig) -> None:
        self.config = config
        self.cells = [0, 0]
        self.left = [config.work, config.work]

    def reset(self, cells: tuple[int, int]) -> tuple[Obs, Obs]:
        """Start with the agents at ``cells`` and both regions full of work."""
        self.cells = list(cells)
        self.left = [self.config.work, self.config.work]
        return self.obs(0), self.obs(1)

    def obs(self, agent: int) -> Obs:
        return (self.cells[agent], self.left[0], self.left[1])

    @property
    def done(self) -> bool:
        return self.left[0] == 0 and self.left[1] == 0

    def step(self, actions: tuple[int, int]) -> list[int]:
        """Apply both agents' actions; returns the regions that became clear."""
        last = self.config.length - 1
        before = [x > 0 for x in self.left]
        for a, act in enumerate(actions):
            if act == 0:
                r = 0 if self.cells[a] == 0 else 1 if self.cells[a] == last else -1
                if r >= 0 and self.left[r] > 0:
                    self.left[r] -= 1
            else:
                self.cells[a] = min(last, max(0, self.cells[a] + act))
        return [r for r in (0, 1) if before[r] and self.left[r] == 0]


def starts(config: ClearingConfig) -> list[tuple[int, int]]:
    """Every start (agent 0's cell, agent 1's cell) over the inner cells."""
    inner = range(1, config.length - 1)
    return [(a, b) for a in inner for b in inner]


def make_team(
    config: ClearingConfig, coordinated: bool, agent_config: AgentConfig, seed: int
) -> tuple[Team, list[MaxQAgent]]:
    """A team of two agents with their own tables, one Generator per agent from ``seed``."""
    h = clearing_hierarchy(config, coordinated)
    team = Team()
    rngs = np.random.default_rng(seed).spawn(2)
    agents = [MaxQAgent(h, agent_config, rngs[k], team=team, agent_id=k) for k in range(2)]
    return team, agents


def run_episode(
    config: ClearingConfig,
    team: Team,
    agents: list[MaxQAgent],
    cells: tuple[int, int],
) -> tuple[int, float]:
    """One episode (learning if the agents are training); returns (steps, team return).

    ``steps`` is the makespan: the step at which both regions are clear (``step_limit`` if
    they never are).
    """
    env = ClearingEnv(config)
    obs = list(env.reset(cells))
    total = 0.0
    steps = 0
    for agent in agents:
        agent.reset()
    while steps < config.step_limit:
        actions = tuple(agents[k].act(obs[k]).action for k in range(2))
        # Who clears what is decided by the stacks before the move (eq. 8's k agents).
        sharing = {r: team.split_reward(config.clear_reward, f"Clear(r={r})") for r in (0, 1)}
        clearing = {k: agents[k].current_child("Root") for k in range(2)}
        cleared = env.step(actions)  # type: ignore[arg-type]
        steps += 1
        for k in range(2):
            reward = -1.0
            for r in cleared:
                if clearing[k] == f"Clear(r={r})":
                    reward += sharing[r]
            total += reward
            obs[k] = env.obs(k)
            agents[k].observe(reward, obs[k], 1.0, env.done)
        if env.done:
            break
    for agent in agents:
        agent.reset()
    return steps, total


def train(
    config: ClearingConfig,
    team: Team,
    agents: list[MaxQAgent],
    episodes: int,
    rng: np.random.Generator,
) -> None:
    """Train on ``episodes`` episodes from uniformly drawn starts."""
    all_starts = starts(config)
    picks = rng.integers(0, len(all_starts), size=episodes)
    for agent in agents:
        agent.training = True
    for i in picks:
        run_episode(config, team, agents, all_starts[int(i)])


def greedy_makespan(config: ClearingConfig, team: Team, agents: list[MaxQAgent]) -> float:
    """Mean makespan of the greedy team over every start (exact: the domain is deterministic)."""
    for agent in agents:
        agent.training = False
    spans = [run_episode(config, team, agents, s)[0] for s in starts(config)]
    for agent in agents:
        agent.training = True
    return float(np.mean(spans))


def optimal_makespan(config: ClearingConfig) -> float:
    """Mean over starts of the best makespan with one agent per region (a lower bound)."""
    last = config.length - 1
    best = []
    for a, b in starts(config):
        split1 = max(a, last - b)
        split2 = max(last - a, b)
        best.append(min(split1, split2) + config.work)
    return float(np.mean(best))


__all__ = [
    "ClearingConfig",
    "ClearingEnv",
    "clearing_hierarchy",
    "greedy_makespan",
    "make_team",
    "optimal_makespan",
    "run_episode",
    "starts",
    "train",
]
