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
        # Shared tables (Primitive.value_table, Subtask.shared_completions) are one dict
        # object listed under every member.
        value_tables: dict[str, tuple[dict[StateKey, float], dict[StateKey, int]]] = {}
        for node in hierarchy.nodes:
            if node.is_primitive:
                name = node.primitive.value_table if node.primitive is not None else None
                if name is None:
                    v, nv = {}, {}
                else:
                    v, nv = value_tables.setdefault(name, ({}, {}))
                self.V.append(v)
                self.C.append(None)
                self.C_tilde.append(None)
                self.NV.append(nv)
                self.NC.append(None)
            else:
                n_kids = len(node.children)
                c: list[dict[StateKey, float]] = [{} for _ in range(n_kids)]
                nc: list[dict[StateKey, int]] = [{} for _ in range(n_kids)]
                has_pseudo = node.subtask is not None and node.subtask.pseudo_reward is not None
                ct = [{} for _ in range(n_kids)] if has_pseudo else c
                for group in hierarchy.shared_completions(node.index):
                    for k in group[1:]:
                        c[k], nc[k] = c[group[0]], nc[group[0]]
                        if has_pseudo:
                            ct[k] = ct[group[0]]
                self.V.append(None)
                self.C.append(c)
                self.NV.append(None)
                self.NC.append(nc)
                self.C_tilde.append(ct)

    def has_pseudo(self, node: int) -> bool:
        """Whether the subtask node keeps a separate C~ table."""
        return self.C_tilde[node] is not self.C[node]

    def _value_dicts(self) -> list[dict[StateKey, float]]:
        out: list[dict[StateKey, float]] = []
        for i in range(len(self.V)):
            v = self.V[i]
            if v is not None:
                out.append(v)
            c = self.C[i]
            if c is not None:
                out.extend(c)
                if self.has_pseudo(i):
                    out.extend(self.C_tilde[i] or [])
        return out

    def size(self) -> int:
        """Number of stored entries over all tables (C~ counted when separate, a shared
        table once)."""
        unique = {id(d): len(d) for d in self._value_dicts()}
        return sum(unique.values())

    def copy(self) -> MaxQTables:
        """A deep copy of the values and counts (same hierarchy, same sharing)."""
        out = MaxQTables(self.hierarchy)
        for i in range(len(self.V)):
            for src, dst in ((self.V[i], out.V[i]), (self.NV[i], out.NV[i])):
                if src is not None and dst is not None:
                    dst.update(src)
            for srcs, dsts in (
                (self.C[i], out.C[i]),
                (self.NC[i], out.NC[i]),
                (self.C_tilde[i] if self.has_pseudo(i) else None, out.C_tilde[i]),
            ):
                if srcs is not None and dsts is not None:
                    for a, b in zip(srcs, dsts, strict=True):
                        b.update(a)
        return out
