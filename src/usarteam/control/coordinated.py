"""Coordinated frontier assignment (Burgard, Moors, Stachniss, Schneider 2005), a peer baseline.

Burgard et al. ("Coordinated multi-robot exploration", IEEE Trans. Robotics 21(3), 2005) assign
frontier targets to the robots of a team one at a time, trading the cost of reaching a target
against its utility, and lower the utility of the targets near each assigned one, so that the
robots spread out instead of all driving to the same nearest frontier. Here, at every instant
at which some robot needs a target (it has none, reached it, or it is no longer a frontier or
no longer reachable), the whole team is re-assigned:

1. **Targets** ``T``: the team map's frontier cells that no robot has stood on (as the
   nearest-frontier explorer).
2. **Costs** ``V[i, t]``: the shortest-path cost from robot ``i`` to ``t`` over the known
   traversable cells (one Dijkstra per robot; entering a climbable cell costs
   ``TeamMap.config.climb_cost``), divided by the largest finite cost of the round so that
   costs lie in ``[0, 1]`` like utilities. Unreachable pairs are never chosen.
3. **Utilities** ``U[t] = 1`` for every target.
4. **Greedy assignment.** Repeat until every robot with a reachable target has one: choose
   the pair ``(i, t)``, ``i`` still unassigned, that maximises ``U[t] - beta * V[i, t]``;
   assign ``t`` to ``i``; lower the utility of every target ``t'`` by
   ``P(||t - t'||)`` with ``P(d) = 1 - d / r`` for ``d < r`` and 0 beyond (``r`` =
   ``utility_range_m``, the depth sensors' range: the chance that ``t'`` is seen from ``t``).
   Ties break on the lower robot index, then the lower flat cell index.
5. **Driving.** Each robot follows its shortest path to its target, one 8-neighbour step at a
   time (waits, STANDBY, when another robot stands on the next cell). A robot re-assigned
   the target it already had keeps its path; a path is re-planned when its next cell is no
   longer traversable on the map.

Costs come from one Dijkstra call over all robots (:func:`robot_distances`, the moves and
weights of :func:`usarteam.mapping.grid.distance_map`) per assignment round.

With one robot every utility is 1 and the rule picks the nearest frontier, as Yamauchi's,
but keeps it until it is reached or gone (the nearest-frontier explorer re-picks at every
instant). The
mission ends when no robot can reach a target. Victim search is the camera rule of the other
autonomous baselines (:class:`~usarteam.control.frontier.ConfidentVictimTagger`). It sees only
the :class:`~usarteam.control.base.TeamView`, never the ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra

from usarteam.control.base import Command, TeamView
from usarteam.control.frontier import (
    ConfidentVictimTagger,
    FrontierBaseline,
    direction_to,
    primitive_towards,
)
from usarteam.mapping.grid import NEIGHBOURS_8
from usarteam.perception.victims import VictimDetectorConfig
from usarteam.world.types import Primitive


@dataclass(frozen=True)
class CoordinatedConfig:
    """Settings of the coordinated (utility-based) frontier assignment."""

    beta: float = 1.0
    """Weight of the normalised travel cost against the utility (Burgard et al.'s beta)."""
    utility_range_m: float = 3.0
    """Range ``r`` of the utility reduction ``P(d) = 1 - d / r`` (the depth sensors' ~3 m)."""
    exclude_visited: bool = True
    """Drop frontier cells a robot has stood on (as the nearest-frontier explorer)."""
    yield_to_robots: bool = True
    """Wait (STANDBY) rather than drive into a cell another robot stands on."""
    identify_victims: bool = True
    """Look for victims with the camera and tag confident candidates."""
    detector: VictimDetectorConfig = field(default_factory=VictimDetectorConfig)
    """Skin detector; candidates at or above ``detector.high_confidence`` are tagged."""

    def __post_init__(self) -> None:
        if not self.beta >= 0.0:
            raise ValueError(f"beta must be >= 0, got {self.beta!r}")
        if not self.utility_range_m > 0.0:
            raise ValueError(f"utility_range_m must be > 0, got {self.utility_range_m!r}")


def assign_targets(
    cost: np.ndarray,
    target_rc: np.ndarray,
    beta: float,
    range_cells: float,
) -> np.ndarray:
    """Burgard et al.'s greedy assignment (steps 3-4 of the module doc).

    Args:
        cost: ``float [n, k]`` travel cost of robot ``i`` to target ``t`` (``inf`` =
            unreachable), already normalised.
        target_rc: ``float [k, 2]`` target ``(row, col)``.
        beta: Weight of the cost.
        range_cells: Range of the utility reduction, in cells.

    Returns:
        ``int64 [n]``: the target index of each robot, ``-1`` where none is reachable.
    """
    n, k = cost.shape
    out = np.full(n, -1, dtype=np.int64)
    if k == 0:
        return out
    util = np.ones(k)
    open_robots = np.isfinite(cost).any(axis=1)
    while open_robots.any():
        score = util[None, :] - beta * cost
        score[~open_robots] = -np.inf
        score[~np.isfinite(cost)] = -np.inf
        flat = int(np.argmax(score))  # first maximum: lowest robot, then lowest target
        i, t = divmod(flat, k)
        out[i] = t
        open_robots[i] = False
        d = np.hypot(*(target_rc - target_rc[t]).T)
        util -= np.where(d < range_cells, 1.0 - d / range_cells, 0.0)
    return out


_STEP_LEN = np.where((NEIGHBOURS_8[:, 0] != 0) & (NEIGHBOURS_8[:, 1] != 0), np.sqrt(2.0), 1.0)


def robot_distances(
    passable: np.ndarray, cost: np.ndarray, rows: np.ndarray, cols: np.ndarray
) -> np.ndarray:
    """Shortest-path cost from each robot to every cell, in one Dijkstra call.

    The moves and weights of :func:`usarteam.mapping.grid.distance_map`: 8-connected steps of
    length 1 or sqrt(2) cells weighted by the mean entry cost of the two cells, and no
    diagonal between two impassable cells (the world's corner rule).

    Args:
        passable: ``bool [H, W]`` cells a robot may drive through.
        cost: ``float [H, W]`` entry cost per cell.
        rows: ``int [n]`` robot rows.
        cols: ``int [n]`` robot cols.

    Returns:
        ``float64 [n, H, W]``; ``inf`` where unreachable or impassable.
    """
    h, w = passable.shape
    r, c = np.divmod(np.arange(h * w, dtype=np.int64), w)
    nr = r[:, None] + NEIGHBOURS_8[None, :, 0]
    nc = c[:, None] + NEIGHBOURS_8[None, :, 1]
    inside = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
    nrc, ncc = np.clip(nr, 0, h - 1), np.clip(nc, 0, w - 1)
    p = passable
    ok = inside & p[r, c][:, None] & p[nrc, ncc]
    diag = (NEIGHBOURS_8[:, 0] != 0) & (NEIGHBOURS_8[:, 1] != 0)
    corner = p[r[:, None], ncc] | p[nrc, c[:, None]]
    ok[:, diag] &= corner[:, diag]
    wt = _STEP_LEN[None, :] * 0.5 * (cost[r, c][:, None] + cost[nrc, ncc])
    src, slot = np.nonzero(ok)
    dst = nrc[src, slot] * w + ncc[src, slot]
    graph = csr_array((np.maximum(wt[src, slot], 1e-9), (src, dst)), shape=(h * w, h * w))
    start = np.asarray(rows, dtype=np.int64) * w + np.asarray(cols, dtype=np.int64)
    dist = np.atleast_2d(dijkstra(graph, directed=True, indices=start))
    dist[:, ~p.ravel()] = np.inf
    return dist.reshape(len(start), h, w)


def trace_path(
    dist: np.ndarray, passable: np.ndarray, start: tuple[int, int], target: tuple[int, int]
) -> list[tuple[int, int]]:
    """The cells from ``start`` (exclusive) to ``target`` (inclusive) along a shortest path,
    found by descending ``dist`` (the robot's :func:`robot_distances` map) from the target;
    ``[]`` if the target is unreachable. Diagonals follow the corner rule on ``passable``."""
    h, w = dist.shape
    if not np.isfinite(dist[target]):
        return []
    d = dist.tolist()
    pas = passable.tolist()
    path = [target]
    r, c = target
    while (r, c) != start:
        best, best_rc = d[r][c], None
        for dr, dc in NEIGHBOURS_8.tolist():
            rr, cc = r + dr, c + dc
            if not (0 <= rr < h and 0 <= cc < w) or d[rr][cc] >= best:
                continue
            if dr and dc and not (pas[r][cc] or pas[rr][c]):
                continue
            best, best_rc = d[rr][cc], (rr, cc)
        if best_rc is None:
            return []
        r, c = best_rc
        path.append(best_rc)
    path.pop()  # the robot's own cell
    path.reverse()
    return path


class CoordinatedExplorer(FrontierBaseline):
    """Utility-based coordinated frontier exploration for a team sharing one map.

    Args:
        config: Explorer settings.
    """

    name = "coordinated"

    def __init__(self, config: CoordinatedConfig = CoordinatedConfig()) -> None:
        self.config = config

    def reset(self, view: TeamView, rng: np.random.Generator) -> None:
        n = view.n_robots
        self._tagger = ConfidentVictimTagger(view, self.config.detector)
        self._target: list[tuple[int, int] | None] = [None] * n
        self._path: list[list[tuple[int, int]]] = [[] for _ in range(n)]
        self._checked_at = -1.0
        self._assigned_at = -1.0
        self._reachable = True
        self.assignments = 0
        """Assignment rounds run this mission."""

    @property
    def targets(self) -> list[tuple[int, int] | None]:
        """Each robot's current target cell."""
        return list(self._target)

    # ------------------------------------------------------------ planning
    # Step 1, the target cells, is ``FrontierBaseline.frontier_mask``.

    def _passable(self, view: TeamView) -> np.ndarray:
        passable = view.team_map.traversable()
        passable[view.rows, view.cols] = True
        return passable

    def _needs_target(self, robot: int, view: TeamView, frontier: np.ndarray) -> bool:
        t = self._target[robot]
        if t is None or not frontier[t]:
            return True
        here = (int(view.rows[robot]), int(view.cols[robot]))
        return here == t or not self._path[robot]

    def _assign(self, view: TeamView, frontier: np.ndarray) -> None:
        """Steps 2-4 for the whole team."""
        tm = view.team_map
        passable = self._passable(view)
        tr, tc = np.nonzero(frontier & passable)
        n = view.n_robots
        dists = robot_distances(passable, tm.path_cost(), view.rows, view.cols)
        cost = dists[:, tr, tc]
        finite = np.isfinite(cost)
        if finite.any():
            top = float(cost[finite].max())
            if top > 0:
                cost = cost / top
        range_cells = self.config.utility_range_m / view.cell_size_m
        rc = np.stack([tr, tc], axis=1).astype(np.float64)
        chosen = assign_targets(cost, rc, self.config.beta, range_cells)
        self.assignments += 1
        for i in range(n):
            t = int(chosen[i])
            if t < 0:
                self._target[i] = None
                self._path[i] = []
                continue
            target = (int(tr[t]), int(tc[t]))
            if target == self._target[i] and self._path[i]:
                continue  # same target, path still valid
            self._target[i] = target
            here = (int(view.rows[i]), int(view.cols[i]))
            self._path[i] = trace_path(dists[i], passable, here, target)

    # ------------------------------------------------------------ decisions

    def act(self, robot: int, view: TeamView) -> Command:
        tag = self._tagger.next_tag(robot)
        if tag is not None:
            return tag
        frontier = self.frontier_mask(view)
        here = (int(view.rows[robot]), int(view.cols[robot]))
        path = self._path[robot]
        if path and path[0] == here:
            path.pop(0)
        if path and (
            max(abs(path[0][0] - here[0]), abs(path[0][1] - here[1])) != 1
            or not view.team_map.traversable()[path[0]]
        ):
            path.clear()  # off the path, or the map changed under it: re-plan
        if self._needs_target(robot, view, frontier) and self._assigned_at != view.time_s:
            self._assign(view, frontier)
            self._assigned_at = view.time_s
            path = self._path[robot]
        if not path:
            return Command(Primitive.STANDBY)
        nr, nc = path[0]
        if self.config.yield_to_robots:
            others = (view.rows == nr) & (view.cols == nc)
            others[robot] = False
            if others.any():
                return Command(Primitive.STANDBY)
        prim = primitive_towards(int(view.headings[robot]), direction_to(*here, nr, nc))
        return Command(prim)

    def reachable_frontier(self, view: TeamView) -> bool:
        """Whether any robot can still reach a target (one multi-source Dijkstra)."""
        if self._checked_at != view.time_s:
            passable = self._passable(view)
            dist = view.team_map.distance_map(self.frontier_mask(view), passable=passable)
            self._reachable = bool(np.isfinite(dist[view.rows, view.cols]).any())
            self._checked_at = view.time_s
        return self._reachable

    def finished(self, view: TeamView) -> bool:
        if self._tagger.pending():
            return False
        return not self.reachable_frontier(view)
