"""The cooperative extension (paper eqs. 6-12): agents that see each other's choices.

A :class:`Team` knows, for every member, its *group* (any hashable the caller sets, e.g. the
region an agent is in; default ``None`` for everybody) and, for every subtask node on the
member's stack, the child it is currently executing there. This gives three things:

- **A_o in the state** (eqs. 6, 7, 9-11): a subtask declared with
  ``Subtask(coordination=fn)`` gets ``fn(others)`` appended to its completion keys, where
  ``others`` are the sorted child names currently chosen in the same node by the *other*
  members of the agent's group. So C^j(i, s, A_o, a) and V^j(i, s, A_o) are conditioned on what
  the others are doing, through an abstraction the caller picks (the names themselves, their
  count, ...).
- **Shared rewards** (eq. 8): :meth:`Team.split_reward` divides the reward for finishing a
  subtask among the k members of the group executing it: r / k each.
- **Sub-team values** (eq. 12): :meth:`Team.team_q` is the sum of the members' own Q values
  for a child; :meth:`Team.joint_choice` is the child that maximises it.

Each member has its own :class:`usarteam.maxq.tables.MaxQTables` by default; give several
members the same tables object to share them.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from usarteam.maxq.errors import MaxQError

if TYPE_CHECKING:
    from usarteam.maxq.agent import MaxQAgent


class Team:
    """Registry of cooperating :class:`usarteam.maxq.agent.MaxQAgent` s.

    Agents join by being constructed with ``team=``. All members must use the same hierarchy.
    """

    def __init__(self) -> None:
        self._agents: dict[Hashable, MaxQAgent] = {}
        self._group: dict[Hashable, Hashable] = {}
        # node index -> {agent id: current child name}
        self._choices: dict[int, dict[Hashable, str]] = {}
        self._hierarchy: Any = None

    # -- membership -------------------------------------------------------------------------

    def join(self, agent: MaxQAgent, agent_id: Hashable | None = None) -> Hashable:
        """Register ``agent`` (called by ``MaxQAgent.__init__``); returns its id."""
        if self._hierarchy is None:
            self._hierarchy = agent.hierarchy
        elif agent.hierarchy is not self._hierarchy:
            raise MaxQError("all team members must share one Hierarchy object")
        if agent_id is None:
            agent_id = len(self._agents)
            while agent_id in self._agents:
                agent_id += 1
        if agent_id in self._agents:
            raise MaxQError(f"agent id {agent_id!r} is already in the team")
        self._agents[agent_id] = agent
        self._group[agent_id] = None
        return agent_id

    @property
    def members(self) -> list[Hashable]:
        """Agent ids in join order."""
        return list(self._agents)

    def agent(self, agent_id: Hashable) -> MaxQAgent:
        """The member with id ``agent_id``."""
        try:
            return self._agents[agent_id]
        except KeyError:
            raise MaxQError(f"no agent {agent_id!r} in the team {self.members}") from None

    def set_group(self, agent_id: Hashable, group: Hashable) -> None:
        """Put a member in a group (e.g. the region it works in); only members of the same
        group see each other's choices."""
        self.agent(agent_id)
        self._group[agent_id] = group

    def group_of(self, agent_id: Hashable) -> Hashable:
        """The member's group."""
        self.agent(agent_id)
        return self._group[agent_id]

    # -- choices ----------------------------------------------------------------------------

    def _set_choice(self, agent_id: Hashable, node: int, child: str | None) -> None:
        d = self._choices.get(node)
        if child is None:
            if d is not None:
                d.pop(agent_id, None)
            return
        if d is None:
            d = self._choices[node] = {}
        d[agent_id] = child

    def others(self, agent_id: Hashable, node: int) -> tuple[str, ...]:
        """Sorted current child names in ``node`` of the other members of the agent's group."""
        d = self._choices.get(node)
        if not d:
            return ()
        grp = self._group[agent_id]
        group = self._group
        return tuple(sorted(c for a, c in d.items() if a != agent_id and group[a] == grp))

    def choices(self, subtask: str) -> dict[Hashable, str]:
        """Member id -> the child it currently executes in ``subtask`` (members running it)."""
        idx = self._index(subtask)
        return dict(self._choices.get(idx, {}))

    def executing(self, subtask: str, group: Hashable = None) -> list[Hashable]:
        """Members of ``group`` with ``subtask`` on their stack (in join order)."""
        idx = self._index(subtask)
        return [
            a
            for a, agent in self._agents.items()
            if self._group[a] == group and any(f[0] == idx for f in agent._stack)
        ]

    def split_reward(self, reward: float, subtask: str, group: Hashable = None) -> float:
        """Eq. 8: each of the k members of ``group`` executing ``subtask`` gets ``r / k``.

        Returns ``reward`` unchanged when nobody executes it (k taken as 1).
        """
        k = len(self.executing(subtask, group))
        return reward / max(1, k)

    # -- sub-team values (eq. 12) -----------------------------------------------------------

    def team_q(
        self, subtask: str, child: str, observations: Mapping[Hashable, Any], pseudo: bool = False
    ) -> float:
        """Q^sub-team(subtask, s, child) = sum over members j of Q^j(subtask, s_j, A_o, child).

        Args:
            subtask: The shared subtask's node name.
            child: The child's node name.
            observations: Member id -> that member's current state (the members of the
                sub-team).
            pseudo: Sum C~-based values instead of C-based ones.

        Raises:
            MaxQError: If ``child`` is not available to some member.
        """
        total = 0.0
        for a, obs in observations.items():
            q = self.agent(a).q_values(subtask, obs, pseudo=pseudo)
            if child not in q:
                raise MaxQError(
                    f"child {child!r} of {subtask!r} is not available to agent {a!r} "
                    f"(available: {sorted(q)})"
                )
            total += q[child]
        return total

    def joint_choice(
        self,
        subtask: str,
        observations: Mapping[Hashable, Any],
        candidates: Sequence[str] | None = None,
        pseudo: bool = False,
    ) -> tuple[str, float]:
        """The child of ``subtask`` maximising the sub-team's Q (eq. 12), and that Q.

        Only children available to every member (and in ``candidates`` if given) compete; ties
        go to the first in declaration order.

        Raises:
            MaxQError: If no child is available to all members.
        """
        per_agent = [
            self.agent(a).q_values(subtask, obs, pseudo=pseudo) for a, obs in observations.items()
        ]
        order = [self._hierarchy.nodes[c].name for c in self._hierarchy.node(subtask).children]
        best: tuple[str, float] | None = None
        for name in order:
            if candidates is not None and name not in candidates:
                continue
            if not all(name in q for q in per_agent):
                continue
            total = sum(q[name] for q in per_agent)
            if best is None or total > best[1]:
                best = (name, total)
        if best is None:
            raise MaxQError(f"no child of {subtask!r} is available to every member")
        return best

    def _index(self, subtask: str) -> int:
        if self._hierarchy is None:
            raise MaxQError("the team has no members yet")
        return int(self._hierarchy.index(subtask))


__all__ = ["Team"]
