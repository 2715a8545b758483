"""Features of the USAR hierarchy: what the hierarchy's choices are made *from*.

Heuristics compute features here (frontiers, their clusters, shortest paths, the desired
direction, the cells around a robot). Which choices the MAXQ tables make and which the shields
of :class:`usarteam.control.hierarchy.HierarchyConfig` make is documented in
``docs/control.md`` (measured by ``benchmarks/learning.py``).

Cost. One :class:`TeamFeatures` serves the whole team and recomputes its grids at most once
per clock instant, lazily (only what some robot asks for). The expensive part, shortest paths,
is one graph per instant (built from pre-sorted edge arrays, no sorting) and one Dijkstra from
a robot only when that robot picks a new target or sub-scene; in between, NG follows the
stored path and only checks that it is still free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra

from usarteam.mapping import TeamMap
from usarteam.mapping.graph import GridGraph
from usarteam.mapping.grid import frontiers as frontier_mask
from usarteam.scene.cells import HEADING_DELTAS, CellClass
from usarteam.world.types import CameraFrame

__all__ = [
    "BLOCKED",
    "CLIMB",
    "FREE",
    "ROBOT",
    "UNKNOWN",
    "CameraCoverage",
    "FeatureConfig",
    "TeamFeatures",
    "dist_class",
    "local_cells",
]

FREE, CLIMB, BLOCKED, UNKNOWN, ROBOT = 0, 1, 2, 3, 4
"""Local cell classes of NG's state (``C_l`` of the paper): open floor, climbable rubble,
blocked (non-climbable, victim, off the grid), not yet observed, another robot there."""

_CLASS_TO_LOCAL = np.array([UNKNOWN, FREE, CLIMB, BLOCKED, BLOCKED], dtype=np.int8)
_SQRT2 = float(np.sqrt(2.0))
_DIR_OF_DELTA = {(int(dr), int(dc)): h for h, (dr, dc) in enumerate(HEADING_DELTAS)}
_DELTAS = [(int(dr), int(dc)) for dr, dc in HEADING_DELTAS]
_LOCAL_OF_CLASS = [int(v) for v in _CLASS_TO_LOCAL]


@dataclass(frozen=True)
class FeatureConfig:
    """Feature extraction settings."""

    climb_cost: float = 2.0
    """Path cost of entering a climbable cell (the world drives it at half speed)."""
    robot_cost: float = 8.0
    """Path cost of entering a cell another robot stands on: paths go round robots where
    they can, and through (waiting) where they must."""
    min_cluster_cells: int = 1
    """Frontier clusters smaller than this are ignored."""
    step_slack: float = 0.3
    """D_E may be any first step whose path is at most this much (cells) longer than the
    shortest: ties and near-ties go to straight ahead, then to the previous D_E."""
    strict_corners: bool = False
    """Diagonal steps need both cells beside them traversable. ``False``: one is enough,
    which is the world's own rule (no cutting the corner between two obstacles); the stricter
    rule made paths in cluttered rooms zigzag along the axes."""
    hall_region: bool = True
    """The start hall is searched as a sub-scene of its own (its corridor frontiers lead to
    the far sub-scenes); else each hall cell is searched with the nearest sub-scene."""


def dist_class(d: float, bounds: tuple[float, ...]) -> int:
    """Index of the first bound ``d`` does not exceed (``len(bounds)`` if beyond all)."""
    for k, b in enumerate(bounds):
        if d <= b:
            return k
    return len(bounds)


def local_cells(
    merged: np.ndarray, occupied: np.ndarray, row: int, col: int, heading: int
) -> tuple[int, ...]:
    """Local classes of the 8 cells around ``(row, col)``, relative to ``heading``.

    Returns:
        8 classes (FREE, CLIMB, BLOCKED, UNKNOWN): front, front-left, left, back-left, back,
        back-right, right, front-right (counter-clockwise from the front).
    """
    h, w = merged.shape
    row, col = int(row), int(col)
    heading = int(heading)
    if 0 < row < h - 1 and 0 < col < w - 1:
        # Inside the border: the 3 x 3 window as Python lists (no numpy scalar per cell).
        cls = merged[row - 1 : row + 2, col - 1 : col + 2].tolist()
        occ = occupied[row - 1 : row + 2, col - 1 : col + 2].tolist()
        out = []
        for k in range(8):
            dr, dc = _DELTAS[(heading + k) % 8]
            if occ[1 + dr][1 + dc]:
                out.append(ROBOT)
            else:
                out.append(_LOCAL_OF_CLASS[cls[1 + dr][1 + dc]])
        return tuple(out)
    out = []
    for k in range(8):
        dr, dc = HEADING_DELTAS[(heading + k) % 8]
        r, c = row + int(dr), col + int(dc)
        if not (0 <= r < h and 0 <= c < w):
            out.append(BLOCKED)
        elif occupied[r, c]:
            out.append(ROBOT)
        else:
            out.append(int(_CLASS_TO_LOCAL[merged[r, c]]))
    return tuple(out)


def _region_clusters(
    mask: np.ndarray, region: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """8-connected clusters of ``mask`` cells, split by ``region``: ``(labels, sizes,
    region)`` as labelling ``mask & (region == g)`` for each ``g`` in ascending order and
    numbering on (``labels`` ``int64``, 0 = none).

    One ``ndimage.label`` call: the bounding boxes of the regions' cells are stacked in
    ascending region order on one canvas, a blank row between two, so the raster order of the
    canvas is the regions' order and, within one, the grid's; the labels come out as the
    per-region labels plus the clusters of the regions before.
    """
    labels = np.zeros(mask.shape, dtype=np.int64)
    cells = np.flatnonzero(mask)
    if cells.size == 0:
        return labels, np.zeros(0, np.int64), np.zeros(0, np.int64)
    cell_reg = region.reshape(-1).take(cells)
    rows, cols = np.divmod(cells, mask.shape[1])
    if int(cell_reg.min()) >= -1:
        # Regions are small ints (-1: none): rank them by counting instead of sorting.
        shifted = cell_reg + 1
        present = np.bincount(shifted) > 0
        regs = np.flatnonzero(present) - 1
        g = (np.cumsum(present) - 1).take(shifted)
    else:
        regs, g = np.unique(cell_reg, return_inverse=True)
    n_g = regs.size
    r0 = np.full(n_g, np.iinfo(np.int64).max)
    c0 = np.full(n_g, np.iinfo(np.int64).max)
    r1 = np.full(n_g, -1)
    c1 = np.full(n_g, -1)
    np.minimum.at(r0, g, rows)
    np.minimum.at(c0, g, cols)
    np.maximum.at(r1, g, rows)
    np.maximum.at(c1, g, cols)
    heights = r1 - r0 + 2  # the box and a blank row below it
    tops = np.cumsum(heights) - heights
    cr = rows - r0[g] + tops[g]
    cc = cols - c0[g]
    canvas = np.zeros((int(heights.sum()), int((c1 - c0).max()) + 1), dtype=bool)
    canvas[cr, cc] = True
    lab, n = ndimage.label(canvas, structure=np.ones((3, 3), bool))
    own = lab[cr, cc].astype(np.int64)
    labels.reshape(-1)[cells] = own
    sizes = np.bincount(own, minlength=n + 1)[1:]
    reg_of = np.empty(n, dtype=np.int64)
    reg_of[own - 1] = cell_reg
    return labels, sizes, reg_of


@dataclass(frozen=True)
class _Seen:
    """The inputs of an instant's caches, noted at their first use in the instant: the map
    (merged grid, visited cells, given-up cells), the robots' poses and the map's version."""

    merged: np.ndarray
    visited: np.ndarray
    dead: np.ndarray
    rows: bytes
    cols: bytes
    version: int


@dataclass(frozen=True)
class _Reuse:
    """The previous instant's pose-dependent grids, for a new instant on the same map: they
    hold again if the free space (and, for the frontier ones, the robots' components) is the
    same."""

    passable: np.ndarray | None
    comp: np.ndarray
    robot_comps: np.ndarray | None
    reach: np.ndarray | None
    reach_of: dict[int, np.ndarray]
    region_frontiers: np.ndarray | None
    clusters: tuple[np.ndarray, np.ndarray, np.ndarray] | None


_MAP_GRIDS = ("_cost_terrain", "_frontier", "_ftarget")
"""Instant caches that depend on the map alone."""
_POSE_GRIDS = (
    "_passable",
    "_occupied",
    "_cost",
    "_comp",
    "_robot_comps",
    "_reach",
    "_reach_of",
    "_region_frontiers",
    "_csr",
    "_dist_cache",
    "_to_cache",
    "_clusters",
)
"""Instant caches that depend on the robots' poses too."""
_INSTANT_GRIDS = frozenset(_MAP_GRIDS + _POSE_GRIDS)


class TeamFeatures:
    """Per-instant grids and shortest paths shared by the whole team.

    Call :meth:`refresh` with the team view before use; everything is recomputed lazily at
    most once per clock instant (or after :meth:`invalidate`).

    Args:
        team_map: The team's map (merged grid, visited cells, regions).
        config: Feature settings.
    """

    def __init__(self, team_map: TeamMap, config: FeatureConfig = FeatureConfig()) -> None:
        self.tm = team_map
        self.config = config
        self.shape = team_map.shape
        h, w = self.shape
        self.region = np.asarray(team_map.region, dtype=np.int64)
        self.n_regions = int(team_map.n_regions)
        self._region_flat = self.region.ravel()
        self._graph = GridGraph(h, w)
        self.dead = np.zeros((h, w), dtype=bool)
        """Frontier cells given up on (a robot failed to reach or observe them)."""
        self._stamp: float | None = None
        self.rows = np.zeros(0, dtype=np.int64)
        self.cols = np.zeros(0, dtype=np.int64)
        self._clear()
        self._seen: _Seen | None = None
        self._held: tuple[_Seen, dict[str, object]] | None = None
        self._mixed = False
        self._drop_held()
        # Region of the unknown cells next to each cell, via a "which region is around" map:
        # a hall frontier next to a sub-scene's unknown doorway belongs to that sub-scene.
        self._region_pad = np.pad(self.region, 1, constant_values=-1)
        # The start hall (the last region) is no sub-scene of its own: each hall cell is
        # searched with the nearest sub-scene (the stretch of hall in front of its doorways).
        self.hall = self.n_regions - 1
        sub = (self.region >= 0) & (self.region != self.hall)
        self.search_region = self.region.copy()
        if not config.hall_region and sub.any() and (self.region == self.hall).any():
            _, (ir, ic) = ndimage.distance_transform_edt(~sub, return_indices=True)
            hall = self.region == self.hall
            self.search_region[hall] = self.region[ir[hall], ic[hall]]
        self._search_pad = np.pad(self.search_region, 1, constant_values=-1)

    # -- instant bookkeeping ----------------------------------------------------------------

    def _clear(self) -> None:
        self._clear_poses()
        self._cost_terrain: np.ndarray | None = None
        self._frontier: np.ndarray | None = None
        self._ftarget: np.ndarray | None = None

    def _clear_poses(self) -> None:
        """Drop what depends on the robots' poses (kept: what the map alone gives)."""
        self._passable: np.ndarray | None = None
        self._occupied: np.ndarray | None = None
        self._cost: np.ndarray | None = None
        self._comp: np.ndarray | None = None
        self._robot_comps: np.ndarray | None = None
        self._reach: np.ndarray | None = None
        self._reach_of: dict[int, np.ndarray] = {}
        self._region_frontiers: np.ndarray | None = None
        self._csr: csr_array | None = None
        self._dist_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._to_cache: dict[int, tuple[float, np.ndarray]] = {}
        self._clusters: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._reuse: _Reuse | None = None

    def refresh(self, rows: np.ndarray, cols: np.ndarray, time_s: float) -> None:
        """Start a new instant if the clock moved (robot poses from the INS).

        What the new instant's inputs leave unchanged is taken over rather than recomputed:
        about half the instants of a mission change no cell of the map (the robots that moved
        saw nothing new), so the frontier grids hold; with the poses unchanged too,
        everything does (shortest paths included); with the free space unchanged, its
        components and what follows from them. The check is made when the instant's grids
        are first used, against the inputs the previous instant's grids were computed from;
        an instant whose inputs changed while it lasted (the world advanced to the same
        time) hands nothing over. Everything taken over is what a recomputation would give.
        """
        if self._stamp != time_s:
            held = None
            if self._seen is not None and not self._mixed:
                held = (self._seen, self._grids())
            self._stamp = time_s
            self.rows = np.asarray(rows, dtype=np.int64)
            self.cols = np.asarray(cols, dtype=np.int64)
            self._clear()
            self._drop_held()
            self._held = held
            self._seen = None
            self._mixed = False
        elif self._seen is not None and not self._mixed:
            seen = self._seen
            if (
                self.tm.version != seen.version
                or self.rows.tobytes() != seen.rows
                or self.cols.tobytes() != seen.cols
            ):
                # The world advanced to this same time: from now on everything is computed
                # afresh (as it would be), nothing more is taken over.
                self._mixed = True
                self._drop_held()

    def _drop_held(self) -> None:
        self._held_grids: dict[str, object] | None = None
        self._take_map = False
        self._take_poses = False
        self._reuse = None

    def _take(self, name: str) -> bool:
        """Take over the previous instant's ``name`` grid if its inputs are this instant's."""
        grids = self._held_grids
        if grids is None or not (self._take_poses or (self._take_map and name in _MAP_GRIDS)):
            return False
        value = grids[name]
        if value is None:
            return False
        setattr(self, name, value)
        return True

    def _held_entry(self, name: str, key: int) -> Any:
        """An entry of the previous instant's ``name`` dict (paths), if the poses are the same."""
        grids = self._held_grids
        if grids is None or not self._take_poses:
            return None
        return grids[name].get(key)  # type: ignore[attr-defined]

    def _grids(self) -> dict[str, object]:
        return {k: v for k, v in vars(self).items() if k in _INSTANT_GRIDS}

    def _begin(self) -> None:
        """First use of the instant's grids: take over the previous instant's where their
        inputs are the same, and note the inputs."""
        tm = self.tm
        held, self._held = self._held, None
        self._drop_held()
        merged, visited = tm.merged, tm.visited_any
        rows_b, cols_b = self.rows.tobytes(), self.cols.tobytes()
        if held is not None:
            seen, grids = held
            if (
                np.array_equal(seen.merged, merged)
                and np.array_equal(seen.visited, visited)
                and np.array_equal(seen.dead, self.dead)
            ):
                # Taken over one by one when first asked for (see _take): until then the
                # world may still change within this instant.
                self._held_grids = grids
                self._take_map = True
                if rows_b == seen.rows and cols_b == seen.cols:
                    self._take_poses = True
                elif grids["_comp"] is not None:
                    self._reuse = _Reuse(
                        grids["_passable"],  # type: ignore[arg-type]
                        grids["_comp"],  # type: ignore[arg-type]
                        grids["_robot_comps"],  # type: ignore[arg-type]
                        grids["_reach"],  # type: ignore[arg-type]
                        grids["_reach_of"],  # type: ignore[arg-type]
                        grids["_region_frontiers"],  # type: ignore[arg-type]
                        grids["_clusters"],  # type: ignore[arg-type]
                    )
                self._seen = _Seen(seen.merged, seen.visited, seen.dead, rows_b, cols_b, tm.version)
                return
        self._seen = _Seen(
            merged.copy(), visited.copy(), self.dead.copy(), rows_b, cols_b, tm.version
        )

    def invalidate(self) -> None:
        """Drop this instant's caches (the map or the dead mask changed within the instant:
        every change of either within an instant must be followed by this)."""
        self._clear()
        self._drop_held()
        self._seen = None
        self._held = None
        self._mixed = False

    # -- grids ------------------------------------------------------------------------------

    @property
    def merged(self) -> np.ndarray:
        return self.tm.merged

    @property
    def occupied(self) -> np.ndarray:
        """``bool [H, W]`` cells a robot stands on."""
        if self._seen is None:
            self._begin()
        if self._occupied is None and not self._take("_occupied"):
            occ = np.zeros(self.shape, dtype=bool)
            occ[self.rows, self.cols] = True
            self._occupied = occ
        return self._occupied

    @property
    def passable(self) -> np.ndarray:
        """Known traversable cells plus the robots' own cells (the planner's free space)."""
        if self._seen is None:
            self._begin()
        if self._passable is None and not self._take("_passable"):
            m = self.tm.merged
            p = (m == CellClass.OPEN) | (m == CellClass.CLIMBABLE)
            p[self.rows, self.cols] = True
            self._passable = p
        return self._passable

    @property
    def cost(self) -> np.ndarray:
        if self._seen is None:
            self._begin()
        if self._cost is None and not self._take("_cost"):
            c = np.ones(self.shape)
            c[self.tm.merged == CellClass.CLIMBABLE] = self.config.climb_cost
            c[self.rows, self.cols] += self.config.robot_cost
            self._cost = c
        return self._cost

    @property
    def cost_terrain(self) -> np.ndarray:
        """Entry cost per cell from the terrain alone (1 open, ``climb_cost`` climbable)."""
        if self._seen is None:
            self._begin()
        if self._cost_terrain is None and not self._take("_cost_terrain"):
            c = np.ones(self.shape)
            c[self.tm.merged == CellClass.CLIMBABLE] = self.config.climb_cost
            self._cost_terrain = c
        return self._cost_terrain

    @property
    def frontier(self) -> np.ndarray:
        """Live frontier cells: traversable, next to unknown, never stood on, not given up."""
        if self._seen is None:
            self._begin()
        if self._frontier is None and not self._take("_frontier"):
            f = frontier_mask(self.tm.merged)
            f &= ~self.tm.visited_any
            f &= ~self.dead
            self._frontier = f
        return self._frontier

    @property
    def frontier_region(self) -> np.ndarray:
        """``int64 [H, W]`` sub-scene a frontier cell explores (``-1`` off the frontier).

        A frontier cell inside a sub-scene belongs to it, a hall cell to the nearest
        sub-scene; a cell bordering unknown cells of another sub-scene belongs to that one
        (e.g. a hall cell in front of an unseen doorway).
        """
        if self._seen is None:
            self._begin()
        if self._ftarget is None and not self._take("_ftarget"):
            f = self.frontier
            out = np.full(self.shape, -1, dtype=np.int64)
            out[f] = self.search_region[f]
            rr, cc = np.nonzero(f)
            if rr.size:
                unknown = np.pad(self.tm.merged == CellClass.UNKNOWN, 1, constant_values=False)
                own = self.search_region[rr, cc]
                for dr, dc in HEADING_DELTAS:
                    nr, nc = rr + 1 + int(dr), cc + 1 + int(dc)
                    reg = self._search_pad[nr, nc]
                    take = unknown[nr, nc] & (reg >= 0) & (reg != own)
                    out[rr[take], cc[take]] = reg[take]
            self._ftarget = out
        return self._ftarget

    @property
    def components(self) -> np.ndarray:
        """``int32 [H, W]`` 4-connected components of the free space (0 = not free).

        4-connectivity equals the planner's 8-connectivity without corner cutting (a
        diagonal allowed past one free side cell joins cells already 4-connected through it).
        """
        if self._seen is None:
            self._begin()
        if self._comp is None and not self._take("_comp"):
            reuse = self._reuse
            if reuse is not None and np.array_equal(reuse.passable, self.passable):
                self._comp = reuse.comp
            else:
                self._reuse = None  # nothing derived from the old components holds
                self._comp = ndimage.label(self.passable)[0]
        return self._comp

    @property
    def reachable_frontier(self) -> np.ndarray:
        """Live frontier cells in a free-space component holding a robot."""
        if self._seen is None:
            self._begin()
        if self._reach is None and not (self._take("_reach") and self._take("_robot_comps")):
            comp = self.components
            robot_comps = np.unique(comp[self.rows, self.cols])
            robot_comps = robot_comps[robot_comps > 0]
            self._robot_comps = robot_comps
            reuse = self._reuse
            if (
                reuse is not None
                and reuse.reach is not None
                and np.array_equal(reuse.robot_comps, robot_comps)
            ):
                self._reach = reuse.reach
            else:
                self._reach = self.frontier & np.isin(comp, robot_comps)
        return self._reach

    @property
    def region_frontier_counts(self) -> np.ndarray:
        """``int64 [n_regions]`` reachable live frontier cells exploring each region."""
        if self._seen is None:
            self._begin()
        if self._region_frontiers is None and not self._take("_region_frontiers"):
            reach = self.reachable_frontier
            reuse = self._reuse
            if reuse is not None and reuse.reach is reach and reuse.region_frontiers is not None:
                self._region_frontiers = reuse.region_frontiers
            else:
                fr = self.frontier_region[reach]
                self._region_frontiers = np.bincount(fr[fr >= 0], minlength=self.n_regions)
        return self._region_frontiers

    def reachable_for(self, robot: int) -> np.ndarray:
        """Live frontier cells in the robot's own free-space component (shared by the robots
        of a component for the instant: do not modify)."""
        if self._seen is None:
            self._begin()
        comp = self.components
        k = int(comp[self.rows[robot], self.cols[robot]])
        if k <= 0:
            return np.zeros(self.shape, dtype=bool)
        hit = self._reach_of.get(k)
        if hit is None:
            hit = self._held_entry("_reach_of", k)
        if hit is None:
            reuse = self._reuse
            hit = reuse.reach_of.get(k) if reuse is not None else None
            if hit is None:
                hit = self.frontier & (comp == k)
            self._reach_of[k] = hit
        return hit

    # -- clusters ---------------------------------------------------------------------------

    @property
    def clusters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(labels, sizes, region)`` of 8-connected clusters of reachable live frontier
        cells, split by the region they explore; ``labels`` is ``int64 [H, W]`` (0 = none),
        ``sizes[k - 1]`` and ``region[k - 1]`` describe cluster ``k``."""
        if self._seen is None:
            self._begin()
        if self._clusters is None and not self._take("_clusters"):
            fr = self.reachable_frontier
            reuse = self._reuse
            if reuse is not None and reuse.reach is fr and reuse.clusters is not None:
                self._clusters = reuse.clusters
                return self._clusters
            self._clusters = _region_clusters(fr, self.frontier_region)
        return self._clusters

    # -- shortest paths ---------------------------------------------------------------------

    def graph(self) -> csr_array:
        if self._seen is None:
            self._begin()
        if self._csr is None and not self._take("_csr"):
            self._csr = self._graph.build(self.passable, self.cost, self.config.strict_corners)
        return self._csr

    def dist_from(self, row: int, col: int) -> tuple[np.ndarray, np.ndarray]:
        """Path cost from ``(row, col)`` to every cell (flat, ``inf`` if unreachable) and the
        Dijkstra predecessors (flat); cached for the instant."""
        if self._seen is None:
            self._begin()
        src = int(row) * self.shape[1] + int(col)
        hit = self._dist_cache.get(src)
        if hit is None:
            hit = self._held_entry("_dist_cache", src)
        if hit is None:
            d, pred = dijkstra(self.graph(), directed=True, indices=src, return_predecessors=True)
            hit = (d, pred)
            self._dist_cache[src] = hit
        return hit

    def dist_to(self, target: int, within: float | None = None) -> np.ndarray:
        """Path cost from every cell to flat cell ``target`` (the graph is symmetric);
        cached for the instant.

        Args:
            target: Flat target cell.
            within: Only costs up to this are needed: beyond it the result may hold ``inf``
                (Dijkstra stops early, which is most of its cost for near targets). ``None``:
                all of them.
        """
        if self._seen is None:
            self._begin()
        limit = np.inf if within is None else float(within)
        hit = self._to_cache.get(int(target))
        if hit is None:
            held = self._held_entry("_to_cache", int(target))
            if held is not None and held[0] >= limit:
                # The same graph: a search stopped at ``limit`` finds exactly the costs up to
                # it (each is the least over neighbours of lower cost), the rest stays inf.
                d = held[1]
                hit = (limit, np.where(d <= limit, d, np.inf) if held[0] > limit else d)
                self._to_cache[int(target)] = hit
        if hit is None or hit[0] < limit:
            d = dijkstra(self.graph(), directed=True, indices=int(target), limit=limit)
            hit = (limit, d)
            self._to_cache[int(target)] = hit
        return hit[1]

    def best_step(self, here: int, to_target: np.ndarray, heading: int, previous: int) -> int:
        """Direction (0..7) of the first step from flat cell ``here`` towards the target of
        ``to_target`` (see :meth:`dist_to`), or -1 if no neighbour leads there.

        Steps within ``step_slack`` of the best are equally good; among them straight ahead
        wins, then ``previous``, then the best.
        """
        h, w = self.shape
        r, c = divmod(int(here), w)
        if 0 < r < h - 1 and 0 < c < w - 1:
            return self._best_step_inside(r, c, to_target, heading, previous)
        p = self.passable
        cost = self.cost
        best_v, best_d = np.inf, -1
        vals = [np.inf] * 8
        for d in range(8):
            dr, dc = int(HEADING_DELTAS[d, 0]), int(HEADING_DELTAS[d, 1])
            nr, nc = r + dr, c + dc
            if not (0 <= nr < h and 0 <= nc < w) or not p[nr, nc]:
                continue
            if dr and dc:
                sides = (p[r, nc], p[nr, c])
                if not (all(sides) if self.config.strict_corners else any(sides)):
                    continue
            length = _SQRT2 if (dr and dc) else 1.0
            v = length * 0.5 * (cost[r, c] + cost[nr, nc]) + float(to_target[nr * w + nc])
            vals[d] = v
            if v < best_v:
                best_v, best_d = v, d
        return self._choose_step(vals, best_v, best_d, heading, previous)

    def _best_step_inside(
        self, r: int, c: int, to_target: np.ndarray, heading: int, previous: int
    ) -> int:
        """:meth:`best_step` for a cell off the grid's border, on its 3 x 3 windows as Python
        lists (the same float arithmetic)."""
        win = (slice(r - 1, r + 2), slice(c - 1, c + 2))
        p = self.passable[win].tolist()
        cost = self.cost[win].tolist()
        tt = to_target.reshape(self.shape)[win].tolist()
        strict = self.config.strict_corners
        here_cost = cost[1][1]
        best_v, best_d = math.inf, -1
        vals = [math.inf] * 8
        for d in range(8):
            dr, dc = _DELTAS[d]
            if not p[1 + dr][1 + dc]:
                continue
            if dr and dc:
                a, b = p[1][1 + dc], p[1 + dr][1]
                if not ((a and b) if strict else (a or b)):
                    continue
                length = _SQRT2
            else:
                length = 1.0
            v = length * 0.5 * (here_cost + cost[1 + dr][1 + dc]) + tt[1 + dr][1 + dc]
            vals[d] = v
            if v < best_v:
                best_v, best_d = v, d
        return self._choose_step(vals, best_v, best_d, heading, previous)

    def _choose_step(
        self, vals: list[float], best_v: float, best_d: int, heading: int, previous: int
    ) -> int:
        """The step among ``vals`` (path cost per direction): -1 if none leads to the target;
        else straight ahead, then ``previous``, if within ``step_slack`` of the best."""
        if best_d < 0 or not math.isfinite(best_v):
            return -1
        slack = self.config.step_slack
        for d in (int(heading) % 8, int(previous)):
            if 0 <= d < 8 and vals[d] <= best_v + slack:
                return d
        return best_d

    def path_to(self, pred: np.ndarray, target: int) -> np.ndarray:
        """Flat cells from the Dijkstra source to ``target`` (both included)."""
        out = [int(target)]
        p = int(pred[target])
        while p >= 0:
            out.append(p)
            p = int(pred[p])
        return np.asarray(out[::-1], dtype=np.int64)

    def step_direction(self, a: int, b: int) -> int:
        """Heading of the step between two 8-adjacent flat cells."""
        w = self.shape[1]
        return _DIR_OF_DELTA[(b // w - a // w, b % w - a % w)]


def camera_targets(merged: np.ndarray, passable: np.ndarray) -> np.ndarray:
    """Cells worth a camera look: known NON_CLIMBABLE cells 8-adjacent to a passable cell.

    A victim's body is an obstacle cell on the floor, visible only from the free space around
    it; see :class:`CameraCoverage`.
    """
    h, w = merged.shape
    free = np.pad(passable, 1, constant_values=False)
    near = np.zeros((h, w), dtype=bool)
    for dr, dc in HEADING_DELTAS:
        near |= free[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
    return (merged == CellClass.NON_CLIMBABLE) & near


class CameraCoverage:
    """Which cells the cameras have looked at, to render frames only when they can show
    something new (rendering is costly).

    *Interesting* cells are known non-climbable cells next to free space: a victim's body is an
    obstacle cell on the floor, visible only from the free space around it. A frame is worth
    rendering when the camera cone holds an interesting cell not yet covered.

    Args:
        shape: Grid shape.
        cell_size_m: Cell side.
        hfov_deg: Camera horizontal field of view.
        range_m: Distance up to which a look counts.
        attempts: Cone looks after which an interesting cell counts as covered even if too
            few pixels saw it (it is hidden from where the robots drive).
        min_pixels: Pixels that must see a cell (within ``range_m``) in one frame for that
            frame to count as a look at it.
        looks: Looks (frames, each with ``min_pixels``) after which a cell counts as covered:
            a partly buried victim may show its skin from one side only.
        by_side: The ``look_sides`` rule: looks and tries count per *side* of the cell (the
            quadrant, north / east / south / west, of the bearing from the cell to the
            camera), not per frame: a cell counts as covered once looked at from ``looks``
            different sides, or tried from ``attempts`` different sides (``attempts`` is then
            capped at 4). Frames from one side repeat the same view of a body whose skin
            may show on another side only, and tries from one side may all be blocked by
            the same rubble. ``False``: every frame counts (the original rule).
    """

    def __init__(
        self,
        shape: tuple[int, int],
        cell_size_m: float,
        hfov_deg: float = 65.0,
        range_m: float = 3.0,
        attempts: int = 4,
        min_pixels: int = 150,
        looks: int = 1,
        by_side: bool = False,
    ) -> None:
        self.shape = shape
        self.cell_size_m = cell_size_m
        self.range_m = range_m
        self.attempts = attempts
        self.min_pixels = min_pixels
        self.looks = looks
        self.by_side = by_side
        self.covered = np.zeros(shape, dtype=bool)
        self._looks = np.zeros(shape, dtype=np.int16)
        self._tries = np.zeros(shape, dtype=np.int16)
        self._look_sides = np.zeros(shape, dtype=np.uint8)
        """Per cell, bit ``k`` set: looked at from side ``k`` (``by_side`` only)."""
        self._try_sides = np.zeros(shape, dtype=np.uint8)
        """Per cell, bit ``k`` set: tried from side ``k`` (``by_side`` only)."""
        rad = int(np.ceil(range_m / cell_size_m))
        self._win_rad = rad
        d = np.arange(-rad, rad + 1, dtype=np.int64)
        self._win_near = np.hypot(d[:, None], d[None, :]) * cell_size_m <= range_m
        dr, dc = np.mgrid[-rad : rad + 1, -rad : rad + 1]
        dist = np.hypot(dr, dc)
        half = np.deg2rad(hfov_deg) / 2.0
        self._cones: list[tuple[np.ndarray, np.ndarray]] = []
        for h in range(8):
            ang = h * np.pi / 4.0
            # Heading h points to (d_row, d_col) = (-sin, cos) (north is row - 1).
            fx, fy = np.cos(ang), -np.sin(ang)
            cosang = (dc * fx + dr * fy) / np.maximum(dist, 1e-9)
            keep = (dist >= 1.0) & (dist <= rad) & (cosang >= np.cos(half))
            self._cones.append((dr[keep].astype(np.int64), dc[keep].astype(np.int64)))

    def cone(self, row: int, col: int, heading: int) -> tuple[np.ndarray, np.ndarray]:
        """Cells in the camera cone (inside the grid), as ``(rows, cols)``."""
        dr, dc = self._cones[int(heading) % 8]
        r = dr + int(row)
        c = dc + int(col)
        ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        return r[ok], c[ok]

    def worth_rendering(self, interesting: np.ndarray, row: int, col: int, heading: int) -> bool:
        """Whether the cone holds an interesting cell the cameras have not covered."""
        r, c = self.cone(row, col, heading)
        return bool((interesting[r, c] & ~self.covered[r, c]).any())

    def revisit(self, row: int, col: int) -> None:
        """A faint skin-coloured blob was seen at ``(row, col)``: look again from elsewhere
        (up to ``attempts`` times) before calling the cells around it covered."""
        self._tries[row, col] += 1
        if self._tries[row, col] < self.attempts:
            box = (slice(max(0, row - 1), row + 2), slice(max(0, col - 1), col + 2))
            self.covered[box] = False
            self._looks[box] = 0
            self._look_sides[box] = 0
            self._try_sides[box] = 0

    def record(
        self, interesting: np.ndarray, row: int, col: int, heading: int, points_m: np.ndarray
    ) -> None:
        """Mark what a rendered frame covered.

        Only the pixels on the window of cells within ``range_m`` of the robot are binned
        (onto that window): the rest cannot count.

        Args:
            interesting: The interesting-cell mask used for the decision.
            row: Robot row when the frame was rendered.
            col: Robot col.
            heading: Robot heading.
            points_m: ``float [..., 3]`` world points of the frame's pixels (``nan`` = none).
        """
        hits = self._window_hits(points_m[..., 0], points_m[..., 1], row, col, None)
        self._mark(interesting, row, col, heading, hits)

    def record_frame(
        self, interesting: np.ndarray, row: int, col: int, heading: int, frame: CameraFrame
    ) -> None:
        """:meth:`record` of a frame, counted on its painted samples when it has them.

        Every pixel shows one painted sample at that sample's world ``x, y``, so the pixels
        per cell are the samples' pixel counts summed per cell: the same counts (exact
        integers) from a few thousand samples, and the frame's per-pixel arrays are not
        needed.
        """
        painted = frame.painted
        if painted is None:
            self.record(interesting, row, col, heading, frame.points_m)
            return
        xy = painted.xy_m
        hits = self._window_hits(xy[:, 0], xy[:, 1], row, col, painted.pixels)
        self._mark(interesting, row, col, heading, hits)

    def _window_hits(
        self, x_m: np.ndarray, y_m: np.ndarray, row: int, col: int, weights: np.ndarray | None
    ) -> np.ndarray:
        """Pixels per cell of the window around ``(row, col)`` (flat, ``side * side``), from
        world ``x, y`` per pixel (or per sample, with its pixel count as ``weights``)."""
        rad = self._win_rad
        side = 2 * rad + 1
        # Cell of each pixel relative to the window's corner (truncation, as the cast of a
        # world coordinate to a cell); nan compares false and drops out with the bounds test.
        wc = np.trunc(x_m / self.cell_size_m)
        wr = np.trunc(y_m / self.cell_size_m)
        wc -= col - rad
        wr -= row - rad
        ok = (wc >= 0) & (wc < side) & (wr >= 0) & (wr < side)
        wr *= side
        wr += wc
        idx = wr[ok].astype(np.intp)
        if weights is None:
            return np.bincount(idx, minlength=side * side)
        return np.bincount(idx, weights=weights[ok], minlength=side * side)

    def _mark(
        self, interesting: np.ndarray, row: int, col: int, heading: int, hits: np.ndarray
    ) -> None:
        """Count the looks of the window's cells seen by enough pixels, then the tries."""
        rad = self._win_rad
        side = 2 * rad + 1
        # A cell counts as looked at once enough pixels saw it from close enough (a glimpse
        # of a corner is not a look at a partly covered victim).
        seen = (hits.reshape(side, side) >= self.min_pixels) & self._win_near
        if seen.any():
            rr, cc = np.nonzero(seen)
            rr += row - rad
            cc += col - rad
            inside = (rr >= 0) & (rr < self.shape[0]) & (cc >= 0) & (cc < self.shape[1])
            rr, cc = rr[inside], cc[inside]
            if self.by_side:
                self._look_sides[rr, cc] |= _side_bits(row - rr, col - cc)
                self.covered[rr, cc] |= _POPCOUNT4[self._look_sides[rr, cc]] >= self.looks
            else:
                self._looks[rr, cc] += 1
                self.covered[rr, cc] |= self._looks[rr, cc] >= self.looks
        r, c = self.cone(row, col, heading)
        look = interesting[r, c] & ~self.covered[r, c]
        if self.by_side:
            rl, cl = r[look], c[look]
            self._try_sides[rl, cl] |= _side_bits(row - rl, col - cl)
            self.covered[rl, cl] |= _POPCOUNT4[self._try_sides[rl, cl]] >= min(self.attempts, 4)
            return
        self._tries[r[look], c[look]] += 1
        self.covered[r, c] |= self._tries[r, c] >= self.attempts


_POPCOUNT4 = np.array([bin(k).count("1") for k in range(16)], dtype=np.int16)
"""Set bits of a 4-bit side mask."""


def _side_bits(d_row: np.ndarray, d_col: np.ndarray) -> np.ndarray:
    """Side bit (``uint8``: 1 north, 2 east, 4 south, 8 west) of the camera at ``(d_row,
    d_col)`` from a cell: the quadrant of that bearing (ties between two quadrants go to east
    or west; the cell under the camera counts as east)."""
    d_row = np.asarray(d_row)
    d_col = np.asarray(d_col)
    ew = np.abs(d_col) >= np.abs(d_row)
    bits = np.where(ew, np.where(d_col >= 0, 2, 8), np.where(d_row < 0, 1, 4))
    return bits.astype(np.uint8)
