"""MAXQ-Q learning (Dietterich 2000, Table 4) run as an explicit, resumable task stack.

Each :class:`MaxQAgent` keeps its stack of active subtasks as data instead of recursive calls,
so that many agents can act concurrently, each one primitive at a time, and a human can take
an agent over (:meth:`MaxQAgent.suspend`) and hand it back (:meth:`MaxQAgent.resume`) while
what the human does still trains the tables (:meth:`MaxQAgent.observe_external`).

One step of an agent::

    primitive = agent.act(state)          # descends the stack to a primitive
    ...environment executes primitive.action...
    agent.observe(reward, next_state, duration=1.0, terminated=False)

Learning (all-states updating, Dietterich's Table 4 with pseudo-rewards). When child ``a`` of
subtask ``i`` terminates in ``s'`` at time ``t'``, for every state ``s_j`` visited while ``a``
ran (at time ``t_j``), with ``N = t' - t_j``::

    C(i, s_j, a)  <- (1 - alpha) C(i, s_j, a)
                     + alpha gamma^N [C(i, s', a*) + V(a*, s')]
    C~(i, s_j, a) <- (1 - alpha) C~(i, s_j, a)
                     + alpha gamma^N [R~_i(s') + C~(i, s', a*) + V(a*, s')]
    a* = argmax_a' [C~(i, s', a') + V(a', s')]

where the bracket is 0 (C) and ``R~_i(s')`` (C~) if ``i`` itself ended in ``s'``. Primitives
update ``V(p, s) <- (1 - alpha) V(p, s) + alpha r``. A composite's value is
``V(i, s) = V(a_g, s) + C(i, s, a_g)`` with ``a_g`` its locally greedy child (by C~ + V).

Termination: after every primitive, the stack is checked from the root down; the highest
subtask whose predicate holds ends, and every subtask below it ends with it (their completion
updates see them as ended). ``terminated=True`` (the environment's episode ended) ends all.

Durations: ``duration`` is how long the primitive took, in primitive steps or in seconds; the
discount of a completion update is ``gamma ** (elapsed duration)`` so with ``duration=1`` it is
Dietterich's ``gamma^N`` over ``N`` primitive steps. The reward passed to ``observe`` is the
(undiscounted) reward accumulated during the primitive.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from usarteam.maxq.errors import StackError
from usarteam.maxq.hierarchy import Hierarchy, Primitive, StateKey, constant_key
from usarteam.maxq.schedules import (
    Constant,
    EpsilonGreedy,
    Exploration,
    Schedule,
    UniformStream,
)
from usarteam.maxq.tables import MaxQTables

if TYPE_CHECKING:
    from usarteam.maxq.team import Team

# Frame layout (a list, for speed): node index, child position (-1: not chosen), start index
# of the current child's states in the trajectory.
_NODE, _CHILD, _START = 0, 1, 2


@dataclass(frozen=True)
class AgentConfig:
    """Learning parameters of a :class:`MaxQAgent`."""

    gamma: float = 1.0
    """Discount per unit of duration (per primitive step when ``duration=1``)."""
    learning_rate: Schedule = field(default_factory=lambda: Constant(0.25))
    """alpha as a function of the agent's number of learning updates so far."""
    exploration: Exploration = field(default_factory=lambda: EpsilonGreedy(Constant(0.1)))
    """Default exploration of every subtask without its own ``Subtask.exploration``; evaluated
    at the node's number of choices so far."""
    all_states_updating: bool = True
    """Update C for every state visited while a child ran (Dietterich's Table 4); ``False``:
    only the state where the child started."""
    max_update_states: int | None = None
    """Cap on the states updated per child termination (the most recent ones); bounds the
    cost and the memory of very long children. ``None``: no cap."""
    sample_average: bool = False
    """The step size of an entry is ``min(learning_rate, 1 / n)``, ``n`` its number of updates
    so far, this one included (the tables count them, checkpoints keep them): an entry that
    saw many updates moves little on one outlier, a new one learns at the full rate. For
    learning on from trained tables (a single unlucky outcome must not flip a well-known
    greedy choice, which no greedy agent would then try again); ``False``: ``learning_rate``
    everywhere (counts are kept all the same)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"AgentConfig.gamma must be in [0, 1], got {self.gamma}")
        if self.max_update_states is not None and self.max_update_states < 1:
            raise ValueError(
                f"AgentConfig.max_update_states must be >= 1 or None, got {self.max_update_states}"
            )


class _Compiled:
    """Per-node lookups of a hierarchy flattened into lists (hot-path speed)."""

    def __init__(self, h: Hierarchy, config: AgentConfig) -> None:
        n = len(h.nodes)
        self.is_prim = [nd.is_primitive for nd in h.nodes]
        self.children = [nd.children for nd in h.nodes]
        self.params = [nd.params for nd in h.nodes]
        self.names = [nd.name for nd in h.nodes]
        self.primitive: list[Primitive | None] = [nd.primitive for nd in h.nodes]
        self.pkey: list[Callable[[Any], StateKey] | None] = [None] * n
        self.term: list[Callable[[Any, Any], bool] | None] = [None] * n
        self.keyfns: list[tuple[Callable[[Any, Any], StateKey], ...]] = [()] * n
        self.group: list[tuple[int, ...]] = [()] * n
        self.coord: list[Callable[[tuple[str, ...]], StateKey] | None] = [None] * n
        self.pseudo: list[Callable[[Any, Any], float] | None] = [None] * n
        self.avail: list[Callable[[Any, Any], Sequence[bool]] | None] = [None] * n
        self.explore: list[Exploration] = [config.exploration] * n
        self.child_pos: list[dict[int, int]] = [{} for _ in range(n)]
        for nd in h.nodes:
            i = nd.index
            if nd.is_primitive:
                assert nd.primitive is not None
                fn = nd.primitive.abstraction
                self.pkey[i] = None if fn is constant_key else fn
                continue
            st = nd.subtask
            assert st is not None
            self.term[i] = st.terminal
            self.coord[i] = st.coordination
            self.pseudo[i] = st.pseudo_reward
            self.avail[i] = st.available
            if st.exploration is not None:
                self.explore[i] = st.exploration
            fns: list[Callable[[Any, Any], StateKey]] = []
            groups = []
            for c in nd.children:
                child = h.nodes[c]
                fn = st.child_abstractions.get(
                    child.name, st.child_abstractions.get(child.template, st.abstraction)
                )
                if fn not in fns:
                    fns.append(fn)
                groups.append(fns.index(fn))
            self.keyfns[i] = tuple(fns)
            self.group[i] = tuple(groups)
            self.child_pos[i] = {c: k for k, c in enumerate(nd.children)}


class MaxQAgent:
    """One agent running a MAXQ hierarchy as a resumable stack, learning with MAXQ-Q.

    Args:
        hierarchy: The task hierarchy.
        config: Learning parameters.
        rng: The agent's random generator (exploration); pass one derived from the run seed.
            ``None``: a Generator seeded with 0.
        tables: Tables to learn into; pass the same object to several agents to share them.
            ``None``: fresh tables of its own.
        team: Optional :class:`usarteam.maxq.team.Team` for the cooperative extension.
        agent_id: Identifier within the team (hashable); default: the join order.

    Attributes:
        tables: The :class:`MaxQTables` being learned.
        training: If ``False``, ``act`` is greedy (no exploration) and ``observe`` updates no
            table; the stack still runs.
    """

    def __init__(
        self,
        hierarchy: Hierarchy,
        config: AgentConfig | None = None,
        rng: np.random.Generator | None = None,
        tables: MaxQTables | None = None,
        team: Team | None = None,
        agent_id: Hashable | None = None,
    ) -> None:
        self.hierarchy = hierarchy
        self.config = config if config is not None else AgentConfig()
        if rng is None:
            rng = np.random.default_rng(0)
        self._u = UniformStream(rng)
        self._cp = _Compiled(hierarchy, self.config)
        self.tables = tables if tables is not None else MaxQTables(hierarchy)
        self._stack: list[list[int]] = []
        self._traj: list[tuple[Any, float, list[list[StateKey]]]] = []
        self._pending: int = -1
        self._pending_key: StateKey = ()
        self._last_obs: Any = None
        self._has_obs = False
        self._time = 0.0
        self._suspended = False
        self.training = True
        self.updates = 0
        """Number of learning steps taken (primitive transitions observed while training)."""
        self._choice_count = [0] * len(hierarchy.nodes)
        self.choice_observer: Callable[[int, Sequence[int], int], None] | None = None
        """Called at every choice :meth:`act` makes as ``(node index, available child
        positions in order, chosen position)``: to measure how often the tables choose
        something else than the first available child (what zero tables choose)."""
        # State keys (without the coordination context) per node of the state that observe()
        # ended in: the act() after it evaluates the same state again (the subtasks the ended
        # ones return to, the children it descends into). Keys are functions of the state,
        # and the same state object is the same state (as act() assumes when it skips the
        # termination check); values are never memoised (the tables change in between).
        self._memo_obs: Any = None
        self._memo_keys: dict[int, list[StateKey]] = {}
        self.team = team
        self.agent_id: Hashable = agent_id
        if team is not None:
            self.agent_id = team.join(self, agent_id)

    # -- inspection -------------------------------------------------------------------------

    @property
    def stack(self) -> list[str]:
        """Names of the active nodes, root first, ending with the pending primitive if any."""
        names = [self._cp.names[f[_NODE]] for f in self._stack]
        if self._pending >= 0:
            names.append(self._cp.names[self._pending])
        return names

    @property
    def suspended(self) -> bool:
        """Whether something else (a human) is driving the agent."""
        return self._suspended

    @property
    def time(self) -> float:
        """Sum of the durations observed in the current episode."""
        return self._time

    def current_child(self, subtask: str) -> str | None:
        """Name of the child the agent is executing in ``subtask``, if it is on the stack."""
        idx = self.hierarchy.index(subtask)
        for f in self._stack:
            if f[_NODE] == idx and f[_CHILD] >= 0:
                return self._cp.names[self._cp.children[idx][f[_CHILD]]]
        return None

    # -- keys and values --------------------------------------------------------------------

    def _build_specs(self) -> None:
        """Per subtask node: the child rows the hot loop iterates (table dicts bound)."""
        cp = self._cp
        tab = self._tables
        specs: list[Any] = []
        for i in range(len(cp.is_prim)):
            if cp.is_prim[i]:
                specs.append(None)
                continue
            c_tab = tab.C[i]
            ct_tab = tab.C_tilde[i]
            assert c_tab is not None and ct_tab is not None
            separate = ct_tab is not c_tab
            rows = []
            for k, c in enumerate(cp.children[i]):
                prim = cp.is_prim[c]
                rows.append(
                    (
                        k,
                        c,
                        prim,
                        cp.pkey[c],
                        tab.V[c] if prim else None,
                        c_tab[k],
                        ct_tab[k],
                        cp.group[i][k],
                    )
                )
            specs.append((tuple(rows), cp.avail[i], cp.params[i], separate, len(rows)))
        self._specs = specs
        self._all_prim = [
            not cp.is_prim[i] and all(cp.is_prim[c] for c in cp.children[i])
            for i in range(len(cp.is_prim))
        ]
        self._all_pos = [list(range(len(cp.children[i]))) for i in range(len(cp.is_prim))]

    @property
    def tables(self) -> MaxQTables:
        """The :class:`MaxQTables` being learned (assignable, e.g. after loading)."""
        return self._tables

    @tables.setter
    def tables(self, tables: MaxQTables) -> None:
        if tables.hierarchy is not self.hierarchy:
            raise ValueError(
                "tables belong to a different Hierarchy object; build tables with "
                "MaxQTables(hierarchy) or load them for this hierarchy"
            )
        self._tables = tables
        self._build_specs()

    def _keys(self, i: int, obs: Any) -> list[StateKey]:
        cp = self._cp
        keys = None
        memo = obs is self._memo_obs
        if memo:
            keys = self._memo_keys.get(i)
        if keys is None:
            p = cp.params[i]
            fns = cp.keyfns[i]
            keys = [fns[0](obs, p)] if len(fns) == 1 else [fn(obs, p) for fn in fns]
            if memo:
                self._memo_keys[i] = keys
        coord = cp.coord[i]
        if coord is not None:
            # The others' choices change as they act: the context is never memoised.
            ctx = coord(self.team.others(self.agent_id, i)) if self.team is not None else coord(())
            keys = [(k, ctx) for k in keys]
        return keys

    def _memo_start(self, obs: Any) -> None:
        """Memoise the state keys of ``obs`` until the end of the next :meth:`act`."""
        self._memo_obs = obs
        self._memo_keys = {}

    def _memo_end(self) -> None:
        self._memo_obs = None
        self._memo_keys = {}

    def _candidates(
        self, i: int, obs: Any, keys: list[StateKey], memo: dict[int, float | None]
    ) -> tuple[list[int], list[float], list[float], int]:
        """Available child positions at ``obs`` with their C~ + V and C + V values, and the
        index (into those lists) of the first largest C~ + V (-1 if none is available)."""
        rows, avail, params, separate, n_rows = self._specs[i]
        mask = None
        if avail is not None:
            mask = avail(obs, params)
            if len(mask) != n_rows:
                raise StackError(
                    f"subtask {self._cp.names[i]!r}: available() returned {len(mask)} flags "
                    f"for {n_rows} children"
                )
        cands: list[int] = []
        qt: list[float] = []
        q: list[float] = [] if separate else qt
        best = -1
        best_v = -math.inf
        if mask is None and not separate and self._all_prim[i]:
            # Fast path (e.g. a navigation subtask over primitives): no mask, no C~, no recursion.
            for k, _, _, pk, vd, cd, _, g in rows:
                cv = cd.get(keys[g], 0.0) + vd.get(() if pk is None else pk(obs), 0.0)
                if cv > best_v:
                    best_v = cv
                    best = k  # no mask: the candidate index is the child position
                qt.append(cv)
            return self._all_pos[i], qt, qt, best
        for k, c, prim, pk, vd, cd, ctd, g in rows:
            if mask is not None and not mask[k]:
                continue
            if prim:
                v = vd.get(() if pk is None else pk(obs), 0.0)
            else:
                v = self._value(c, obs, memo)
                if v is None:
                    continue
            key = keys[g]
            cv = cd.get(key, 0.0) + v
            if separate:
                q.append(cv)
                cv = ctd.get(key, 0.0) + v
            if cv > best_v:
                best_v = cv
                best = len(cands)
            cands.append(k)
            qt.append(cv)
        return cands, qt, q, best

    def _value(self, i: int, obs: Any, memo: dict[int, float | None]) -> float | None:
        """V(i, obs) for a subtask node; ``None`` if it is terminal or has no available child."""
        if i in memo:
            return memo[i]
        cp = self._cp
        if cp.term[i](obs, cp.params[i]):  # type: ignore[misc]
            memo[i] = None
            return None
        memo[i] = None  # guards against re-entry while computing
        _, _, q, best = self._candidates(i, obs, self._keys(i, obs), memo)
        v = q[best] if best >= 0 else None
        memo[i] = v
        return v

    def value(self, node: str, obs: Any) -> float:
        """V(node, obs): expected reward of executing ``node`` from ``obs`` greedily.

        Raises:
            StackError: If the subtask is terminal or has no available child at ``obs``.
        """
        i = self.hierarchy.index(node)
        if self._cp.is_prim[i]:
            pk = self._cp.pkey[i]
            return self.tables.V[i].get(() if pk is None else pk(obs), 0.0)  # type: ignore[union-attr]
        v = self._value(i, obs, {})
        if v is None:
            raise StackError(f"subtask {node!r} is terminal or has no available child here")
        return v

    def q_values(self, subtask: str, obs: Any, pseudo: bool = False) -> dict[str, float]:
        """Q(subtask, obs, a) = V(a, obs) + C(subtask, obs, a) for each available child ``a``.

        Args:
            subtask: Subtask node name.
            obs: The state.
            pseudo: Use C~ (the locally optimal policy's values) instead of C.
        """
        i = self.hierarchy.index(subtask)
        if self._cp.is_prim[i]:
            raise ValueError(f"q_values needs a subtask, {subtask!r} is a primitive")
        cands, qt, q, _ = self._candidates(i, obs, self._keys(i, obs), {})
        kids = self._cp.children[i]
        vals = qt if pseudo else q
        return {self._cp.names[kids[k]]: vals[n] for n, k in enumerate(cands)}

    def greedy_primitive(self, obs: Any) -> Primitive:
        """The primitive the hierarchically greedy policy takes in ``obs`` from a fresh stack.

        Descends from the root choosing the available child with the largest C~ + V at every
        level. Does not touch the agent's own stack or tables.

        Raises:
            StackError: If the root is terminal at ``obs`` or a subtask has no available child.
        """
        cp = self._cp
        i = self.hierarchy.root
        term = cp.term[i]
        assert term is not None
        if term(obs, cp.params[i]):
            raise StackError(f"root {cp.names[i]!r} is terminal in state {obs!r}")
        memo: dict[int, float | None] = {}
        while True:
            cands, _, _, best = self._candidates(i, obs, self._keys(i, obs), memo)
            if not cands:
                raise StackError(f"subtask {cp.names[i]!r} has no available child in {obs!r}")
            c = cp.children[i][cands[best]]
            if cp.is_prim[c]:
                prim = cp.primitive[c]
                assert prim is not None
                return prim
            i = c

    # -- stack machine ----------------------------------------------------------------------

    def _set_choice(self, level: int, pos: int) -> None:
        f = self._stack[level]
        f[_CHILD] = pos
        if level == 0:
            # Nothing below the root's new child needs older states: start a fresh trajectory.
            self._traj.clear()
        f[_START] = len(self._traj)
        if self.team is not None:
            i = f[_NODE]
            name = self._cp.names[self._cp.children[i][pos]] if pos >= 0 else None
            self.team._set_choice(self.agent_id, i, name)

    def _pop(self) -> None:
        f = self._stack.pop()
        if self.team is not None:
            self.team._set_choice(self.agent_id, f[_NODE], None)

    def _trim(self, keep: int) -> None:
        """Forget all but the last ``keep`` visited states (no update would use them)."""
        drop = len(self._traj) - keep
        del self._traj[:drop]
        for f in self._stack:
            f[_START] = max(0, f[_START] - drop)

    def _first_terminated(self, obs: Any) -> int:
        cp = self._cp
        for j, f in enumerate(self._stack):
            i = f[_NODE]
            if cp.term[i](obs, cp.params[i]):  # type: ignore[misc]
                return j
        return len(self._stack)

    def _sync(self, obs: Any) -> None:
        """Pop subtasks that are terminal at ``obs`` without learning (state changed outside)."""
        k = self._first_terminated(obs)
        if k < len(self._stack):
            while len(self._stack) > k:
                self._pop()
            if self._stack:
                self._set_choice(len(self._stack) - 1, -1)
            else:
                self._traj.clear()
        self._last_obs = obs
        self._has_obs = True

    def act(self, obs: Any) -> Primitive:
        """Choose the next primitive for state ``obs``, descending the stack as needed.

        Explores with each subtask's exploration policy while ``training``, else greedy.
        Children that are terminal in ``obs`` or masked by ``available`` are never chosen.

        Raises:
            StackError: If suspended, if a primitive is still pending (call ``observe``), if
                the root is terminal at ``obs``, or if a subtask has no available child.
        """
        if self._suspended:
            raise StackError("act() while suspended: the agent is driven externally; resume()")
        if self._pending >= 0:
            raise StackError(
                f"act() with primitive {self._cp.names[self._pending]!r} still pending: "
                "call observe() with its outcome first"
            )
        cp = self._cp
        stack = self._stack
        if obs is not self._last_obs and stack:
            self._sync(obs)
        if not stack:
            root = self.hierarchy.root
            if cp.term[root](obs, cp.params[root]):  # type: ignore[misc]
                raise StackError(
                    f"root {cp.names[root]!r} is terminal in state {obs!r}: the episode is over"
                )
            stack.append([root, -1, 0])
        memo: dict[int, float | None] = {}
        keys_of = self._keys
        level_keys = []
        for f in stack:
            level_keys.append(keys_of(f[_NODE], obs))
        explore = self.training
        while True:
            level = len(stack) - 1
            i = stack[level][_NODE]
            cands, qt, _, best = self._candidates(i, obs, level_keys[level], memo)
            if not cands:
                raise StackError(
                    f"subtask {cp.names[i]!r} has no available child in state {obs!r} "
                    f"(stack {self.stack})"
                )
            if explore:
                n = self._choice_count[i]
                self._choice_count[i] = n + 1
                pos = cp.explore[i].choose(qt, cands, n, self._u)
            else:
                pos = cands[best]
            if self.choice_observer is not None:
                self.choice_observer(i, cands, pos)
            self._set_choice(level, pos)
            c = cp.children[i][pos]
            if cp.is_prim[c]:
                break
            stack.append([c, -1, 0])
            level_keys.append(self._keys(c, obs))
        self._traj.append((obs, self._time, level_keys))
        cap = self.config.max_update_states
        if cap is not None and len(self._traj) > 2 * cap:
            self._trim(cap)
        self._pending = c
        pk = cp.pkey[c]
        self._pending_key = () if pk is None else pk(obs)
        self._memo_end()
        prim = cp.primitive[c]
        assert prim is not None
        return prim

    def observe(
        self, reward: float, obs: Any, duration: float = 1.0, terminated: bool = False
    ) -> None:
        """Report the outcome of the pending primitive and learn from it.

        Args:
            reward: Reward accumulated while the primitive ran.
            obs: The state after it.
            duration: How long it took (primitive steps or seconds); discounting is
                ``gamma ** duration``.
            terminated: The environment's episode ended (every subtask ends).

        Raises:
            StackError: If no primitive is pending.
        """
        if self._pending < 0:
            raise StackError("observe() without a pending primitive: call act() first")
        p = self._pending
        self._pending = -1
        alpha = 0.0
        if self.training:
            alpha = self.config.learning_rate(self.updates)
            self.updates += 1
            d = self.tables.V[p]
            assert d is not None
            k = self._pending_key
            old = d.get(k, 0.0)
            d[k] = old + self._step(self.tables.NV[p], k, alpha) * (reward - old)  # type: ignore[arg-type]
        self._time += duration
        self._after_step(obs, terminated, alpha)

    def _step(self, counts: dict[StateKey, int], key: StateKey, alpha: float) -> float:
        """Count one update of an entry; its step size (see ``AgentConfig.sample_average``)."""
        n = counts.get(key, 0) + 1
        counts[key] = n
        if self.config.sample_average and n * alpha > 1.0:
            return 1.0 / n
        return alpha

    def _after_step(self, obs: Any, terminated: bool, alpha: float) -> None:
        self._memo_start(obs)
        cp = self._cp
        stack = self._stack
        top = len(stack) - 1
        k = 0 if terminated else self._first_terminated(obs)
        if self.training and top >= 0:
            tab = self.tables
            traj = self._traj
            gamma = self.config.gamma
            t_now = self._time
            n_traj = len(traj)
            cap = self.config.max_update_states
            lowest = k - 1 if k > 0 else 0
            for j in range(top, lowest - 1, -1):
                f = stack[j]
                pos = f[_CHILD]
                if pos < 0:
                    continue
                i = f[_NODE]
                c_d = tab.C[i][pos]  # type: ignore[index]
                ct_d = tab.C_tilde[i][pos]  # type: ignore[index]
                n_d = tab.NC[i][pos]  # type: ignore[index]

                separate = ct_d is not c_d
                if j >= k:
                    target_c = 0.0
                    pr = cp.pseudo[i]
                    target_ct = pr(obs, cp.params[i]) if pr is not None else 0.0
                else:
                    _, qt, q, b = self._candidates(i, obs, self._keys(i, obs), {})
                    if b < 0:
                        raise StackError(
                            f"subtask {cp.names[i]!r} has no available child in state {obs!r}"
                        )
                    target_c = q[b]
                    target_ct = qt[b]
                g = cp.group[i][pos]
                start = f[_START]
                if not self.config.all_states_updating:
                    rng_q: Sequence[int] = (start,) if start < n_traj else ()
                else:
                    if cap is not None and n_traj - start > cap:
                        start = n_traj - cap
                    rng_q = range(start, n_traj)
                for qi in rng_q:
                    entry = traj[qi]
                    key = entry[2][j][g]
                    disc = 1.0 if gamma == 1.0 else gamma ** (t_now - entry[1])
                    a = self._step(n_d, key, alpha)
                    old = c_d.get(key, 0.0)
                    c_d[key] = old + a * (disc * target_c - old)
                    if separate:
                        old = ct_d.get(key, 0.0)
                        ct_d[key] = old + a * (disc * target_ct - old)
        while len(stack) > k:
            self._pop()
        if stack:
            self._set_choice(len(stack) - 1, -1)
        else:
            self._traj.clear()
            self._time = 0.0
        self._last_obs = obs
        self._has_obs = True

    # -- external control -------------------------------------------------------------------

    def suspend(self) -> None:
        """Hand the agent to an external driver (a human); the stack is kept.

        Raises:
            StackError: If a primitive is pending (report it with ``observe`` first).
        """
        if self._pending >= 0:
            raise StackError(
                f"suspend() with primitive {self._cp.names[self._pending]!r} pending: "
                "call observe() with its outcome first"
            )
        self._suspended = True
        self._memo_end()

    def resume(self, obs: Any = None) -> None:
        """Take control back. If ``obs`` is given, subtasks terminal in it are ended (no
        learning, since what happened in between is unknown)."""
        self._suspended = False
        self._memo_end()
        if obs is not None and self._stack:
            self._sync(obs)

    def observe_external(
        self,
        primitive: str,
        reward: float,
        obs: Any,
        duration: float = 1.0,
        terminated: bool = False,
        state: Any = None,
    ) -> None:
        """Learn from a primitive executed by the external driver while suspended.

        ``V(primitive, state)`` is updated. If a subtask on the stack has ``primitive`` as a
        child, the deepest such subtask takes it as its current child (subtasks below it are
        dropped without learning: the driver overrode them) and its completion function is
        updated like for its own choice. In every case the step joins the states the active
        subtasks are completing over, termination is checked and ended subtasks update their
        parents' completion functions, exactly as in :meth:`observe`.

        Args:
            primitive: Name of the primitive node that was executed.
            reward: Reward accumulated while it ran.
            obs: The state after it.
            duration: How long it took (see :meth:`observe`).
            terminated: The environment's episode ended.
            state: The state it was executed in; default: the agent's last observation.

        Raises:
            StackError: If not suspended, or no state is known.
            ValueError: If ``primitive`` is not a primitive node of the hierarchy.
        """
        if not self._suspended:
            raise StackError("observe_external() needs suspend() first")
        cp = self._cp
        p = self.hierarchy.index(primitive)
        if not cp.is_prim[p]:
            raise ValueError(f"observe_external: {primitive!r} is a subtask, not a primitive")
        if state is None:
            if not self._has_obs:
                raise StackError("observe_external(): no state known yet; pass state=")
            state = self._last_obs
        alpha = 0.0
        if self.training:
            alpha = self.config.learning_rate(self.updates)
            self.updates += 1
            pk = cp.pkey[p]
            d = self.tables.V[p]
            assert d is not None
            key = () if pk is None else pk(state)
            old = d.get(key, 0.0)
            d[key] = old + self._step(self.tables.NV[p], key, alpha) * (reward - old)  # type: ignore[arg-type]
        stack = self._stack
        if not stack:
            root = self.hierarchy.root
            if not cp.term[root](state, cp.params[root]):  # type: ignore[misc]
                stack.append([root, -1, 0])
                self._traj.clear()
        for j in range(len(stack) - 1, -1, -1):
            pos = cp.child_pos[stack[j][_NODE]].get(p)
            if pos is not None:
                while len(stack) > j + 1:
                    self._pop()
                self._set_choice(j, pos)
                break
        if stack:
            self._traj.append((state, self._time, [self._keys(f[_NODE], state) for f in stack]))
        self._time += duration
        self._after_step(obs, terminated, alpha)

    def snapshot(self) -> tuple[tuple[tuple[int, int], ...], int, StateKey]:
        """The stack as data: ``((node, child position), ...)``, pending primitive node (-1:
        none) and its V key. Pending completion updates are not part of it."""
        return (tuple((f[_NODE], f[_CHILD]) for f in self._stack), self._pending, self._pending_key)

    def restore(
        self, snapshot: tuple[tuple[tuple[int, int], ...], int, StateKey], obs: Any
    ) -> None:
        """Put the stack back to a :meth:`snapshot` taken in state ``obs``.

        Used to branch the agent over outcomes (exact evaluation, planning); completion
        updates pending at snapshot time are not restored.
        """
        frames, pending, pending_key = snapshot
        self._memo_end()
        while self._stack:
            self._pop()
        self._traj.clear()
        for level, (node, child) in enumerate(frames):
            self._stack.append([node, -1, 0])
            if child >= 0:
                self._set_choice(level, child)
        self._pending = pending
        self._pending_key = pending_key
        self._last_obs = obs
        self._has_obs = True

    def interrupt(self, subtask: str) -> None:
        """End every subtask below ``subtask`` now, so that ``subtask`` chooses again at the
        next :meth:`act` (e.g. when a trigger makes a forced child available).

        The ended subtasks' pending completion updates are discarded (they did not reach a
        terminal state).

        Raises:
            StackError: If a primitive is pending or ``subtask`` is not on the stack.
        """
        if self._pending >= 0:
            raise StackError(
                f"interrupt() with primitive {self._cp.names[self._pending]!r} pending: "
                "call observe() first"
            )
        idx = self.hierarchy.index(subtask)
        for level, f in enumerate(self._stack):
            if f[_NODE] == idx:
                while len(self._stack) > level + 1:
                    self._pop()
                self._set_choice(level, -1)
                return
        raise StackError(f"interrupt(): {subtask!r} is not on the stack {self.stack}")

    def reset(self) -> None:
        """Drop the stack (e.g. at a time-limit truncation); tables and counters are kept.

        Completion updates still pending for the dropped subtasks are discarded.
        """
        while self._stack:
            self._pop()
        self._memo_end()
        self._traj.clear()
        self._pending = -1
        self._time = 0.0
        self._last_obs = None
        self._has_obs = False


__all__ = ["AgentConfig", "MaxQAgent"]
