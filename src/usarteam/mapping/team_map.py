"""The team's occupancy grids: per-robot maps, the merged map, visited and tagged cells.

Paper section 4.2: a 2D occupancy grid labels cells open, climbable, non-climbable and victim;
each robot maps what it senses and "the global map of the USAR scene can be viewed by
combining together all the individual sub-scene maps". Here every robot keeps its own class
grid (the latest class it observed per cell), and the team keeps one merged grid in which each
observation is a vote: the merged class of a cell is the class with the most votes, so that an
occasional misclassification (a far cell seen by few points) is outvoted by the many near
observations. The sub-scene map ``M_G,i`` is the region ``i`` of the merged grid, i.e. the
union of what the robots observed there (a robot's observations of a sub-scene count wherever
the robot stood, for instance through a doorway); the global map is the whole merged grid.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from usarteam.mapping.grid import distance_map, frontiers, traversable_mask
from usarteam.perception.terrain import TerrainObservation
from usarteam.scene.cells import HEADING_DELTAS, CellClass
from usarteam.world import jit
from usarteam.world.types import Primitive

__all__ = ["Tag", "TeamMap", "TeamMapConfig"]

_N_TERRAIN = 3  # OPEN, CLIMBABLE, NON_CLIMBABLE: the classes that receive votes
_UNKNOWN, _CLIMBABLE = int(CellClass.UNKNOWN), int(CellClass.CLIMBABLE)
_FORWARD, _BACKWARD = int(Primitive.FORWARD), int(Primitive.BACKWARD)
_DELTAS = np.ascontiguousarray(HEADING_DELTAS, dtype=np.int64)
_CAP_CHECK_EVERY = 256
"""Updates between two applications of ``TeamMapConfig.vote_cap`` (a vote adds at most a few
units per update, so the cap is far from overflow in between)."""
_OPEN_U8 = np.uint8(CellClass.OPEN)
_WEIGHTS: dict[tuple, np.ndarray] = {}


def _vote_weights(weights: tuple[int, int, int]) -> np.ndarray:
    """``int32 [3]``: ``TeamMapConfig.vote_weights`` checked and converted, kept per value
    (maps of one config share the array; nothing writes it)."""
    try:
        key: tuple | None = tuple(weights)
        out = _WEIGHTS.get(key)  # type: ignore[arg-type]
    except TypeError:  # not a flat sequence of numbers: checked below, not kept
        key, out = None, None
    if out is None:
        out = np.asarray(weights, dtype=np.int32)
        if out.shape != (_N_TERRAIN,) or int(out.min()) < 1:
            raise ValueError(
                f"vote_weights must be 3 positive ints (OPEN, CLIMBABLE, NON_CLIMBABLE), got "
                f"{weights!r}"
            )
        if key is not None and len(_WEIGHTS) < 64:
            _WEIGHTS[key] = out = out.copy()
    return out


def _umax(a: np.ndarray) -> int:
    """Largest value of an integer array, with negatives counting as huge."""
    if a.dtype == np.int32:
        return int(a.view(np.uint32).max())
    if a.dtype == np.int64:
        return int(a.view(np.uint64).max())
    lo = int(a.min())
    return 2**63 if lo < 0 else int(a.max())


def _grid_max(region: np.ndarray) -> int:
    """``int(region.max())`` (a region grid: checked once per map; a scene's ``int16``
    grid by :func:`_max_kernel`: numpy's reduction, cold after the scene generator and the
    world's kernels, costs a fresh sim about three times the compiled loop)."""
    if jit.enabled() and region.dtype == np.int16 and region.ndim == 2 and region.size:
        return int(_max_kernel(region))
    return int(region.max())


@jit.njit
def _max_kernel(a: np.ndarray) -> int:
    """The largest value of the non-empty 2-D array ``a``."""
    top = a[0, 0]
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if a[i, j] > top:
                top = a[i, j]
    return top


@jit.njit
def _update_kernel(
    robot_cls: np.ndarray,
    votes: np.ndarray,
    merged: np.ndarray,
    victim: np.ndarray,
    weights: np.ndarray,
    rob: np.ndarray,
    row: np.ndarray,
    col: np.ndarray,
    cls: np.ndarray,
    n_robots: int,
    h: int,
    w: int,
    cap: int,
    apply_cap: bool,
    overlay: bool,
) -> bool:
    """:meth:`TeamMap.update` in one pass (numba; the numpy path's operations in its order).
    Returns ``False``, changing nothing, when an entry is out of range."""
    m = rob.shape[0]
    hw = h * w
    for i in range(m):
        if not (
            0 <= rob[i] < n_robots and 0 <= row[i] < h and 0 <= col[i] < w and 1 <= cls[i] <= 3
        ):
            return False
    for i in range(m):
        cell = np.int64(row[i]) * w + col[i]
        robot_cls[np.int64(rob[i]) * hw + cell] = cls[i]
        k = np.int64(cls[i]) - 1
        votes[k * hw + cell] += weights[k]
    if apply_cap:
        for j in range(votes.shape[0]):
            if votes[j] > cap:
                votes[j] = cap
    for i in range(m):
        cell = np.int64(row[i]) * w + col[i]
        v_open = votes[cell]
        v_climb = votes[hw + cell]
        v_non = votes[2 * hw + cell]
        if v_non >= v_climb and v_non >= v_open:
            merged[cell] = 3
        elif v_climb >= v_open:
            merged[cell] = 2
        else:
            merged[cell] = 1
        if overlay and victim[cell]:
            merged[cell] = 4
    return True


@jit.njit(inline=True)
def _bump_kernel(
    robot_cls: np.ndarray,
    votes: np.ndarray,
    merged: np.ndarray,
    victim: np.ndarray,
    robots: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    n_robots: int,
    h: int,
    w: int,
    bump_votes: int,
    cap: int,
) -> int:
    """:meth:`TeamMap.mark_blocked` (numba; the numpy path's operations in its order): the
    number of bumps inside the grid, or ``-1``, changing nothing, when a robot index is out of
    range (the numpy path then raises or wraps as numpy indexing does)."""
    m = robots.shape[0]
    hw = h * w
    n_in = 0
    for i in range(m):
        if 0 <= rows[i] < h and 0 <= cols[i] < w:
            if not 0 <= robots[i] < n_robots:
                return -1
            n_in += 1
    if n_in == 0:
        return 0
    nc = 2 * hw
    for i in range(m):
        if 0 <= rows[i] < h and 0 <= cols[i] < w:
            cell = rows[i] * w + cols[i]
            robot_cls[robots[i] * hw + cell] = 3
            votes[nc + cell] += bump_votes
    for j in range(nc, nc + hw):
        if votes[j] > cap:
            votes[j] = cap
    for i in range(m):
        if 0 <= rows[i] < h and 0 <= cols[i] < w:
            cell = rows[i] * w + cols[i]
            v_open = votes[cell]
            v_climb = votes[hw + cell]
            v_non = votes[nc + cell]
            if v_non >= v_climb and v_non >= v_open:
                merged[cell] = 3
            elif v_climb >= v_open:
                merged[cell] = 2
            else:
                merged[cell] = 1
            if victim[cell]:
                merged[cell] = 4
    return n_in


@jit.njit
def _moves_kernel(
    visited: np.ndarray,
    visited_any: np.ndarray,
    robot_cls: np.ndarray,
    votes: np.ndarray,
    merged: np.ndarray,
    victim: np.ndarray,
    robots: np.ndarray,
    prims: np.ndarray,
    collided: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    headings: np.ndarray,
    env_now: np.ndarray,
    env_before: np.ndarray,
    deltas: np.ndarray,
    n_robots: int,
    h: int,
    w: int,
    bump_votes: int,
    cap: int,
) -> tuple[np.ndarray, int]:
    """:meth:`TeamMap.record_moves` (numba): the moved robots, and how many of the calls
    :meth:`TeamMap.mark_visited` and :meth:`TeamMap.mark_blocked` would have counted in
    ``version``; ``-1`` (changing nothing) when an index is out of range."""
    k = robots.shape[0]
    m = 0
    nb = 0
    for i in range(k):
        r = robots[i]
        if not (0 <= r < n_robots and 0 <= rows[r] < h and 0 <= cols[r] < w):
            return np.empty(0, np.int64), -1
        if (prims[i] == _FORWARD or prims[i] == _BACKWARD) and not collided[i]:
            m += 1
        if env_now[r] > env_before[r]:
            nb += 1
    moved = np.empty(m, np.int64)
    b_rob = np.empty(nb, np.int64)
    b_row = np.empty(nb, np.int64)
    b_col = np.empty(nb, np.int64)
    m = 0
    nb = 0
    for i in range(k):
        r = robots[i]
        if (prims[i] == _FORWARD or prims[i] == _BACKWARD) and not collided[i]:
            moved[m] = r
            m += 1
        if env_now[r] > env_before[r]:
            sign = 1 if prims[i] == _FORWARD else -1
            b_rob[nb] = r
            b_row[nb] = rows[r] + deltas[headings[r], 0] * sign
            b_col[nb] = cols[r] + deltas[headings[r], 1] * sign
            nb += 1
    calls = 0
    hw = h * w
    if m:
        calls += 1
        for i in range(m):
            cell = rows[moved[i]] * w + cols[moved[i]]
            visited[moved[i] * hw + cell] = True
            visited_any[cell] = True
            if merged[cell] == 0:
                merged[cell] = 1
    if nb:
        n_in = _bump_kernel(
            robot_cls, votes, merged, victim, b_rob, b_row, b_col, n_robots, h, w, bump_votes, cap
        )
        if n_in > 0:
            calls += 1
    return moved, calls


@dataclass(frozen=True)
class TeamMapConfig:
    """How observations are merged and how the map prices paths."""

    climb_cost: float = 2.0
    """Path cost of entering a climbable cell relative to an open one (the world drives
    climbable rubble at half speed)."""
    vote_weights: tuple[int, int, int] = (1, 1, 4)
    """Votes one observation casts for OPEN, CLIMBABLE and NON_CLIMBABLE. Obstacles weigh
    more: a small obstacle (a victim's body, a ledge over part of a cell) is visible only from
    some viewpoints, while wrongly seeing an obstacle is rare. Measured by
    ``benchmarks/perception.py`` on 8 generated scenes: merged agreement with the ground truth
    0.998 with weights (1, 1, 4), 0.993 with plain counts (``--vote-weights 1,1,1``)."""
    bump_votes: int = 64
    """NON_CLIMBABLE votes one bump (a collision with the environment) casts: more than many
    plane fits, since the robot felt the obstacle (see :meth:`TeamMap.mark_blocked`)."""
    vote_cap: int = 1_000_000
    """Votes per class and cell are capped here so counters never overflow ``int32``."""


@dataclass(frozen=True)
class Tag:
    """A victim tag on the map."""

    row: int
    col: int
    robot: int
    """Robot that tagged it (``-1`` for the operator)."""


class TeamMap:
    """Per-robot and merged occupancy grids of a robot team.

    Args:
        shape: ``(rows, cols)`` of the cell grid.
        n_robots: Team size.
        region: ``int [rows, cols]`` sub-scene index per cell (``Scene.region``); optional.
        n_regions: Number of regions (sub-scenes plus the start hall); default
            ``region.max() + 1``.
        config: Merging and path-cost settings.

    Raises:
        ValueError: On a bad shape, team size or region grid.

    Attributes:
        robot_cls: ``uint8 [n, H, W]``: latest class each robot observed (UNKNOWN if never).
        votes: ``int32 [3, H, W]``: observations per class (OPEN, CLIMBABLE, NON_CLIMBABLE).
        visited: ``bool [n, H, W]``: cells each robot has stood on.
        victim: ``bool [H, W]``: cells holding a confirmed (tagged) victim.
        candidate_conf: ``float32 [H, W]``: highest confidence of a victim candidate seen in
            the cell (0 = none).
        tagged: ``bool [H, W]``: tagged cells.
        tags: Tags in the order they were placed.
    """

    def __init__(
        self,
        shape: tuple[int, int],
        n_robots: int,
        region: np.ndarray | None = None,
        n_regions: int | None = None,
        config: TeamMapConfig = TeamMapConfig(),
    ) -> None:
        h, w = int(shape[0]), int(shape[1])
        if h <= 0 or w <= 0:
            raise ValueError(f"shape must be positive (rows, cols), got {shape}")
        if int(n_robots) < 1:
            raise ValueError(f"n_robots must be >= 1, got {n_robots}")
        self.shape = (h, w)
        self.n_robots = int(n_robots)
        self.config = config
        if region is None:
            region = np.zeros((h, w), dtype=np.int16)
        region = np.asarray(region)
        if region.shape != (h, w):
            raise ValueError(f"region shape {region.shape} does not match map shape {(h, w)}")
        self.region = region
        top = _grid_max(region)
        self.n_regions = top + 1 if n_regions is None else int(n_regions)
        if self.n_regions < 1 or top >= self.n_regions:
            raise ValueError(f"n_regions={n_regions} but the region grid holds index {top}")
        n = self.n_robots
        self.robot_cls = np.zeros((n, h, w), dtype=np.uint8)
        self.votes = np.zeros((_N_TERRAIN, h, w), dtype=np.int32)
        self.visited = np.zeros((n, h, w), dtype=bool)
        self.victim = np.zeros((h, w), dtype=bool)
        self.candidate_conf = np.zeros((h, w), dtype=np.float32)
        self.tagged = np.zeros((h, w), dtype=bool)
        self.tags: list[Tag] = []
        self._merged = np.zeros((h, w), dtype=np.uint8)
        self._visited_any = np.zeros((h, w), dtype=bool)
        self._hw = h * w
        # Flat views of the grids the kernels write (the grids are only ever written in place).
        self._flat_visit = (
            self.visited.reshape(-1),
            self._visited_any.reshape(-1),
            self._merged.reshape(-1),
        )
        self._flat_update = (
            self.robot_cls.reshape(-1),
            self.votes.reshape(-1),
            self._merged.reshape(-1),
            self.victim.reshape(-1),
        )
        self._n_updates = 0
        self._n_victims = 0
        self.version = 0
        """Counts the calls that may change ``merged`` or ``visited_any`` (whether they did or
        not): readers that cache what they derived from the map compare it."""
        self._weights = _vote_weights(config.vote_weights)

    # ------------------------------------------------------------------ updates

    def update(self, obs: TerrainObservation) -> None:
        """Fold one batch of classified cells into the per-robot and merged grids.

        Each ``(robot, cell)`` entry overwrites that robot's class of the cell and adds one
        vote for its class to the merged grid. Vectorised over the batch.

        Args:
            obs: Output of :func:`usarteam.perception.classify_terrain`.

        Raises:
            ValueError: On robot indices, cells or classes out of range.
        """
        if len(obs) == 0:
            return
        self.version += 1
        rob, row, col, cls = obs.robot, obs.row, obs.col, obs.cls
        h, w = self.shape
        if (
            jit.enabled()
            and rob.dtype == row.dtype == col.dtype == np.int32
            and cls.dtype == np.uint8
            and rob.shape == row.shape == col.shape == cls.shape
        ):
            cap_due = (self._n_updates + 1) % _CAP_CHECK_EVERY == 0
            if _update_kernel(
                *self._flat_update,
                self._weights,
                rob,
                row,
                col,
                cls,
                self.n_robots,
                h,
                w,
                int(self.config.vote_cap),
                cap_due,
                bool(self._n_victims),
            ):
                self._n_updates += 1
                return
        # One max per array checks both ends: negatives wrap to huge unsigned values.
        if (
            _umax(rob) >= self.n_robots
            or _umax(row) >= h
            or _umax(col) >= w
            or int((cls.astype(np.uint8) - np.uint8(1)).max()) > 2
        ):
            raise ValueError(
                f"observation out of range: robots [{int(rob.min())}, {int(rob.max())}] for "
                f"{self.n_robots} robots, rows [{int(row.min())}, {int(row.max())}], cols "
                f"[{int(col.min())}, {int(col.max())}] for a {h}x{w} map, classes "
                f"[{int(cls.min())}, {int(cls.max())}] (terrain classes must be OPEN, "
                "CLIMBABLE or NON_CLIMBABLE, 1..3)"
            )
        hw = self._hw
        cell = row.astype(np.intp) * w + col
        self.robot_cls.reshape(-1)[rob * hw + cell] = cls
        k = cls.astype(np.intp) - 1
        np.add.at(self.votes.reshape(-1), k * hw + cell, self._weights[k])
        self._n_updates += 1
        if self._n_updates % _CAP_CHECK_EVERY == 0:
            np.minimum(self.votes, self.config.vote_cap, out=self.votes)
        self._merged.reshape(-1)[cell] = self._winner(
            self.votes.reshape(_N_TERRAIN, hw).take(cell, axis=1)
        )
        if self._n_victims:
            self._overlay_victims(cell)

    @staticmethod
    def _winner(v: np.ndarray) -> np.ndarray:
        """Class with most (weighted) votes per column of ``v`` [3, k]; ties go to the more
        cautious class (NON_CLIMBABLE over CLIMBABLE over OPEN)."""
        return (_N_TERRAIN - np.argmax(v[::-1], axis=0)).astype(np.uint8)

    def _overlay_victims(self, cell: np.ndarray) -> None:
        vic = self.victim.reshape(-1)[cell]
        if vic.any():
            self._merged.reshape(-1)[cell[vic]] = CellClass.VICTIM

    def kernel_grids(self) -> tuple:
        """What a compiled caller of the update, moves and tag kernels takes (in place, the
        grids are only ever written in place): the flat ``visited``, ``visited_any``,
        ``robot_cls``, ``votes``, ``merged`` and ``victim`` grids, the vote weights, the
        heading steps, the team size, the vote cap and the bump's votes. It applies the
        map's bookkeeping with :meth:`kernel_updated`."""
        return (
            *self._flat_visit[:2],
            *self._flat_update,
            self._weights,
            _DELTAS,
            self.n_robots,
            int(self.config.vote_cap),
            int(self.config.bump_votes),
        )

    def kernel_update_flags(self) -> tuple[bool, bool]:
        """``(apply_cap, overlay)`` of the next :meth:`update` (the vote cap is due; victims
        are overlaid), as ``_update_kernel`` takes them."""
        return (self._n_updates + 1) % _CAP_CHECK_EVERY == 0, bool(self._n_victims)

    def kernel_updated(self, calls: int, updated: bool, tags: list[Tag], new_victims: int) -> None:
        """The bookkeeping of the calls a compiled caller made: ``calls`` counted in
        :attr:`version`, an :meth:`update` (``updated``), the new ``tags`` and the cells that
        became victims."""
        self.version += calls
        if updated:
            self._n_updates += 1
        if tags:
            self.tags.extend(tags)
        self._n_victims += new_victims

    def mark_visited(self, robots: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
        """Record that ``robots[i]`` stood on ``(rows[i], cols[i])`` (vectorised).

        The depth sensors never see the robot's own cell, but a robot can only stand on
        traversable ground: a visited cell that no observation has classified yet reads OPEN
        in the merged map (its first terrain votes replace that). Without this, the unseen
        cell under every robot would make its neighbours frontiers.
        """
        robots = np.asarray(robots, dtype=np.intp).reshape(-1)
        rows = np.asarray(rows, dtype=np.intp).reshape(-1)
        cols = np.asarray(cols, dtype=np.intp).reshape(-1)
        if not robots.size == rows.size == cols.size:
            raise ValueError(
                f"robots, rows and cols must have one entry each per visit, got sizes "
                f"{robots.size}, {rows.size}, {cols.size}"
            )
        self.version += 1
        self.visited[robots, rows, cols] = True
        self._visited_any[rows, cols] = True
        merged = self._merged[rows, cols]
        self._merged[rows, cols] = np.where(merged == _UNKNOWN, _OPEN_U8, merged)

    def mark_blocked(self, robots: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
        """Record that ``robots[i]`` bumped into ``(rows[i], cols[i])`` (a collision with the
        environment): the cell is an obstacle, whatever the depth points suggested.

        A bump is stronger evidence than a plane fit, so it casts ``bump_votes`` votes for
        NON_CLIMBABLE; without it a cell misread as traversable would draw robots into the
        same collision again and again.
        """
        robots = np.asarray(robots, dtype=np.intp).reshape(-1)
        rows = np.asarray(rows, dtype=np.intp).reshape(-1)
        cols = np.asarray(cols, dtype=np.intp).reshape(-1)
        h, w = self.shape
        if (
            jit.enabled()
            and robots.dtype == np.int64
            and robots.shape == rows.shape == cols.shape
            and self.votes.dtype == np.int32
        ):
            n_in = _bump_kernel(
                *self._flat_update,
                robots,
                rows,
                cols,
                self.n_robots,
                h,
                w,
                int(self.config.bump_votes),
                int(self.config.vote_cap),
            )
            if n_in >= 0:
                if n_in:
                    self.version += 1
                return
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        robots, rows, cols = robots[inside], rows[inside], cols[inside]
        if robots.size == 0:
            return
        self.version += 1
        self.robot_cls[robots, rows, cols] = CellClass.NON_CLIMBABLE
        nc = _N_TERRAIN - 1
        np.add.at(self.votes[nc], (rows, cols), self.config.bump_votes)
        np.minimum(self.votes[nc], self.config.vote_cap, out=self.votes[nc])
        cell = rows * w + cols
        self._merged.reshape(-1)[cell] = self._winner(self.votes.reshape(_N_TERRAIN, -1)[:, cell])
        self._overlay_victims(cell)

    def record_moves(
        self,
        robots: np.ndarray,
        primitives: np.ndarray,
        collided: np.ndarray,
        rows: np.ndarray,
        cols: np.ndarray,
        headings: np.ndarray,
        env_collisions: np.ndarray,
        env_before: np.ndarray,
    ) -> np.ndarray:
        """What one world step's completions tell the map besides the depth points: the cells
        robots moved onto are visited (:meth:`mark_visited`), the cells they bumped into are
        obstacles (:meth:`mark_blocked`).

        Args:
            robots: ``int64 [k]`` robots that completed a primitive (``StepResult.robots``).
            primitives: ``int64 [k]`` their primitives.
            collided: ``bool [k]`` whether each ended in a collision (the robot stayed).
            rows: ``int64 [n]`` every robot's row after the step (``World.rows``).
            cols: ``int64 [n]`` cols.
            headings: ``int64 [n]`` headings.
            env_collisions: ``int64 [n]`` collisions with the environment after the step.
            env_before: ``int64 [n]`` the same before the step: a robot whose count grew
                bumped into the cell ahead of it (behind it for BACKWARD).

        Returns:
            ``int64`` the robots that moved (changed cell).
        """
        if jit.enabled():
            moved, calls = _moves_kernel(
                *self._flat_visit[:2],
                *self._flat_update,
                robots,
                primitives,
                collided,
                rows,
                cols,
                headings,
                env_collisions,
                env_before,
                _DELTAS,
                self.n_robots,
                *self.shape,
                int(self.config.bump_votes),
                int(self.config.vote_cap),
            )
            if calls >= 0:
                self.version += calls
                return moved
        moved = robots[((primitives == _FORWARD) | (primitives == _BACKWARD)) & ~collided]
        if moved.size:
            self.mark_visited(moved, rows[moved], cols[moved])
        bumped_mask = env_collisions[robots] > env_before[robots]
        if bumped_mask.any():
            bumped = robots[bumped_mask]
            sign = np.where(primitives[bumped_mask] == _FORWARD, 1, -1)
            delta = HEADING_DELTAS[headings[bumped]] * sign[:, None]
            self.mark_blocked(bumped, rows[bumped] + delta[:, 0], cols[bumped] + delta[:, 1])
        return moved

    def mark_victim(self, row: int, col: int) -> None:
        """Mark a confirmed victim: the cell becomes VICTIM in the merged map."""
        self.version += 1
        if not self.victim[row, col]:
            self._n_victims += 1
        self.victim[row, col] = True
        self._merged[row, col] = CellClass.VICTIM

    def tag(self, row: int, col: int, robot: int = -1) -> None:
        """Tag a victim at ``(row, col)`` (by ``robot``, or ``-1`` for the operator).

        Tagging confirms the victim (VICTIM in the merged map); tagging a cell twice keeps one
        tag.
        """
        if not self.tagged[row, col]:
            self.tags.append(Tag(int(row), int(col), int(robot)))
        self.tagged[row, col] = True
        self.mark_victim(row, col)

    def mark_candidate(self, row: int, col: int, confidence: float) -> None:
        """Remember a victim candidate at ``(row, col)``; keeps the highest confidence."""
        self.candidate_conf[row, col] = max(float(self.candidate_conf[row, col]), confidence)

    # ------------------------------------------------------------------ views

    @property
    def merged(self) -> np.ndarray:
        """``uint8 [H, W]`` merged class grid (read-only view): UNKNOWN where no robot observed
        the cell, else the class with most votes; VICTIM where a victim is confirmed."""
        view = self._merged.view()
        view.flags.writeable = False
        return view

    @property
    def visited_any(self) -> np.ndarray:
        """``bool [H, W]`` cells any robot has stood on (read-only view)."""
        view = self._visited_any.view()
        view.flags.writeable = False
        return view

    @property
    def known(self) -> np.ndarray:
        """``bool [H, W]`` cells with at least one observation (or a confirmed victim)."""
        return self._merged != _UNKNOWN

    def robot_map(self, robot: int) -> np.ndarray:
        """``uint8 [H, W]`` robot ``robot``'s own class grid with confirmed victims overlaid."""
        out = self.robot_cls[robot].copy()
        out[self.victim] = CellClass.VICTIM
        return out

    def subscene_mask(self, i: int) -> np.ndarray:
        """``bool [H, W]`` cells of region ``i``."""
        if not 0 <= i < self.n_regions:
            raise ValueError(f"region index must be in [0, {self.n_regions}), got {i}")
        return self.region == i

    def subscene_view(self, i: int) -> tuple[np.ndarray, tuple[slice, slice]]:
        """The sub-scene map ``M_G,i``: region ``i`` of the merged map, cropped to its box.

        Cells of the bounding box outside region ``i`` read UNKNOWN; region ``-1`` (structural
        walls) is kept, since it bounds the sub-scene.

        Returns:
            ``(grid, slices)``: a ``uint8`` copy of the cropped map and the ``(rows, cols)``
            slices of the box in full-map coordinates.
        """
        mask = self.subscene_mask(i)
        rr, cc = np.nonzero(mask)
        if rr.size == 0:
            return np.zeros((0, 0), dtype=np.uint8), (slice(0, 0), slice(0, 0))
        h, w = self.shape
        sl = (
            slice(max(int(rr.min()) - 1, 0), min(int(rr.max()) + 2, h)),
            slice(max(int(cc.min()) - 1, 0), min(int(cc.max()) + 2, w)),
        )
        grid = self._merged[sl].copy()
        keep = mask[sl] | (self.region[sl] < 0)
        grid[~keep] = CellClass.UNKNOWN
        return grid, sl

    def traversable(self) -> np.ndarray:
        """``bool [H, W]`` known traversable cells (OPEN or CLIMBABLE) of the merged map."""
        return traversable_mask(self._merged)

    def frontiers(self, merged: np.ndarray | None = None) -> np.ndarray:
        """Frontier cells of ``merged`` (default: this map's merged grid); see
        :func:`usarteam.mapping.grid.frontiers`."""
        return frontiers(self._merged if merged is None else merged)

    def path_cost(self) -> np.ndarray:
        """``float64 [H, W]`` cell entry costs: 1 for open, ``climb_cost`` for climbable."""
        return np.where(self._merged == _CLIMBABLE, float(self.config.climb_cost), 1.0)

    def distance_map(
        self,
        sources: np.ndarray,
        passable: np.ndarray | None = None,
        cost: np.ndarray | None = None,
    ) -> np.ndarray:
        """Multi-source path cost over the merged map; see
        :func:`usarteam.mapping.grid.distance_map`. Defaults: the known traversable cells and
        :meth:`path_cost`."""
        return distance_map(
            sources,
            self.traversable() if passable is None else passable,
            self.path_cost() if cost is None else cost,
        )

    def coverage(self, accessible: np.ndarray) -> float:
        """Fraction of ``accessible`` cells (ground truth) that the team has observed."""
        acc = np.asarray(accessible, dtype=bool)
        total = int(acc.sum())
        return float((self.known & acc).sum()) / total if total else 0.0

    def digest(self) -> str:
        """SHA-256 of the map's grids (for determinism checks)."""
        hsh = hashlib.sha256()
        for arr in (
            self.robot_cls,
            self.votes,
            self.visited,
            self.victim,
            self.tagged,
            self.candidate_conf,
            self._merged,
        ):
            hsh.update(np.ascontiguousarray(arr).tobytes())
        return hsh.hexdigest()

    # ------------------------------------------------------------------ save / restore

    def get_state(self) -> dict:
        """The map's mutable state as plain data (numpy array copies, ints).

        Restore with :meth:`set_state` into a map of the same shape and team size; updates
        after the restore then give exactly what they would have given the original.
        """
        tags = np.array([(t.row, t.col, t.robot) for t in self.tags], dtype=np.int64)
        return {
            "robot_cls": self.robot_cls.copy(),
            "votes": self.votes.copy(),
            "visited": self.visited.copy(),
            "victim": self.victim.copy(),
            "candidate_conf": self.candidate_conf.copy(),
            "tagged": self.tagged.copy(),
            "tags": tags.reshape(-1, 3),
            "merged": self._merged.copy(),
            "n_updates": int(self._n_updates),
        }

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s result (in place: views handed out stay live).

        Raises:
            ValueError: A grid's shape does not match this map (another scene or team size).
        """
        for name in ("robot_cls", "votes", "visited", "victim", "candidate_conf", "tagged"):
            current = getattr(self, name)
            value = np.asarray(state[name])
            if value.shape != current.shape:
                raise ValueError(
                    f"map state field {name!r} has shape {value.shape}, expected "
                    f"{current.shape}: the state is from another scene or team size"
                )
            current[...] = value
        merged = np.asarray(state["merged"])
        if merged.shape != self._merged.shape:
            raise ValueError(
                f"map state field 'merged' has shape {merged.shape}, expected "
                f"{self._merged.shape}: the state is from another scene"
            )
        self.version += 1
        self._merged[...] = merged
        self._visited_any[...] = self.visited.any(axis=0)
        self.tags = [Tag(int(r), int(c), int(rb)) for r, c, rb in np.asarray(state["tags"])]
        self._n_updates = int(state["n_updates"])
        self._n_victims = int(self.victim.sum())
