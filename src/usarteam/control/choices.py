"""The learned-choice counter: how much of what the controller does its tables decide.

At every choice a MAXQ agent makes at a hierarchy node, the counter records how many children
were available and whether the chosen one differs from the *first* available child. Zero
tables (the untrained ablation) break every tie by the first available child, so

- a choice with **one** option left was made by the masks (the shields and the physical
  masks), not by learning;
- a choice with **several** options that picks the first one is what zero tables would have
  done too;
- the **learned-choice share** is, of the choices with more than one option, the share where
  the chosen child differs from the first available one: the decisions the tables changed.

``SemiAutonomousController.choices`` is one :class:`ChoiceCounter` for the whole team;
``benchmarks/learning.py`` prints its summary per configuration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from usarteam.maxq import Hierarchy, MaxQAgent

__all__ = ["ChoiceCounter", "NodeChoices"]


@dataclass
class NodeChoices:
    """Counts of the choices made at one subtask node."""

    total: int = 0
    """Choices made."""
    multi: int = 0
    """Choices with more than one available child."""
    differs: int = 0
    """Choices with more than one available child where the chosen child is not the first
    available one."""

    def add(self, other: NodeChoices) -> None:
        """Add ``other``'s counts to these."""
        self.total += other.total
        self.multi += other.multi
        self.differs += other.differs

    @property
    def share(self) -> float:
        """``differs / multi`` (0 if no choice had more than one option)."""
        return self.differs / self.multi if self.multi else 0.0


class ChoiceCounter:
    """Counts the choices of the agents attached to it, per subtask node.

    Args:
        hierarchy: The hierarchy the agents run (node indices are named from it).
    """

    def __init__(self, hierarchy: Hierarchy) -> None:
        self._names = [n.template for n in hierarchy.nodes]
        self._counts = [NodeChoices() for _ in self._names]

    def attach(self, agent: MaxQAgent) -> None:
        """Record every choice ``agent`` makes from now on."""
        agent.choice_observer = self.record

    def record(self, node: int, available: Sequence[int], chosen: int) -> None:
        """Record one choice at node ``node`` among ``available`` child positions."""
        c = self._counts[node]
        c.total += 1
        if len(available) > 1:
            c.multi += 1
            if chosen != available[0]:
                c.differs += 1

    def per_node(self) -> dict[str, NodeChoices]:
        """Counts per subtask node that made at least one choice (``NG`` covers both
        ``NG(step)`` calls)."""
        out: dict[str, NodeChoices] = {}
        for name, c in zip(self._names, self._counts, strict=True):
            if c.total:
                out.setdefault(name, NodeChoices()).add(c)
        return out

    def total(self) -> NodeChoices:
        """Counts over all nodes."""
        t = NodeChoices()
        for c in self._counts:
            t.add(c)
        return t

    def merge(self, other: ChoiceCounter) -> None:
        """Add the counts of another counter of the same hierarchy.

        Raises:
            ValueError: If ``other`` counts another hierarchy's nodes.
        """
        if other._names != self._names:
            raise ValueError("ChoiceCounter.merge: the counters are for different hierarchies")
        for mine, theirs in zip(self._counts, other._counts, strict=True):
            mine.add(theirs)
