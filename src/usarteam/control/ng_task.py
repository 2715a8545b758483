"""The NG-level task "identify and leave" and its MAXQ hierarchy (``benchmarks/ng_flat.py``).

The task is Dietterich's Taxi built from the real NG pieces of the controller: one robot on a
known map (a generated scene's ground truth; cells nobody can reach read as obstacles) starts
at a random free cell with a random heading; a victim cell V (a blocked VICTIM cell for the
episode) must be approached, faced and tagged; then the robot must reach an exit cell E (a
sub-scene doorway cell) and take ESS. V is 6-24 path-cost units from the start (to its nearest
free neighbour), E is 6-24 from V's free neighbours.

Actions (both learners): RotL, RotR, Fwd, Bwd, Wait (STANDBY), Tag, ESS. Rewards
(``usarteam.control.rewards``, ``DEFAULT_REWARDS``):

- NG primitives: :func:`~usarteam.control.rewards.ng_outcome` with the desired direction D_E
  towards the *current* target (V until tagged, then E): D_E is the first step of the shortest
  path (climbable cells cost 2, no corner cutting, ties within 0.3 go straight ahead, as the
  controller's ``best_step``); next to V it is the direction to face V. The path progress is
  the fall of the path cost to the target, the turn shaping the fall of the heading error to
  D_E; avoidance / turning bonuses are paid once per cell and only on a cell whose front was
  blocked on arrival, as the controller pays them. Wait costs ``wait`` (-1).
- Tag: ``tag_victim`` (+20) if V is not tagged yet and the robot stands next to V facing it,
  else ``tag_false`` (-20); nothing else happens.
- ESS at E ends the episode: ``exit_explored`` (+50) if V is tagged, ``exit_premature`` (-10)
  before. ESS anywhere else fails (no doorway there) and costs ``exit_premature``.
- An episode is cut at ``episode_cap`` primitives.

NG's state (the controller's NG features, relative to a target t): D_E relative to the heading
(0-7; next to V, 8 + the direction to turn to), the front cell's local class, back blocked,
front unvisited, whether the cell one step along D_E is unvisited (what a move along D_E earns
depends on it, and with backward moves that is not the front cell), bonus available.

MAXQ (``usarteam.maxq``, MAXQ-Q, all-states updating)::

    Root   key: tagged
     ├─ VI    key: facing V, path class to V, NG's state towards V
     │   ├─ NG(t=V, step=0|1)
     │   └─ Tag   V key: facing V, tagged
     └─ Exit  key: at E, path class to E, NG's state towards E
         ├─ NG(t=E, step=0|1)
         └─ ESS   V key: at E, tagged
    NG(t, step)  key: NG's state towards t; children RotL RotR Fwd Bwd Wait
                 (V of each keyed by NG's state towards the current target)

Exit is terminal until V is tagged, as Taxi's Put is while the passenger is not in the taxi:
the order is part of the structure. NG navigates one cell towards t per call, as the
controller's NG does: it ends when the move count's parity differs from ``step`` (so that the
parent can call it again at once) or at t (next to V facing it; at E). The engine gives every
bound parameter value its own node and tables; :func:`maxq_tables` makes the four NG nodes
share one set of completion tables (NG's key is relative to its target, so t adds nothing to
it) and a parent's two NG children share one completion table. Path classes use the
controller's bounds (1, 3, 7). VI's and Exit's key is the same for all their children: a failed
Tag or ESS leaves the robot where it was, and its completion must be comparable with NG's.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse.csgraph import dijkstra

from usarteam.control.features import (
    BLOCKED,
    CLIMB,
    FREE,
    ROBOT,
    dist_class,
    local_cells,
)
from usarteam.control.rewards import DEFAULT_REWARDS, RewardTable, heading_error, ng_outcome
from usarteam.mapping import GridGraph
from usarteam.maxq import (
    Call,
    Hierarchy,
    MaxQAgent,
    MaxQTables,
    Primitive,
    Subtask,
)
from usarteam.scene import generate_scene
from usarteam.scene.cells import HEADING_DELTAS, CellClass
from usarteam.world.types import Primitive as WorldPrimitive

__all__ = [
    "ACTIONS",
    "BWD",
    "ESS",
    "FWD",
    "ROT_L",
    "ROT_R",
    "TAG",
    "WAIT",
    "Episode",
    "IdentifyAndLeave",
    "NGState",
    "SceneMap",
    "TaskConfig",
    "build_maxq",
    "episode_stream",
    "maxq_tables",
    "ng_keys",
    "ng_nodes",
    "planner_action",
]

ACTIONS: tuple[str, ...] = ("RotL", "RotR", "Fwd", "Bwd", "Wait", "Tag", "ESS")
"""Action names; the action of a learner is the index into this tuple."""
ROT_L, ROT_R, FWD, BWD, WAIT, TAG, ESS = range(7)
_WORLD = (
    WorldPrimitive.ROTATE_LEFT,
    WorldPrimitive.ROTATE_RIGHT,
    WorldPrimitive.FORWARD,
    WorldPrimitive.BACKWARD,
)
_DR = [int(d[0]) for d in HEADING_DELTAS]
_DC = [int(d[1]) for d in HEADING_DELTAS]
_SQRT2 = 1.4142135623730951
_V, _E = "V", "E"
_PATH_BOUNDS = (1.0, 3.0, 7.0)
"""Path-cost classes of VI's and Exit's keys (the controller's ``_DIST_BOUNDS_PATH``)."""


@dataclass(frozen=True)
class TaskConfig:
    """The identify-and-leave task."""

    area_m2: float = 288.0
    """Scene area passed to ``generate_scene``."""
    n_subscenes: int = 5
    """Sub-scenes of the generated scene (their doorways are the exit cells)."""
    dist_range: tuple[float, float] = (6.0, 24.0)
    """Path cost range start -> next to V and next to V -> E."""
    episode_cap: int = 200
    """Primitives after which an episode is cut."""
    climb_cost: float = 2.0
    """Path cost of entering a climbable cell (the controller's ``FeatureConfig``)."""
    step_slack: float = 0.3
    """D_E ties: a step within this much of the best is as good; straight ahead wins."""
    rewards: RewardTable = DEFAULT_REWARDS
    """The reward table."""


@dataclass(frozen=True)
class Episode:
    """One drawn episode: start pose, victim V and exit E, with the path costs to them."""

    start: int
    """Flat start cell."""
    heading: int
    """Start heading (0..7)."""
    victim: int
    """Flat victim cell V (blocked during the episode)."""
    exit: int
    """Flat exit cell E."""
    to_v: list[float]
    """Path cost from every flat cell to the nearest free neighbour of V (inf: unreachable)."""
    to_e: list[float]
    """Path cost from every flat cell to E."""


@dataclass(frozen=True, slots=True)
class NGState:
    """What both learners observe after a primitive (each keeps what its keys need)."""

    tagged: bool
    done: bool
    moves: int
    """Successful moves so far (NG's one-cell calls end when its parity changes)."""
    rel_v: int
    """D_E towards V relative to the heading: 0..7 to move in; next to V, 8 + the direction
    to turn to (9..15); 0 once next to V and facing it."""
    rel_e: int
    """D_E towards E relative to the heading, 0 if none (at E)."""
    front: int
    """Local class of the front cell (FREE, CLIMB, BLOCKED, ...)."""
    back_blocked: bool
    front_unvisited: bool
    v_step_unvisited: bool
    """The cell one step along D_E towards V is unvisited (what a move along D_E earns
    depends on it; with backward moves the front cell is not that cell)."""
    e_step_unvisited: bool
    """The same towards E."""
    bonus: bool
    """An avoidance / turning bonus is still to be had on this cell."""
    facing_v: bool
    """Next to V and facing it (a Tag would find it)."""
    at_e: bool
    v_class: int
    """Path-cost class to V's neighbours (the controller's bounds 1, 3, 7: 0..3)."""
    e_class: int
    """Path-cost class to E."""

    def ng_key(self, target: str) -> tuple[int, ...]:
        """NG's state (and its primitives') relative to ``target`` ("V" or "E")."""
        if target == _V:
            rel, step_unvisited = self.rel_v, self.v_step_unvisited
        else:
            rel, step_unvisited = self.rel_e, self.e_step_unvisited
        return (
            rel,
            self.front,
            int(self.back_blocked),
            int(self.front_unvisited),
            int(step_unvisited),
            int(self.bonus),
        )

    def current_key(self) -> tuple[int, ...]:
        """NG's state relative to the current target (V until tagged, then E)."""
        return self.ng_key(_E if self.tagged else _V)

    def flat_key(self) -> tuple[int, ...]:
        """The flat learner's state: the same information without the decomposition."""
        return (
            int(self.tagged),
            self.rel_v,
            self.rel_e,
            self.front,
            int(self.back_blocked),
            int(self.front_unvisited),
            int(self.v_step_unvisited),
            int(self.e_step_unvisited),
            int(self.bonus),
            int(self.facing_v),
            int(self.at_e),
        )


class SceneMap:
    """The known map of one generated scene: passable cells, costs, doorway cells."""

    def __init__(self, seed: int, config: TaskConfig) -> None:
        self.config = config
        scene = generate_scene(config.area_m2, config.n_subscenes, seed=seed)
        terrain = np.asarray(scene.terrain)
        self.h, self.w = terrain.shape
        free = (terrain == CellClass.OPEN) | (terrain == CellClass.CLIMBABLE)
        self.free = free & np.asarray(scene.accessible)
        # The known map: cells nobody can reach read as obstacles.
        self.merged = np.where(self.free, terrain, CellClass.NON_CLIMBABLE).astype(np.uint8)
        self.cost = np.where(terrain == CellClass.CLIMBABLE, config.climb_cost, 1.0)
        self.cost_flat: list[float] = self.cost.ravel().tolist()
        self.graph = GridGraph(self.h, self.w)
        self.cells = np.flatnonzero(self.free)
        doors = {r * self.w + c for d in scene.doorways for r, c in d.cells}
        self.doors = np.array(sorted(k for k in doors if self.free.ravel()[k]), dtype=np.int64)
        if self.doors.size == 0:
            raise ValueError(f"scene seed {seed}: no accessible doorway cell to exit by")

    def neighbours(self, cell: int, passable: np.ndarray) -> list[int]:
        """Passable 8-neighbours of flat ``cell``."""
        r, c = divmod(cell, self.w)
        out = []
        for d in range(8):
            nr, nc = r + _DR[d], c + _DC[d]
            if 0 <= nr < self.h and 0 <= nc < self.w and passable[nr, nc]:
                out.append(nr * self.w + nc)
        return out

    def draw(self, rng: np.random.Generator) -> Episode:
        """A random episode with both path costs inside ``dist_range``."""
        lo, hi = self.config.dist_range
        for _ in range(10_000):
            start = int(rng.choice(self.cells))
            base = dijkstra(self.graph.build(self.free, self.cost), indices=start)
            near = self.cells[(base[self.cells] >= lo + 1.0) & (base[self.cells] <= hi + 1.0)]
            if near.size == 0:
                continue
            victim = int(rng.choice(near))
            passable = self.free.copy()
            passable.ravel()[victim] = False
            ring = self.neighbours(victim, passable)
            if not ring:
                continue
            g = self.graph.build(passable, self.cost)
            to_v = dijkstra(g, indices=ring, min_only=True)
            if not lo <= to_v[start] <= hi:
                continue
            doors = self.doors[self.doors != victim]
            if doors.size == 0:
                continue
            to_doors = dijkstra(g, indices=doors)
            # Every free neighbour of V must reach E: V must not cut a corridor in two.
            d_ring = to_doors[:, ring]
            near_e = d_ring.min(axis=1)
            ok = np.flatnonzero(np.isfinite(d_ring).all(axis=1) & (near_e >= lo) & (near_e <= hi))
            if ok.size == 0:
                continue
            k = int(rng.choice(ok))
            return Episode(
                start=start,
                heading=int(rng.integers(8)),
                victim=victim,
                exit=int(doors[k]),
                to_v=to_v.tolist(),
                to_e=to_doors[k].tolist(),
            )
        raise ValueError(
            f"no episode with path costs in {self.config.dist_range} found on this scene "
            "(widen TaskConfig.dist_range)"
        )


def episode_stream(scene: SceneMap, seed: int) -> Iterator[Episode]:
    """Endless episodes from one seed (both learners draw the same k-th episode)."""
    rng = np.random.default_rng(seed)
    while True:
        yield scene.draw(rng)


class IdentifyAndLeave:
    """One robot running one :class:`Episode` at a time on a :class:`SceneMap`."""

    def __init__(self, scene: SceneMap) -> None:
        self.scene = scene
        self.rw = scene.config.rewards
        self._local: dict[tuple[int, int], tuple[int, ...]] = {}
        self.ep: Episode | None = None

    # -- episode ----------------------------------------------------------------------------

    def reset(self, ep: Episode) -> NGState:
        """Start ``ep``; returns the first state."""
        sc = self.scene
        if self.ep is None or self.ep.victim != ep.victim:
            self._local.clear()
            self.merged = sc.merged.copy()
            self.merged.ravel()[ep.victim] = CellClass.VICTIM
            self.passable = sc.free.copy()
            self.passable.ravel()[ep.victim] = False
            self._pass_flat: list[bool] = self.passable.ravel().tolist()
        self.ep = ep
        self.r, self.c = divmod(ep.start, sc.w)
        self.heading = ep.heading
        self.visited = np.zeros(sc.h * sc.w, dtype=bool)
        self.visited[ep.start] = True
        self.bonus_paid = np.zeros(sc.h * sc.w, dtype=bool)
        self.entry_blocked = True  # as the controller's memory starts
        self.tagged = False
        self.done = False
        self.steps = 0
        self.moves = 0
        self.state = self._observe()
        return self.state

    def _episode(self) -> Episode:
        if self.ep is None:
            raise ValueError("no episode running: call reset(episode) first")
        return self.ep

    # -- features ---------------------------------------------------------------------------

    def _ok(self, r: int, c: int) -> bool:
        sc = self.scene
        return 0 <= r < sc.h and 0 <= c < sc.w and self._pass_flat[r * sc.w + c]

    def _step_ok(self, r: int, c: int, d: int) -> bool:
        nr, nc = r + _DR[d], c + _DC[d]
        if not self._ok(nr, nc):
            return False
        return not (_DR[d] and _DC[d]) or (self._ok(r, nc) and self._ok(nr, c))

    def desired(self, target: str) -> int:
        """D_E towards ``target`` from the current pose (0..7), -1 if at the target."""
        ep = self._episode()
        sc = self.scene
        w = sc.w
        r, c, h = self.r, self.c, self.heading
        here = r * w + c
        if target == _V:
            vr, vc = divmod(ep.victim, w)
            if max(abs(vr - r), abs(vc - c)) == 1:
                d = _DIR_OF[(vr - r, vc - c)]
                return -1 if d == h else d
            dist = ep.to_v
        else:
            if here == ep.exit:
                return -1
            dist = ep.to_e
        cost = sc.cost_flat
        vals = [np.inf] * 8
        best_v, best_d = np.inf, -1
        for d in range(8):
            if not self._step_ok(r, c, d):
                continue
            n = (r + _DR[d]) * w + c + _DC[d]
            length = _SQRT2 if (_DR[d] and _DC[d]) else 1.0
            v = length * 0.5 * (cost[here] + cost[n]) + dist[n]
            vals[d] = v
            if v < best_v:
                best_v, best_d = v, d
        if best_d < 0 or best_v == np.inf:
            return -1
        if vals[h] <= best_v + sc.config.step_slack:
            return h
        return best_d

    def _locals(self) -> tuple[int, ...]:
        key = (self.r * self.scene.w + self.c, self.heading)
        loc = self._local.get(key)
        if loc is None:
            occupied = np.zeros(self.merged.shape, dtype=bool)
            loc = self._local[key] = local_cells(
                self.merged, occupied, self.r, self.c, self.heading
            )
        return loc

    def _front(self, back: bool = False) -> tuple[int, int]:
        d = (self.heading + 4) % 8 if back else self.heading
        return self.r + _DR[d], self.c + _DC[d]

    def _rel_v(self, dv: int) -> int:
        """D_E towards V relative to the heading: 0..7 a direction to move in, 8 + the
        direction to face when next to V (the target pose is next to V, facing it), 0 there."""
        if dv < 0:
            return 0
        rel = (dv - self.heading) % 8
        ep = self._episode()
        vr, vc = divmod(ep.victim, self.scene.w)
        return rel + 8 if max(abs(vr - self.r), abs(vc - self.c)) == 1 else rel

    def _step_unvisited(self, d: int) -> bool:
        if not self._step_ok(self.r, self.c, d):
            return False
        return not bool(self.visited[(self.r + _DR[d]) * self.scene.w + self.c + _DC[d]])

    def _observe(self) -> NGState:
        ep = self._episode()
        w = self.scene.w
        loc = self._locals()
        fr, fc = self._front()
        front_free = loc[0] in (FREE, CLIMB)
        here = self.r * w + self.c
        dv, de = self.desired(_V), self.desired(_E)
        vr, vc = divmod(ep.victim, w)
        return NGState(
            tagged=self.tagged,
            done=self.done,
            moves=self.moves,
            rel_v=self._rel_v(dv),
            rel_e=(de - self.heading) % 8 if de >= 0 else 0,
            front=loc[0],
            back_blocked=loc[4] in (BLOCKED, ROBOT),
            front_unvisited=front_free and not bool(self.visited[fr * w + fc]),
            v_step_unvisited=dv >= 0 and self._step_unvisited(dv),
            e_step_unvisited=de >= 0 and self._step_unvisited(de),
            bonus=self.entry_blocked and not bool(self.bonus_paid[here]),
            facing_v=(fr, fc) == (vr, vc),
            at_e=here == ep.exit,
            v_class=dist_class(ep.to_v[here], _PATH_BOUNDS),
            e_class=dist_class(ep.to_e[here], _PATH_BOUNDS),
        )

    # -- dynamics ---------------------------------------------------------------------------

    def step(self, action: int) -> tuple[float, NGState, bool, bool]:
        """Execute ``action``; returns (reward, next state, terminated, truncated)."""
        if self.ep is None or self.done:
            raise ValueError("step() before reset() or after the episode ended")
        rw = self.rw
        s = self.state
        self.steps += 1
        if action == TAG:
            if s.facing_v and not self.tagged:
                self.tagged = True
                r = rw.tag_victim
            else:
                r = rw.tag_false
        elif action == ESS:
            if s.at_e:
                self.done = True
                r = rw.exit_explored if self.tagged else rw.exit_premature
            else:
                r = rw.exit_premature
        elif action == WAIT:
            r = rw.wait
        elif action in (ROT_L, ROT_R, FWD, BWD):
            r = self._navigate(action)
        else:
            raise ValueError(f"action must be 0..{len(ACTIONS) - 1}, got {action!r}")
        self.state = self._observe()
        truncated = not self.done and self.steps >= self.scene.config.episode_cap
        return r, self.state, self.done, truncated

    def _navigate(self, action: int) -> float:
        """One NG primitive, rewarded by ``ng_outcome`` as the controller rewards it."""
        ep = self._episode()
        w = self.scene.w
        target = _E if self.tagged else _V
        d = self.desired(target)
        desired = d if d >= 0 else None
        h0 = self.heading
        here = self.r * w + self.c
        fr, fc = self._front()
        front_blocked = not self._ok(fr, fc)
        bonus_used = not self.state.bonus
        prim = _WORLD[action]
        if action in (ROT_L, ROT_R):
            self.heading = (h0 + (1 if action == ROT_L else -1)) % 8
            nr, nc = self._front()
            faced = self._ok(nr, nc) and not bool(self.visited[nr * w + nc])
            turn = heading_error(h0, d) - heading_error(self.heading, d) if d >= 0 else 0
            out = ng_outcome(
                prim,
                heading_after=self.heading,
                desired_direction=desired,
                collided=False,
                front_blocked_before=front_blocked,
                entered_unvisited=False,
                moved_in_desired_direction=False,
                faced_unvisited=faced,
                bonus_used=bonus_used,
                turn_progress_steps=turn,
                table=self.rw,
            )
            if out.bonus_paid:
                self.bonus_paid[here] = True
            return out.reward
        move_dir = h0 if action == FWD else (h0 + 4) % 8
        collided = not self._step_ok(self.r, self.c, move_dir)
        dist = ep.to_e if self.tagged else ep.to_v
        progress = 0.0
        entered_unvisited = False
        if not collided:
            tr, tc = self.r + _DR[move_dir], self.c + _DC[move_dir]
            there = tr * w + tc
            progress = dist[here] - dist[there]
            entered_unvisited = not bool(self.visited[there])
        out = ng_outcome(
            prim,
            heading_after=h0,
            desired_direction=desired,
            collided=collided,
            front_blocked_before=front_blocked,
            entered_unvisited=entered_unvisited,
            moved_in_desired_direction=desired is not None and move_dir == d,
            faced_unvisited=False,
            bonus_used=bonus_used,
            path_progress_cells=progress,
            table=self.rw,
        )
        if out.bonus_paid:
            self.bonus_paid[here] = True
        if not collided:
            self.r, self.c = tr, tc
            self.visited[there] = True
            self.moves += 1
        # An obstacle met on arrival (or bumped into) is what the avoidance bonuses reward
        # avoiding (the controller's ``entry_blocked``).
        nfr, nfc = self._front()
        self.entry_blocked = collided or not self._ok(nfr, nfc)
        return out.reward


_DIR_OF = {(_DR[d], _DC[d]): d for d in range(8)}


# ---------------------------------------------------------------------------- policies


def planner_action(s: NGState) -> int:
    """The reference policy: Tag next to V facing it (turning the short way to face it), ESS
    at E, else follow D_E exactly (forward if it is ahead, backward if behind, else rotate the
    short way towards the nearer of the two)."""
    if not s.tagged:
        if s.facing_v:
            return TAG
        if s.rel_v >= 8:  # next to V: face it the short way
            return ROT_L if 9 <= s.rel_v <= 12 else ROT_R
        rel = s.rel_v
    else:
        if s.at_e:
            return ESS
        rel = s.rel_e
    if rel == 0:
        return FWD
    if rel == 4:
        return BWD
    if rel in (1, 2, 5):  # 5: one left turn puts D_E behind
        return ROT_L
    return ROT_R


def _ng_abstraction(s: NGState, p: Any) -> tuple[int, ...]:
    return s.ng_key(p["t"])


def _ng_terminal(s: NGState, p: Any) -> bool:
    if s.done or ("step" in p and s.moves % 2 != p["step"]):
        return True
    if p["t"] == _V:
        return s.tagged or s.facing_v
    return s.at_e


def _nav_key(s: NGState) -> tuple[int, ...]:
    return s.current_key()


def build_maxq(one_cell: bool = True) -> Hierarchy:
    """Root -> {VI -> {NG(t=V), Tag}, Exit -> {NG(t=E), ESS}} (see the module docstring).

    Args:
        one_cell: NG navigates one cell towards its target per call, as the controller's NG
            does (parameter ``step``, the parity of the move count, lets the parent call it
            again at once: a subtask that has just ended is terminal in that state). ``False``:
            NG runs until the target is reached (Taxi's Navigate(t)).
    """
    prims = [Primitive(n, i, abstraction=_nav_key) for i, n in enumerate(ACTIONS[:5])]
    prims.append(Primitive("Tag", TAG, abstraction=lambda s: (int(s.facing_v), int(s.tagged))))
    prims.append(Primitive("ESS", ESS, abstraction=lambda s: (int(s.at_e), int(s.tagged))))
    steps: tuple[dict[str, int], ...] = ({"step": 0}, {"step": 1}) if one_cell else ({},)
    ng = Subtask(
        "NG",
        children=list(ACTIONS[:5]),
        terminal=_ng_terminal,
        abstraction=_ng_abstraction,
        params=("t", "step") if one_cell else ("t",),
    )
    vi = Subtask(
        "VI",
        children=[*(Call("NG", {"t": _V, **k}) for k in steps), "Tag"],
        terminal=lambda s, p: s.tagged or s.done,
        # One key for every child: a Tag that finds nothing leaves the robot where it was, so
        # what follows it is what follows NG's next step from here. Keyed by facing V and the
        # path class alone, a failed Tag's completion is a stale copy of an average that
        # drifts, and the greedy policy then tags the air forever where NG's next step earns
        # little (seen on 1 seed in 5 in a first version).
        abstraction=lambda s, p: (int(s.facing_v), s.v_class, *s.ng_key(_V)),
    )
    exit_ = Subtask(
        "Exit",
        children=[*(Call("NG", {"t": _E, **k}) for k in steps), "ESS"],
        # Leaving needs the victim tagged first: the order is part of the structure, as
        # Taxi's Put is terminal while the passenger is not in the taxi.
        terminal=lambda s, p: (not s.tagged) or s.done,
        abstraction=lambda s, p: (int(s.at_e), s.e_class, *s.ng_key(_E)),
    )
    root = Subtask(
        "Root",
        children=["VI", "Exit"],
        terminal=lambda s, p: s.done,
        abstraction=lambda s, p: int(s.tagged),
    )
    return Hierarchy("Root", [root, vi, exit_, ng, *prims])


def ng_nodes(h: Hierarchy) -> list[int]:
    """Node indices of every NG instance (every target, every step parity)."""
    return [n.index for n in h.nodes if n.template == "NG"]


def maxq_tables(h: Hierarchy) -> MaxQTables:
    """Tables in which every NG node (both targets, both parities) shares one set of
    completion tables.

    NG's key is relative to its target, so the parameters add nothing to it; the engine keeps
    tables per node (per bound parameter values), so the other nodes' lists are made the
    first's. No subtask here has a pseudo-reward, so C~ is C.
    """
    tables = MaxQTables(h)
    ng = ng_nodes(h)
    for i in ng[1:]:
        tables.C[i] = tables.C[ng[0]]
        tables.C_tilde[i] = tables.C_tilde[ng[0]]
    # The parity copies NG(step=0) / NG(step=1) of one target are one subtask: their parent
    # completes the same way after either, so its two completion tables are one too.
    for node in h.nodes:
        c = tables.C[node.index]
        if node.is_primitive or c is None:
            continue
        kids = [k for k, child in enumerate(node.children) if child in ng]
        for k in kids[1:]:
            c[k] = c[kids[0]]
    return tables


def ng_keys(agent: MaxQAgent) -> int:
    """Distinct NG completion keys learned (the shared table)."""
    h = agent.hierarchy
    keys: set[Any] = set()
    for d in agent.tables.C[ng_nodes(h)[0]] or []:
        keys.update(d)
    return len(keys)
