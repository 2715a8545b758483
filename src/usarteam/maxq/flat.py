"""Flat tabular Q-learning: the baseline MAXQ-Q is compared with.

Uses the same schedules and exploration policies as :class:`usarteam.maxq.agent.MaxQAgent`:
the learning rate at the number of updates so far, the exploration at the number of choices.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field

import numpy as np

from usarteam.maxq.schedules import (
    Constant,
    EpsilonGreedy,
    Exploration,
    Schedule,
    UniformStream,
    argmax_first,
)


@dataclass(frozen=True)
class FlatQConfig:
    """Parameters of :class:`FlatQLearner`."""

    gamma: float = 1.0
    """Discount per step."""
    learning_rate: Schedule = field(default_factory=lambda: Constant(0.25))
    """alpha as a function of the number of updates so far."""
    exploration: Exploration = field(default_factory=lambda: EpsilonGreedy(Constant(0.1)))
    """Exploration as a function of the number of choices so far."""
    initial_value: float = 0.0
    """Value of unvisited (state, action) pairs."""

    def __post_init__(self) -> None:
        from usarteam.maxq.agent import _check_schedules

        _check_schedules(self, "FlatQConfig")


class FlatQLearner:
    """Q(s, a) over hashable states and ``n_actions`` integer actions.

    Args:
        n_actions: Number of actions (``0 .. n_actions - 1``).
        config: Learning parameters.
        rng: Random generator for exploration.
    """

    def __init__(
        self,
        n_actions: int,
        config: FlatQConfig | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        if n_actions < 1:
            raise ValueError(f"n_actions must be >= 1, got {n_actions}")
        self.n_actions = n_actions
        self.config = config if config is not None else FlatQConfig()
        self._u = UniformStream(rng if rng is not None else np.random.default_rng(0))
        self.q: dict[Hashable, list[float]] = {}
        self.updates = 0
        self.choices = 0
        self._all = list(range(n_actions))

    def values(self, state: Hashable) -> list[float]:
        """Q(state, .) (created at ``initial_value`` if unseen)."""
        row = self.q.get(state)
        if row is None:
            row = self.q[state] = [self.config.initial_value] * self.n_actions
        return row

    def act(self, state: Hashable, available: Sequence[int] | None = None) -> int:
        """An exploring choice of action in ``state`` (among ``available`` if given)."""
        row = self.values(state)
        cands = self._all if available is None else list(available)
        vals = row if available is None else [row[a] for a in cands]
        n = self.choices
        self.choices = n + 1
        return self.config.exploration.choose(vals, cands, n, self._u)

    def greedy(self, state: Hashable) -> int:
        """The greedy action (first on ties)."""
        return argmax_first(self.values(state))

    def observe(
        self, state: Hashable, action: int, reward: float, next_state: Hashable, terminated: bool
    ) -> None:
        """One Q-learning update for the transition ``(state, action, reward, next_state)``."""
        cfg = self.config
        alpha = cfg.learning_rate(self.updates)
        self.updates += 1
        row = self.values(state)
        target = reward if terminated else reward + cfg.gamma * max(self.values(next_state))
        row[action] += alpha * (target - row[action])


__all__ = ["FlatQConfig", "FlatQLearner"]
