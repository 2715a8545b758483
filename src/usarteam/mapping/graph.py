"""A public grid graph: the 8-neighbour move graph of an occupancy grid, as a CSR matrix.

Shortest paths of the controllers and benchmarks run on it (one graph per map state, built
without sorting, with the previous build's edges reused while the passable cells are the same).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_array

from usarteam.scene.cells import HEADING_DELTAS

__all__ = ["GridGraph"]

_SQRT2 = float(np.sqrt(2.0))


class GridGraph:
    """CSR graphs of a grid's 8-neighbour moves, built on preallocated direction planes.

    ``GridGraph(h, w).build(passable, cost)`` is the graph shortest paths run on
    (``scipy.sparse.csgraph.dijkstra``): an edge between 8-neighbours that are both passable,
    weighted by the move's length (1 or sqrt 2 cells) times the mean entry cost of its two
    ends; a diagonal needs one of the two cells beside it passable (both with
    ``strict_corners``), the world's corner rule.

    Edges are laid out per direction (``[direction, cell]`` planes computed with padded
    slicing, no per-edge gathers); the directions are ordered by their flat offset
    ``dr * w + dc``, so that within each source row the destinations come out sorted, as
    CSR wants them. Indices are ``int32``, what ``scipy.sparse.csgraph`` converts them to.
    """

    def __init__(self, h: int, w: int) -> None:
        self.n = h * w
        self.shape = (h, w)
        dirs = sorted((int(dr), int(dc)) for dr, dc in HEADING_DELTAS)
        self._dirs = [(dr, dc, 0.5 * (_SQRT2 if dr and dc else 1.0)) for dr, dc in dirs]
        idx = np.arange(self.n, dtype=np.int64).reshape(h, w)
        # Destination of each (direction, cell) slot (garbage where the move leaves the grid:
        # those slots are never passable, the padding is False).
        self._dst = np.stack([idx + dr * w + dc for dr, dc, _ in self._dirs]).astype(np.int32)
        self._dst_flat = self._dst.reshape(-1)
        pos = np.arange(8 * self.n, dtype=np.intp)
        # Row-major (cell, direction) position -> direction-major slot.
        self._slot_of_pos = (pos % 8) * self.n + pos // 8
        self._pass = np.zeros((h + 2, w + 2), dtype=bool)
        self._cost = np.zeros((h + 2, w + 2))
        self._ok = np.empty((8, h, w), dtype=bool)
        self._ok_by_cell = self._ok.reshape(8, -1).T
        self._wt = np.empty((8, h, w))
        self._wt_flat = self._wt.reshape(-1)
        self._side = np.empty((h, w), dtype=bool)
        self._half = np.array([half for _, _, half in self._dirs])
        # The previous build's edges: (strict_corners, passable, indptr, dst, src, half length).
        self._last: tuple[bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
        self._last = None

    def build(
        self, passable: np.ndarray, cost: np.ndarray, strict_corners: bool = False
    ) -> csr_array:
        """CSR graph over passable cells: weight = length x mean entry cost of both ends; a
        diagonal needs one of the two cells beside it passable (both if ``strict_corners``).

        The edges depend on ``passable`` alone: with the same passable cells as the previous
        build (most builds: robots stand on known free cells, and most new observations are
        obstacles or cells no edge reaches yet) only the weights are recomputed, on the
        previous edges, with the same arithmetic.
        """
        last = self._last
        if last is not None and last[0] == strict_corners and np.array_equal(last[1], passable):
            _, _, indptr, dst, src, half = last
            c = np.ascontiguousarray(cost, dtype=np.float64).reshape(-1)
            wt = c.take(src)
            wt += c.take(dst)
            wt *= half
            return csr_array((wt, dst, indptr), shape=(self.n, self.n))
        h, w = self.shape
        pp, pc, ok, wt, side = self._pass, self._cost, self._ok, self._wt, self._side
        pp[1:-1, 1:-1] = passable
        pc[1:-1, 1:-1] = cost
        either = np.logical_and if strict_corners else np.logical_or
        for k, (dr, dc, half) in enumerate(self._dirs):
            nb = (slice(1 + dr, 1 + dr + h), slice(1 + dc, 1 + dc + w))
            np.logical_and(passable, pp[nb], out=ok[k])
            if dr and dc:
                # The diagonal passes (r, c + dc) and (r + dr, c): no corner cutting.
                either(
                    pp[1 : 1 + h, 1 + dc : 1 + dc + w], pp[1 + dr : 1 + dr + h, 1 : 1 + w], out=side
                )
                ok[k] &= side
            np.add(cost, pc[nb], out=wt[k])
            wt[k] *= half
        ok_by_cell = self._ok_by_cell
        slot = self._slot_of_pos.take(np.flatnonzero(ok_by_cell))
        indptr = np.zeros(self.n + 1, dtype=np.int32)
        np.cumsum(ok_by_cell.sum(axis=1, dtype=np.int32), out=indptr[1:])
        dst = self._dst_flat.take(slot)
        direction, src = np.divmod(slot, self.n)
        self._last = (
            strict_corners,
            np.array(passable, dtype=bool, copy=True),
            indptr,
            dst,
            src,
            self._half.take(direction),
        )
        return csr_array((self._wt_flat.take(slot), dst, indptr), shape=(self.n, self.n))
