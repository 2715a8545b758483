"""The learned values of a hierarchy: V(a, s) for primitives, C and C~ for subtasks.

Tables are plain dicts from abstract state keys to floats (one dict per primitive, one per
(subtask, child) pair), because a Python dict lookup is the fastest random access to a float
from Python; :mod:`usarteam.maxq.checkpoint` turns them into JSON data. Unvisited entries read
as 0.0. Several agents may share one :class:`MaxQTables` (pass the same object) or keep their
own.
"""

from __future__ import annotations

from usarteam.maxq.hierarchy import Hierarchy, StateKey


class MaxQTables:
    """V, C and C~ tables for one hierarchy.

    Attributes:
        hierarchy: The hierarchy these tables belong to.
        V: ``V[node]`` is the dict ``key -> V(a, s)`` of a primitive node, ``None`` for
            subtasks.
        C: ``C[node][k]`` is the dict ``key -> C(i, s, child k)`` of a subtask node (``k`` is the
            child's position), ``None`` for primitives.
        C_tilde: Like ``C`` with the pseudo-reward included (C~); for subtasks without a
            pseudo-reward it is the very same list of dicts as ``C``.
        NV: ``NV[node]`` is the dict ``key -> number of updates`` of ``V[node]`` (primitives).
        NC: ``NC[node][k]``: the same for ``C[node][k]`` (C~ is updated with C, it shares
            the counts). Counts serve sample-average learning rates
            (:attr:`usarteam.maxq.agent.AgentConfig.sample_average`) and are saved with the
            values.
    """

    def __init__(self, hierarchy: Hierarchy) -> None:
        self.hierarchy = hierarchy
        self.V: list[dict[StateKey, float] | None] = []
        self.C: list[list[dict[StateKey, float]] | None] = []
        self.C_tilde: list[list[dict[StateKey, float]] | None] = []
        self.NV: list[dict[StateKey, int] | None] = []
        self.NC: list[list[dict[StateKey, int]] | None] = []
        for node in hierarchy.nodes:
            if node.is_primitive:
                self.V.append({})
                self.C.append(None)
                self.C_tilde.append(None)
                self.NV.append({})
                self.NC.append(None)
            else:
                c = [{} for _ in node.children]
                self.V.append(None)
                self.C.append(c)
                self.NV.append(None)
                self.NC.append([{} for _ in node.children])
                has_pseudo = node.subtask is not None and node.subtask.pseudo_reward is not None
                self.C_tilde.append([{} for _ in node.children] if has_pseudo else c)

    def has_pseudo(self, node: int) -> bool:
        """Whether the subtask node keeps a separate C~ table."""
        return self.C_tilde[node] is not self.C[node]

    def size(self) -> int:
        """Number of stored entries over all tables (C~ counted when separate)."""
        n = 0
        for i in range(len(self.V)):
            v = self.V[i]
            if v is not None:
                n += len(v)
            c = self.C[i]
            if c is not None:
                n += sum(len(d) for d in c)
                if self.has_pseudo(i):
                    n += sum(len(d) for d in self.C_tilde[i] or [])
        return n

    def copy(self) -> MaxQTables:
        """A deep copy of the values and counts (same hierarchy)."""
        out = MaxQTables(self.hierarchy)
        for i in range(len(self.V)):
            nv, nc = self.NV[i], self.NC[i]
            if nv is not None:
                out.NV[i] = dict(nv)
            if nc is not None:
                out.NC[i] = [dict(d) for d in nc]
            v = self.V[i]
            if v is not None:
                out.V[i] = dict(v)
            c = self.C[i]
            if c is not None:
                out.C[i] = [dict(d) for d in c]
                if self.has_pseudo(i):
                    out.C_tilde[i] = [dict(d) for d in self.C_tilde[i] or []]
                else:
                    out.C_tilde[i] = out.C[i]
        return out
