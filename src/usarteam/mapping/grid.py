"""Frontiers and distance maps on occupancy grids (vectorised, no Python loops over cells)."""

from __future__ import annotations

import functools

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra

from usarteam.scene.cells import CellClass
from usarteam.world import jit

__all__ = [
    "NEIGHBOURS_8",
    "distance_map",
    "frontier_clusters",
    "frontiers",
    "next_step_towards",
    "next_steps_towards",
    "traversable_mask",
]

NEIGHBOURS_8: np.ndarray = np.array(
    [(0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1)], dtype=np.int64
)
"""``(d_row, d_col)`` of the 8 neighbours, in heading order (``HEADING_DELTAS``)."""

_SQRT2 = float(np.sqrt(2.0))
# Plain ints: comparing an array with an IntEnum member goes through the enum machinery.
_UNKNOWN, _OPEN, _CLIMBABLE = int(CellClass.UNKNOWN), int(CellClass.OPEN), int(CellClass.CLIMBABLE)


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a``: the kernels take the planners' inputs read-only whoever owns
    them (the team map's own grid, ``World.rows`` views, fresh arrays), so each compiles once
    (numba types writable and read-only arrays apart)."""
    if not a.flags.writeable:
        return a
    v = a.view()
    v.flags.writeable = False
    return v


def traversable_mask(grid: np.ndarray) -> np.ndarray:
    """``bool`` mask of known traversable cells (OPEN or CLIMBABLE) of a class grid.

    VICTIM cells are not traversable: a victim lies there.
    """
    return (grid == _OPEN) | (grid == _CLIMBABLE)


def frontiers(grid: np.ndarray) -> np.ndarray:
    """Frontier cells (Yamauchi 1997): known traversable cells 8-adjacent to an UNKNOWN cell.

    Cells beyond the grid's edge are not unknown (there is nothing to explore there).

    Args:
        grid: ``uint8 [H, W]`` class grid (e.g. :attr:`TeamMap.merged`).

    Returns:
        ``bool [H, W]``.
    """
    if jit.enabled() and grid.ndim == 2 and grid.dtype == np.uint8:
        return _frontiers_kernel(_read_only(grid))
    unknown = grid == _UNKNOWN
    # Dilate UNKNOWN by one cell in 8-connectivity with padded slicing.
    p = np.pad(unknown, 1, constant_values=False)
    h, w = grid.shape
    near = np.zeros((h, w), dtype=bool)
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            if dr == 1 and dc == 1:
                continue
            near |= p[dr : dr + h, dc : dc + w]
    return near & traversable_mask(grid)


def frontier_clusters(
    frontier: np.ndarray, min_size: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group frontier cells into 8-connected clusters.

    Args:
        frontier: ``bool [H, W]`` frontier mask.
        min_size: Clusters with fewer cells are dropped (label 0).

    Returns:
        ``(labels, sizes, centroids)``: ``int32 [H, W]`` label per cell (0 = none, clusters
        ``1..K``), ``int64 [K]`` cells per cluster, ``float64 [K, 2]`` ``(row, col)`` centroids.
    """
    labels, k = ndimage.label(frontier, structure=np.ones((3, 3), dtype=bool))
    labels = labels.astype(np.int32)
    if k == 0:
        return labels, np.zeros(0, np.int64), np.zeros((0, 2))
    sizes = np.bincount(labels.ravel(), minlength=k + 1)[1:]
    keep = sizes >= min_size
    if not keep.all():
        remap = np.zeros(k + 1, dtype=np.int32)
        remap[1:][keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
        labels = remap[labels]
        sizes = sizes[keep]
        k = int(keep.sum())
        if k == 0:
            return labels, np.zeros(0, np.int64), np.zeros((0, 2))
    rr, cc = np.nonzero(labels)
    lab = labels[rr, cc]
    sum_r = np.bincount(lab, weights=rr, minlength=k + 1)[1:]
    sum_c = np.bincount(lab, weights=cc, minlength=k + 1)[1:]
    cent = np.stack([sum_r, sum_c], axis=1) / sizes[:, None]
    return labels, sizes.astype(np.int64), cent


def _diagonal_ok(side_a: np.ndarray, side_b: np.ndarray, strict_corners: bool) -> np.ndarray:
    """Whether a diagonal move between two passable cells is allowed, from the passability of
    the two orthogonal cells it passes: the world forbids cutting the corner between two
    non-traversable cells (``strict_corners=False``); ``strict_corners=True`` needs both free."""
    return (side_a & side_b) if strict_corners else (side_a | side_b)


@functools.lru_cache(maxsize=8)
def _neighbour_table(h: int, w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Static 8-neighbour layout of an ``h x w`` grid, one CSR row of 8 slots per cell.

    Returns ``(nbr, inside, side_a, side_b)``, each ``[h * w, 8]``: the flat index of each
    neighbour (the cell itself where off the grid), whether it is on the grid, and the two
    orthogonal cells a diagonal move passes (the cell itself for straight moves).
    """
    r, c = np.divmod(np.arange(h * w, dtype=np.int64), w)
    dr, dc = NEIGHBOURS_8[:, 0], NEIGHBOURS_8[:, 1]
    nr, nc = r[:, None] + dr, c[:, None] + dc
    inside = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
    here = (r * w + c)[:, None]
    nbr = np.where(inside, nr * w + nc, here)
    side_a = np.where(inside, r[:, None] * w + nc, here)  # (r, c + dc)
    side_b = np.where(inside, nr * w + c[:, None], here)  # (r + dr, c)
    for arr in (nbr, inside, side_a, side_b):
        arr.flags.writeable = False
    return nbr, inside, side_a, side_b


_STEP_LEN = np.where((NEIGHBOURS_8[:, 0] != 0) & (NEIGHBOURS_8[:, 1] != 0), _SQRT2, 1.0)
_IS_DIAG = (NEIGHBOURS_8[:, 0] != 0) & (NEIGHBOURS_8[:, 1] != 0)
_D_ROW = np.ascontiguousarray(NEIGHBOURS_8[:, 0])
_D_COL = np.ascontiguousarray(NEIGHBOURS_8[:, 1])
_MAX_BUCKETS = 4096
"""Costs spread wider than this many bucket widths (e.g. zero-cost cells) take scipy's
Dijkstra instead of the bucket-queue kernel (same distances)."""
_HALF_LEN = _STEP_LEN * 0.5  # the numpy graph's ``_STEP_LEN * 0.5 * (c_u + c_v)``, first product
DIJKSTRA_TABLES = (_HALF_LEN, _D_ROW, _D_COL, _MAX_BUCKETS)
"""``_dijkstra_kernel``'s tables after the sources (half step lengths, neighbour steps, the
bucket limit), for compiled callers of the kernel."""


def _graph(passable: np.ndarray, cost: np.ndarray, strict_corners: bool) -> csr_array:
    """Move graph over ``passable`` cells: a CSR matrix with 8 slots per cell (no sorting).

    A move between passable 8-neighbours weighs its length in cells (1 or sqrt 2) times the
    mean entry cost of the two cells (symmetric); diagonals follow :func:`_diagonal_ok`.
    Slots of impossible moves hold ``inf`` (never relaxed by Dijkstra).
    """
    h, w = passable.shape
    nbr, inside, side_a, side_b = _neighbour_table(h, w)
    p = passable.ravel()
    c = cost.ravel()
    ok = inside & p[:, None] & p[nbr]
    diag_ok = _diagonal_ok(p[side_a[:, _IS_DIAG]], p[side_b[:, _IS_DIAG]], strict_corners)
    ok[:, _IS_DIAG] &= diag_ok
    # Zero-cost moves would be lost as explicit zeros: floor the weights.
    wt = np.maximum(_STEP_LEN * 0.5 * (c[:, None] + c[nbr]), 1e-9)
    wt[~ok] = np.inf
    n = h * w
    indptr = np.arange(0, 8 * n + 1, 8, dtype=np.int64)
    return csr_array((wt.ravel(), nbr.ravel(), indptr), shape=(n, n))


@jit.njit
def _frontiers_kernel(grid: np.ndarray) -> np.ndarray:
    """:func:`frontiers` of a ``uint8`` grid (numba): UNKNOWN dilated by one cell in
    8-connectivity as a column pass then a row pass (a traversable cell is not UNKNOWN itself,
    so the 3 x 3 block including it is its 8-neighbourhood), kept on traversable cells."""
    h, w = grid.shape
    col = np.zeros((h, w), np.bool_)  # UNKNOWN in rows r - 1 .. r + 1 of column c
    for r in range(h):
        for c in range(w):
            if grid[r, c] == 0:
                col[r, c] = True
                if r > 0:
                    col[r - 1, c] = True
                if r + 1 < h:
                    col[r + 1, c] = True
    out = np.zeros((h, w), np.bool_)
    for r in range(h):
        for c in range(w):
            g = grid[r, c]
            if g == 1 or g == 2:
                near = col[r, c]
                if c > 0:
                    near = near or col[r, c - 1]
                if c + 1 < w:
                    near = near or col[r, c + 1]
                out[r, c] = near
    return out


@jit.njit
def _dijkstra_kernel(
    passable: np.ndarray,
    cost: np.ndarray,
    sources: np.ndarray,
    half_len: np.ndarray,
    d_row: np.ndarray,
    d_col: np.ndarray,
    strict_corners: bool,
    max_buckets: int,
) -> np.ndarray:
    """:func:`distance_map`'s graph and shortest paths in one kernel (numba): a bucket queue
    (Dial's algorithm on real weights, buckets ``width`` wide, ``n_buckets`` of them reused
    in a ring), relaxing as Dijkstra does.

    The edge weights are the numpy graph's (``max(half_len * (c_u + c_v), 1e-9)``). No
    weight is below ``width``, so a cell taken from the lowest bucket cannot be improved by
    another of that bucket; an entry whose distance has since dropped is skipped, and a cell
    improved again (a rounding corner) is relaxed again (an empty result: more relaxations than
    the entry arrays hold, never seen; the caller then runs scipy), so the result is the fixed point
    ``d_v = min_u (d_u + w_uv)`` of the weights, which is what scipy's Dijkstra computes, bit
    for bit (each distance is the float sum along the path that minimises it)."""
    h, w = passable.shape
    n = h * w
    # Bucket width: the lightest edge between passable cells (a straight move between two of
    # the cheapest cells); the heaviest is a diagonal between two of the dearest. Negative or
    # NaN costs, or costs spread too wide, give an empty result (the caller's numpy path then
    # raises or runs scipy).
    lo = np.inf
    hi = 0.0
    for r in range(h):
        for c in range(w):
            if passable[r, c]:
                x = cost[r, c]
                if not x >= 0.0:
                    return np.empty(0)
                lo = min(lo, x)
                hi = max(hi, x)
    width = max(lo, 1e-9)
    spread = max(np.sqrt(2.0) * hi, 1e-9) / width
    if not spread < max_buckets:
        return np.empty(0)
    n_buckets = np.int64(spread) + 2
    dist = np.full(n, np.inf)
    cap = 8 * n + sources.shape[0] + 1
    e_node = np.empty(cap, np.int64)
    e_dist = np.empty(cap)
    e_next = np.empty(cap, np.int64)
    head = np.full(n_buckets, -1, np.int64)
    n_e = 0
    pending = 0
    for s in sources:
        dist[s] = 0.0
    for s in sources:
        e_node[n_e] = s
        e_dist[n_e] = 0.0
        e_next[n_e] = head[0]
        head[0] = n_e
        n_e += 1
        pending += 1
    b = 0
    while pending > 0:
        slot = b % n_buckets
        while head[slot] >= 0:
            e = head[slot]
            head[slot] = e_next[e]
            pending -= 1
            u = e_node[e]
            du = e_dist[e]
            if du != dist[u]:
                continue  # improved since it was queued
            r = u // w
            c = u - r * w
            cu = cost[r, c]
            for k in range(8):
                dr = d_row[k]
                dc = d_col[k]
                nr = r + dr
                nc = c + dc
                if nr < 0 or nr >= h or nc < 0 or nc >= w or not passable[nr, nc]:
                    continue
                if dr != 0 and dc != 0:
                    pa = passable[r, nc]
                    pb = passable[nr, c]
                    if strict_corners:
                        if not (pa and pb):
                            continue
                    elif not (pa or pb):
                        continue
                v = nr * w + nc
                wt = half_len[k] * (cu + cost[nr, nc])
                if wt < 1e-9:
                    wt = 1e-9
                nd = du + wt
                if nd < dist[v]:
                    dist[v] = nd
                    if n_e == cap:
                        return np.empty(0)  # (cells relaxed again and again: scipy instead)
                    q = np.int64(nd / width) % n_buckets
                    e_node[n_e] = v
                    e_dist[n_e] = nd
                    e_next[n_e] = head[q]
                    head[q] = n_e
                    n_e += 1
                    pending += 1
        b += 1
    return dist


@jit.njit
def _next_steps_kernel(
    dist: np.ndarray,
    passable: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    d_row: np.ndarray,
    d_col: np.ndarray,
    strict_corners: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`next_steps_towards` (numba): the first lowest neighbour in ``NEIGHBOURS_8``
    order, as ``np.argmin`` picks it."""
    h, w = dist.shape
    k = rows.shape[0]
    out_r = rows.copy()
    out_c = cols.copy()
    for i in range(k):
        r = rows[i]
        c = cols[i]
        best = np.inf
        best_j = 0
        for j in range(8):
            nr = r + d_row[j]
            nc = c + d_col[j]
            d = np.inf
            if 0 <= nr < h and 0 <= nc < w:
                d = dist[nr, nc]
                if d_row[j] != 0 and d_col[j] != 0:
                    a = 0 <= nc < w and 0 <= r < h and passable[r, nc]
                    b = 0 <= nr < h and 0 <= c < w and passable[nr, c]
                    allowed = (a and b) if strict_corners else (a or b)
                    if not allowed:
                        d = np.inf
            if d < best:
                best = d
                best_j = j
        here = dist[r, c] if (0 <= r < h and 0 <= c < w) else np.inf
        if best < here:
            out_r[i] = r + d_row[best_j]
            out_c[i] = c + d_col[best_j]
    return out_r, out_c


def distance_map(
    sources: np.ndarray,
    passable: np.ndarray,
    cost: np.ndarray | None = None,
    *,
    strict_corners: bool = False,
) -> np.ndarray:
    """Shortest path cost from the nearest source to every cell, over passable cells.

    Multi-source: one call gives every cell its cost to the nearest source (e.g. all frontier
    cells at once), and every robot then descends the same map with :func:`next_step_towards`.
    8-connected moves of length 1 or sqrt(2) cells, weighted by the mean ``cost`` of the two
    cells (e.g. climbable cells cost 2: the world drives them at half speed). No corner cutting:
    as in the world, a diagonal move between two impassable cells is not allowed (with
    ``strict_corners=True`` a diagonal needs both orthogonal cells passable, so paths are
    4-connected). Unknown cells are impassable, so a planned diagonal is never one the world
    blocks as long as ``passable`` holds only truly traversable cells. Dijkstra
    (``scipy.sparse.csgraph``) on a graph of 8 slots per cell, built without sorting.

    Args:
        sources: ``bool [H, W]`` source mask, or ``int [k, 2]`` ``(row, col)`` source cells.
            Sources that are not passable are ignored.
        passable: ``bool [H, W]`` cells a robot may drive through.
        cost: ``float [H, W]`` entry cost per cell (>= 0); default 1 everywhere.
        strict_corners: Require both orthogonal cells of a diagonal move to be passable.

    Returns:
        ``float64 [H, W]``: cost in cell lengths; ``inf`` where no source is reachable (and on
        impassable cells).

    Raises:
        ValueError: On shape mismatches or negative costs.
    """
    passable = np.asarray(passable, dtype=bool)
    h, w = passable.shape
    if cost is None:
        cost = np.ones((h, w))
    cost = np.asarray(cost, dtype=np.float64)
    if cost.shape != (h, w):
        raise ValueError(f"cost shape {cost.shape} does not match passable shape {(h, w)}")
    src = np.asarray(sources)
    if src.dtype == bool:
        if src.shape != (h, w):
            raise ValueError(f"sources mask shape {src.shape} does not match {(h, w)}")
        src_flat = np.flatnonzero(src & passable)
    else:
        src = src.reshape(-1, 2).astype(np.int64)
        inside = (src[:, 0] >= 0) & (src[:, 0] < h) & (src[:, 1] >= 0) & (src[:, 1] < w)
        src = src[inside]
        src = src[passable[src[:, 0], src[:, 1]]]
        src_flat = np.unique(src[:, 0] * w + src[:, 1])
    if jit.enabled() and src_flat.size:
        out = _dijkstra_kernel(
            np.ascontiguousarray(passable),
            np.ascontiguousarray(cost),
            src_flat.astype(np.int64, copy=False),
            _HALF_LEN,
            _D_ROW,
            _D_COL,
            bool(strict_corners),
            _MAX_BUCKETS,
        )
        if out.shape[0] == h * w:  # (impassable cells are never reached: inf)
            return out.reshape(h, w)
    c_pass = cost[passable]
    if c_pass.size and c_pass.min() < 0:  # (NaN passes, as np.any(c < 0) lets it)
        raise ValueError("cost must be >= 0 on passable cells")
    if src_flat.size == 0:
        return np.full((h, w), np.inf)
    out = np.full(h * w, np.inf)
    graph = _graph(passable, cost, strict_corners)
    dist = dijkstra(graph, directed=True, indices=src_flat, min_only=True)
    out[:] = dist
    out[~passable.ravel()] = np.inf
    return out.reshape(h, w)


def next_steps_towards(
    dist: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    passable: np.ndarray | None = None,
    *,
    strict_corners: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """For many robots at once: the 8-neighbour with the lowest distance, descending ``dist``.

    Diagonal neighbours follow the corner rule of :func:`distance_map` (same
    ``strict_corners``), judged on ``passable``. A robot already at a local minimum
    (a source, or unreachable) gets its own cell.

    Args:
        dist: ``float [H, W]`` from :func:`distance_map`.
        rows: ``int [k]`` robot rows.
        cols: ``int [k]`` robot cols.
        passable: ``bool [H, W]`` mask used for the corner rule; default ``isfinite(dist)``.
        strict_corners: As for :func:`distance_map`.

    Returns:
        ``(next_rows, next_cols)``, ``int64 [k]``.
    """
    rows = np.asarray(rows, dtype=np.int64).reshape(-1)
    cols = np.asarray(cols, dtype=np.int64).reshape(-1)
    if passable is None:
        passable = np.isfinite(dist)
    h, w = dist.shape
    if (
        jit.enabled()
        and rows.size
        and dist.dtype == np.float64
        and passable.dtype == bool
        and passable.shape == dist.shape
        and int(rows.min()) >= 0
        and int(rows.max()) < h
        and int(cols.min()) >= 0
        and int(cols.max()) < w
    ):
        return _next_steps_kernel(
            np.ascontiguousarray(dist),
            np.ascontiguousarray(passable),
            _read_only(rows),
            _read_only(cols),
            _D_ROW,
            _D_COL,
            bool(strict_corners),
        )
    pad_d = np.pad(dist, 1, constant_values=np.inf)
    pad_p = np.pad(passable, 1, constant_values=False)
    r1, c1 = rows + 1, cols + 1
    nr = r1[:, None] + NEIGHBOURS_8[None, :, 0]
    nc = c1[:, None] + NEIGHBOURS_8[None, :, 1]
    cand = pad_d[nr, nc].copy()
    diag = (NEIGHBOURS_8[:, 0] != 0) & (NEIGHBOURS_8[:, 1] != 0)
    side_a = pad_p[r1[:, None], nc]  # (r, c + dc)
    side_b = pad_p[nr, c1[:, None]]  # (r + dr, c)
    allowed = _diagonal_ok(side_a, side_b, strict_corners)
    cand[:, diag] = np.where(allowed[:, diag], cand[:, diag], np.inf)
    best = np.argmin(cand, axis=1)
    best_d = cand[np.arange(rows.size), best]
    here = pad_d[r1, c1]
    move = best_d < here
    out_r = np.where(move, rows + NEIGHBOURS_8[best, 0], rows)
    out_c = np.where(move, cols + NEIGHBOURS_8[best, 1], cols)
    return out_r, out_c


def next_step_towards(
    dist: np.ndarray,
    row: int,
    col: int,
    passable: np.ndarray | None = None,
    *,
    strict_corners: bool = False,
) -> tuple[int, int] | None:
    """The neighbour of ``(row, col)`` with the lowest distance, or ``None`` at a minimum.

    Args:
        dist: ``float [H, W]`` from :func:`distance_map`.
        row: Current row.
        col: Current col.
        passable: Mask for the corner rule (see :func:`next_steps_towards`).
        strict_corners: As for :func:`distance_map`.

    Returns:
        ``(row, col)`` of the next cell, or ``None`` if no neighbour is closer (the cell is a
        source, or no source is reachable).
    """
    r, c = next_steps_towards(
        dist, np.array([row]), np.array([col]), passable, strict_corners=strict_corners
    )
    if int(r[0]) == row and int(c[0]) == col:
        return None
    return int(r[0]), int(c[0])
