"""Learning-rate and exploration schedules, exploration policies and a fast uniform stream.

A schedule maps a count ``t`` (an int >= 0) to a value. Agents evaluate the learning rate at
their number of learning updates so far (primitive steps, own or external) and a subtask's
exploration schedule at the number of choices made in that node so far.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Schedule(Protocol):
    """A value that depends on a count ``t >= 0``."""

    def __call__(self, t: int) -> float: ...


@dataclass(frozen=True)
class Constant:
    """The same value at every count."""

    value: float
    """The value."""

    def __call__(self, t: int) -> float:
        return self.value


@dataclass(frozen=True)
class ExponentialDecay:
    """``max(minimum, start * rate ** t)``."""

    start: float
    """Value at ``t = 0``."""
    rate: float
    """Factor per count, in (0, 1]."""
    minimum: float = 0.0
    """Floor the value never goes below."""

    def __post_init__(self) -> None:
        if not 0.0 < self.rate <= 1.0:
            raise ValueError(f"ExponentialDecay.rate must be in (0, 1], got {self.rate}")

    def __call__(self, t: int) -> float:
        return max(self.minimum, self.start * self.rate**t)


@dataclass(frozen=True)
class LinearDecay:
    """From ``start`` to ``end`` linearly over ``duration`` counts, then ``end``."""

    start: float
    """Value at ``t = 0``."""
    end: float
    """Value from ``t = duration`` on."""
    duration: int
    """Counts over which the value moves from ``start`` to ``end``."""

    def __post_init__(self) -> None:
        if self.duration <= 0:
            raise ValueError(f"LinearDecay.duration must be > 0, got {self.duration}")

    def __call__(self, t: int) -> float:
        if t >= self.duration:
            return self.end
        return self.start + (self.end - self.start) * (t / self.duration)


class UniformStream:
    """Uniform floats in [0, 1) drawn in blocks from one :class:`numpy.random.Generator`.

    Drawing one float at a time from a Generator costs about a microsecond; blocks make it a
    list index. Same generator state -> same stream.
    """

    __slots__ = ("_block", "_buf", "_i", "_rng")

    def __init__(self, rng: np.random.Generator, block: int = 4096) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self._rng = rng
        self._block = block
        self._buf: list[float] = []
        self._i = 0

    def next(self) -> float:
        """The next uniform float in [0, 1)."""
        i = self._i
        if i >= len(self._buf):
            self._buf = self._rng.random(self._block).tolist()
            i = 0
        self._i = i + 1
        return self._buf[i]


class Exploration(Protocol):
    """Chooses one index of ``candidates`` given their values (higher is better)."""

    def choose(
        self, values: Sequence[float], candidates: Sequence[int], t: int, u: UniformStream
    ) -> int:
        """Return one element of ``candidates``; ``values[k]`` belongs to ``candidates[k]``."""
        ...


def argmax_first(values: Sequence[float]) -> int:
    """Position of the first maximum (deterministic tie-break)."""
    best = 0
    best_v = values[0]
    for k in range(1, len(values)):
        if values[k] > best_v:
            best_v = values[k]
            best = k
    return best


@dataclass(frozen=True)
class Greedy:
    """Always the best candidate (first on ties)."""

    def choose(
        self, values: Sequence[float], candidates: Sequence[int], t: int, u: UniformStream
    ) -> int:
        return candidates[argmax_first(values)]


@dataclass(frozen=True)
class EpsilonGreedy:
    """With probability ``epsilon(t)`` a uniformly random candidate, else the best one."""

    epsilon: Schedule
    """Exploration probability as a function of the node's choice count."""

    def choose(
        self, values: Sequence[float], candidates: Sequence[int], t: int, u: UniformStream
    ) -> int:
        n = len(candidates)
        if n > 1 and u.next() < self.epsilon(t):
            return candidates[min(int(u.next() * n), n - 1)]
        return candidates[argmax_first(values)]


@dataclass(frozen=True)
class Boltzmann:
    """Softmax over the values with temperature ``temperature(t)`` (> 0)."""

    temperature: Schedule
    """Temperature as a function of the node's choice count; tiny values act greedily."""

    def choose(
        self, values: Sequence[float], candidates: Sequence[int], t: int, u: UniformStream
    ) -> int:
        n = len(candidates)
        if n == 1:
            return candidates[0]
        temp = self.temperature(t)
        best = max(values)
        if temp <= 1e-9:
            return candidates[argmax_first(values)]
        weights = [math.exp((v - best) / temp) for v in values]
        x = u.next() * sum(weights)
        acc = 0.0
        for k in range(n):
            acc += weights[k]
            if x < acc:
                return candidates[k]
        return candidates[n - 1]


__all__ = [
    "Boltzmann",
    "Constant",
    "EpsilonGreedy",
    "Exploration",
    "ExponentialDecay",
    "Greedy",
    "LinearDecay",
    "Schedule",
    "UniformStream",
    "argmax_first",
]
