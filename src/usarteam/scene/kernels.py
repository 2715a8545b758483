"""numba kernels of the scene generator: the same draws and the same arithmetic as the
numpy/Python reference, in one compiled pass (see :mod:`usarteam.scene.jit`).

- :func:`rubble_kernel`: steps (c) and (d) of :func:`usarteam.scene.generator._place_rubble`
  (non-climbable objects, each checked not to cut any free cell off the hall's doorways, then
  climbable piles), every draw in the reference's order;
- :func:`render_object_kernel`, :func:`render_unit_piles_kernel`,
  :func:`render_victim_kernel`, :func:`grey_texture_kernel`: the rasterisers of
  :mod:`usarteam.scene.render` (shape, then height noise, then colour noise, each drawn in one
  batch in C order as the reference draws it, and the same writes);
- :func:`skin_visible_kernel`: :func:`usarteam.scene.visibility.skin_visible`;
- :func:`reachable_kernel`, :func:`reach_all_kernel`: 4-connected flood fills (the cells of
  ``scipy.ndimage.label``'s components);
- :func:`step_kernel`: the plane fit's step (max minus min of the residuals);
- :func:`round3`: Python's ``round(x, 3)`` (correctly rounded, ties to even), which the
  reference applies to every object's height before rendering it.

numba's ``numpy.random.Generator`` support runs numpy's own algorithms (Lemire's bounded
integers on the buffered 32-bit stream, ``uniform`` as ``low + (high - low) * next_double``,
``random``, ``permutation``) on the generator's bit generator, so the kernels and the Python
code draw from one generator in turn. The scalar draws in loops (:func:`_randint`,
:func:`_uniform`, ``next_double``) take the bit generator (``rng.bit_generator``, read once
per kernel), not the ``Generator``, whose reference count each use would update.
Comparisons and arithmetic keep numpy's types (float32 where numpy computes in float32, e.g.
the cover raise and the cell means).
"""

from __future__ import annotations

import math

import numpy as np

from usarteam import pcg64
from usarteam.scene import jit, render
from usarteam.scene.cells import CellClass, ObjectKind
from usarteam.scene.jit import njit

try:  # numba's bounded draws and bit generator words (the kernels run only with numba)
    from numba.np.random.generator_core import next_double, next_uint32, next_uint64
    from numba.np.random.random_methods import (
        bounded_lemire_uint64,
        buffered_bounded_lemire_uint32,
        random_interval,
    )
except ImportError:  # pragma: no cover - without numba the numpy references run
    next_double = next_uint32 = next_uint64 = None
    bounded_lemire_uint64 = buffered_bounded_lemire_uint32 = random_interval = None

if jit.enabled() and not pcg64.raw_state_matches():  # pragma: no cover - numpy's layout
    raise RuntimeError(
        f"numpy {np.__version__} keeps PCG64's state in a layout usarteam.pcg64 does not read "
        "(the scene kernels' texture draws read it); set USARTEAM_NUMBA=0 to run the numpy "
        "references, or install a numpy >= 1.26 whose layout matches"
    )

_KIND_CLIMB = int(ObjectKind.CLIMBABLE_PILE)
_KIND_NC = int(ObjectKind.NON_CLIMBABLE_PILE)
_KIND_WALL = int(ObjectKind.WALL)
_KIND_FURN = int(ObjectKind.FURNITURE)
_CLASS_OPEN = int(CellClass.OPEN)
_CLASS_CLIMBABLE = int(CellClass.CLIMBABLE)

SURFACE_CONSTANTS = np.array(
    [
        np.tan(np.radians(render.CLIMBABLE_SLOPE_DEG)),  # 0: as object_surface computes it
        np.tan(np.radians(render.NC_SLOPE_DEG)),  # 1
        render.PX_M,  # 2
        render.CLIMBABLE_RIM_M,  # 3
        render.CLIMBABLE_TERRACE_M,  # 4
        render.CLIMBABLE_RIM_M + render.CLIMBABLE_TERRACE_M,  # 5: lowest cap of a pile
        render.NC_RIM_M,  # 6
    ],
    dtype=np.float64,
)
"""Scalars of :func:`usarteam.scene.render.object_surface`, computed as it computes them."""

SURFACE_COLOURS = np.array(
    [
        render.CONCRETE_RGB,  # 0: climbable piles (noise 14)
        render.NC_PILE_RGB,  # 1: non-climbable piles (14)
        render.WALL_SEGMENT_RGB,  # 2: walls (6)
        *render.FURNITURE_RGBS,  # 3..: furniture, one drawn per object (5)
    ],
    dtype=np.int64,
)
"""Base colours of :func:`usarteam.scene.render.object_surface`."""


@njit(inline=True)
def _randint(bg, low, high):
    """``rng.integers(low, high)`` (a scalar ``int64``) from ``bg = rng.bit_generator``:
    numpy's bounded draw (Lemire's rejection on the buffered 32-bit stream below a span of
    2^32 - 1, else its 64-bit paths), without the one-element array numba allocates per
    scalar draw (~20 times the draw's cost). The kernels draw from the bit generator, not
    the ``Generator``: a ``Generator`` carries a reference count, which every inlined or
    called use in a loop increments and decrements (two atomic operations per draw)."""
    if high <= low:
        raise ValueError("high <= low")
    span = np.uint64(high - 1 - low)
    if span == 0:
        return np.int64(low)
    if span < 0xFFFFFFFF:
        return np.int64(low) + np.int64(buffered_bounded_lemire_uint32(bg, np.uint32(span)))
    if span == 0xFFFFFFFF:
        return np.int64(np.uint64(low) + np.uint64(next_uint32(bg)))
    if span == 0xFFFFFFFFFFFFFFFF:
        return np.int64(np.uint64(low) + next_uint64(bg))
    return np.int64(np.uint64(low) + bounded_lemire_uint64(bg, span))


@njit(inline=True)
def _uniform(bg, low, high):
    """``rng.uniform(low, high)`` (a scalar) from ``bg = rng.bit_generator``: numba's and
    numpy's ``low + (high - low) * next_double``."""
    return low + (high - low) * next_double(bg)


@njit(inline=True)
def _randint_s(s, low, high):
    """:func:`_randint` for a span ``high - 1 - low`` in ``0 .. 2^32 - 2`` (the texture
    draws' small ranges) on the registers ``s`` of :mod:`usarteam.pcg64` (read from the bit
    generator by ``pcg64.bg_load``, no call per draw): ``(value, s)``, the same value (no draw
    for a span of 0, as numpy)."""
    span = high - 1 - low
    if span == 0:
        return np.int64(low), s
    v, s = pcg64.bounded32(s, np.uint32(span))
    return np.int64(low) + np.int64(v), s


@njit(inline=True)
def _uniform_s(s, low, high):
    """:func:`_uniform` on the registers ``s``: ``(value, s)``, the same value."""
    u, s = pcg64.next_double(s)
    return low + (high - low) * u, s


@njit
def round3(x: float) -> float:
    """Python's ``round(x, 3)``: the double nearest to ``k / 1000``, ``k`` the integer nearest
    to the exact ``1000 x`` (ties to even)."""
    hi = x * 1000.0
    # Dekker's exact product: 1000 x = hi + lo exactly (Veltkamp split, no FMA needed).
    split = 134217729.0  # 2^27 + 1
    t = split * x
    xh = t - (t - x)
    xl = x - xh
    yh, yl = 1000.0, 0.0  # 1000 splits exactly
    lo = ((xh * yh - hi) + xh * yl + xl * yh) + xl * yl
    fl = math.floor(hi)
    frac = hi - fl  # exact: both are multiples of hi's ulp
    if frac > 0.5:
        k = fl + 1.0
    elif frac < 0.5:
        k = fl
    elif lo > 0.0:  # hi is a half-integer: the rounding error of the product decides
        k = fl + 1.0
    elif lo < 0.0:
        k = fl
    else:  # an exact tie: to even
        k = fl if fl - 2.0 * math.floor(fl / 2.0) == 0.0 else fl + 1.0
    return k / 1000.0


@njit
def render_object_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    kind: int,
    row0: int,
    col0: int,
    row1: int,
    col1: int,
    height_m: float,
    p: int,
    consts: np.ndarray,
    colours: np.ndarray,
) -> None:
    """:func:`usarteam.scene.render.render_object` of one object (its draws, its writes; on
    the bit generator's registers: ``pcg64.bg_load`` here, ``bg_store`` at the end)."""
    bg = rng.bit_generator
    s = pcg64.bg_load(bg)
    hp = (row1 - row0) * p
    wp = (col1 - col0) * p
    z = np.empty((hp, wp), dtype=np.float64)
    if kind == _KIND_CLIMB:  # climbable pile: terraced pyramid
        cap = max(height_m, consts[5])
        for i in range(hp):
            for j in range(wp):
                d = float(min(min(i, hp - 1 - i), min(j, wp - 1 - j)))  # rings from the rim
                rise = consts[0] * (d + 0.5) * consts[2]
                u, s = _uniform_s(s, -0.01, 0.01)
                v = consts[3] + rise + u
                v = math.ceil(v / consts[4]) * consts[4]
                z[i, j] = min(v, cap)
        base, noise = 0, 14
    elif kind == _KIND_NC:  # non-climbable pile
        hi = max(height_m, consts[6])
        for i in range(hp):
            for j in range(wp):
                d = float(min(min(i, hp - 1 - i), min(j, wp - 1 - j)))
                rise = consts[1] * (d + 0.5) * consts[2]
                u, s = _uniform_s(s, -0.04, 0.04)
                v = consts[6] + rise + u
                z[i, j] = min(max(v, consts[6]), hi)
        base, noise = 1, 14
    elif kind == _KIND_WALL:  # wall segment
        for i in range(hp):
            for j in range(wp):
                u, s = _uniform_s(s, -0.02, 0.0)
                z[i, j] = height_m + u
        base, noise = 2, 6
    else:  # furniture (_KIND_FURN)
        for i in range(hp):
            for j in range(wp):
                z[i, j] = height_m
        f, s = _randint_s(s, 0, colours.shape[0] - 3)
        base = 3 + f
        noise = 5
    r0, c0 = row0 * p, col0 * p
    # The reference's batch of colour deltas, drawn one by one in its (C) order.
    for i in range(hp):
        for j in range(wp):
            delta, s = _randint_s(s, -noise, noise + 1)
            v = z[i, j]
            if v >= heightmap_m[r0 + i, c0 + j]:
                heightmap_m[r0 + i, c0 + j] = v
                for ch in range(3):
                    albedo[r0 + i, c0 + j, ch] = min(max(colours[base, ch] + delta, 0), 255)
    pcg64.bg_store(bg, s)


@njit
def _flood_fill(
    passable: np.ndarray, seeds: np.ndarray, stack: np.ndarray, reach: np.ndarray
) -> bool:
    """``reach`` = passable cells 4-connected to a passable seed cell (``stack``: scratch of
    ``passable.size``); returns whether that is every passable cell."""
    n_rows, n_cols = passable.shape
    top = 0
    total = 0
    for r in range(n_rows):
        for c in range(n_cols):
            reach[r, c] = False
            if passable[r, c]:
                total += 1
                if seeds[r, c]:
                    reach[r, c] = True
                    stack[top] = r * n_cols + c
                    top += 1
    reached = top
    while top > 0:
        top -= 1
        r, c = divmod(stack[top], n_cols)
        for k in range(4):
            rr = r + (1 if k == 0 else -1 if k == 1 else 0)
            cc = c + (1 if k == 2 else -1 if k == 3 else 0)
            if 0 <= rr < n_rows and 0 <= cc < n_cols and passable[rr, cc] and not reach[rr, cc]:
                reach[rr, cc] = True
                stack[top] = rr * n_cols + cc
                top += 1
                reached += 1
    return reached == total


@njit(inline=True)
def _all_reach(passable: np.ndarray, seeds: np.ndarray, stack: np.ndarray) -> bool:
    """Every passable cell 4-connected to a passable seed cell (``_connected_ok``)."""
    return _flood_fill(passable, seeds, stack, np.empty(passable.shape, dtype=np.bool_))


@njit
def _add(
    rng,
    heightmap_m,
    albedo,
    covered,
    blocked,
    kind,
    r,
    c,
    h,
    w,
    height_m,
    row0,
    col0,
    p,
    consts,
    colours,
    out_cells,
    out_heights,
    n_out,
) -> int:
    """``_add_object``: mark the cells, record the object, render it."""
    for i in range(r, r + h):
        for j in range(c, c + w):
            covered[i, j] = True
            if kind != _KIND_CLIMB:
                blocked[i, j] = True
    rounded = round3(height_m)
    out_cells[n_out, 0] = kind
    out_cells[n_out, 1] = row0 + r
    out_cells[n_out, 2] = col0 + c
    out_cells[n_out, 3] = row0 + r + h
    out_cells[n_out, 4] = col0 + c + w
    out_heights[n_out] = rounded
    render_object_kernel(
        rng,
        heightmap_m,
        albedo,
        kind,
        row0 + r,
        col0 + c,
        row0 + r + h,
        col0 + c + w,
        rounded,
        p,
        consts,
        colours,
    )
    return n_out + 1


@njit(inline=True)
def _free_cell(grid: np.ndarray, i: int, j: int, by_class: bool) -> bool:
    """Whether cell ``(i, j)`` is free: traversable (OPEN or CLIMBABLE) when ``grid`` holds
    classes (``by_class``), else not blocked (``grid`` the blocked cells)."""
    if by_class:
        t = grid[i, j]
        return t in (_CLASS_OPEN, _CLASS_CLIMBABLE)
    return not grid[i, j]


@njit
def _ring_connected(
    blocked: np.ndarray, r: int, c: int, h: int, w: int, ring: np.ndarray, by_class: bool = False
) -> bool:
    """Whether the free (not ``blocked``; ``by_class``: ``blocked`` holds classes, free the
    OPEN and CLIMBABLE ones) cells 4-adjacent to the box ``[r, r + h) x [c, c + w)`` are
    4-connected to each other through the free cells of the one-cell ring around it
    (``ring``: scratch ``int64 [2, >= 2 (h + w) + 8]``). Then blocking the box cuts no free
    cell off anything it reached before: a path through the box goes round it."""
    n_rows, n_cols = blocked.shape
    # The ring's cells in order around the box, corners included: top row left to right,
    # right column down, bottom row right to left, left column up.
    n = 0
    for j in range(c - 1, c + w + 1):
        ring[0, n], ring[1, n] = r - 1, j
        n += 1
    for i in range(r, r + h):
        ring[0, n], ring[1, n] = i, c + w
        n += 1
    for j in range(c + w, c - 2, -1):
        ring[0, n], ring[1, n] = r + h, j
        n += 1
    for i in range(r + h - 1, r - 1, -1):
        ring[0, n], ring[1, n] = i, c - 1
        n += 1
    # Going round, consecutive ring cells are 4-adjacent (and the last joins the first), so
    # the free ring cells fall into runs; the box's free neighbours are connected through
    # the ring if they all lie in one run. A corner touches no side of the box.
    runs = 0
    first_run = -1
    last_run = -1
    run = -1
    in_run = False
    for q in range(n):
        i, j = ring[0, q], ring[1, q]
        free = 0 <= i < n_rows and 0 <= j < n_cols and _free_cell(blocked, i, j, by_class)
        if free:
            if not in_run:
                run += 1
                in_run = True
            corner = (i == r - 1 or i == r + h) and (j == c - 1 or j == c + w)
            if not corner:
                if first_run < 0:
                    first_run = run
                if run != last_run:
                    runs += 1
                    last_run = run
        else:
            in_run = False
    if runs <= 1:
        return True
    # The ring closes: a run through its start (free first and last cells) is one run.
    i0, j0, i1, j1 = ring[0, 0], ring[1, 0], ring[0, n - 1], ring[1, n - 1]
    free0 = 0 <= i0 < n_rows and 0 <= j0 < n_cols and _free_cell(blocked, i0, j0, by_class)
    free1 = 0 <= i1 < n_rows and 0 <= j1 < n_cols and _free_cell(blocked, i1, j1, by_class)
    return runs == 2 and free0 and free1 and first_run == 0 and last_run == run


@njit
def _box_free(covered, keep_clear, r, c, h, w) -> bool:
    for i in range(r, r + h):
        for j in range(c, c + w):
            if covered[i, j] or keep_clear[i, j]:
                return False
    return True


@njit
def rubble_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    covered: np.ndarray,
    blocked: np.ndarray,
    keep_clear: np.ndarray,
    hall_entries: np.ndarray,
    row0: int,
    col0: int,
    p: int,
    target: int,
    nc_target: int,
    nc_cdf: np.ndarray,
    nc_kinds: np.ndarray,
    consts: np.ndarray,
    colours: np.ndarray,
    out_cells: np.ndarray,
    out_heights: np.ndarray,
) -> int:
    """Steps (c) and (d) of ``_place_rubble`` (see its reference code); returns the number of
    objects written to ``out_cells`` (``kind, row0, col0, row1, col1``) and ``out_heights``."""
    bg = rng.bit_generator
    n_rows, n_cols = covered.shape
    n_covered = 0
    for i in range(n_rows):
        for j in range(n_cols):
            if covered[i, j]:
                n_covered += 1
    n_out = 0
    stack = np.empty(n_rows * n_cols, dtype=np.int64)
    passable = np.empty((n_rows, n_cols), dtype=np.bool_)
    seeds = np.empty((n_rows, n_cols), dtype=np.bool_)
    ring = np.empty((2, 2 * (n_rows + n_cols) + 8), dtype=np.int64)
    connected = -1  # whether every free cell is connected to a hall entry (-1: not known)
    for _ in range(80):
        if n_covered >= nc_target:
            break
        u = next_double(bg)  # rng.choice(3, p=weights): one uniform against the cdf
        pick = 0
        for k in range(nc_cdf.shape[0]):
            if nc_cdf[k] <= u:
                pick = k + 1
        kind = nc_kinds[pick]
        if kind == _KIND_NC:
            h = _randint(bg, 2, 5)
            w = _randint(bg, 2, 5)
            height_m = _uniform(bg, 0.6, 1.4)
        elif kind == _KIND_WALL:
            length = _randint(bg, 2, 7)
            if next_double(bg) < 0.5:
                h, w = 1, length
            else:
                h, w = length, 1
            height_m = _uniform(bg, 1.0, 2.0)
        else:
            a = _randint(bg, 1, 3)
            b = _randint(bg, 2, 5)
            if next_double(bg) < 0.5:
                h, w = a, b
            else:
                h, w = b, a
            height_m = _uniform(bg, 0.5, 0.9)
        if h > n_rows or w > n_cols or n_covered + h * w > target:
            continue
        r = _randint(bg, 0, n_rows - h + 1)
        c = _randint(bg, 0, n_cols - w + 1)
        if not _box_free(covered, keep_clear, r, c, h, w):
            continue
        # The reference's test: every free cell still 4-connected to a hall entry with the
        # box blocked. While every free cell is connected (checked once, then kept by each
        # object accepted), the free cells around the box connected to each other around
        # it suffice (a path through the box goes round it); otherwise the whole fill.
        if connected < 0:
            for i in range(n_rows):
                for j in range(n_cols):
                    passable[i, j] = not blocked[i, j]
                    seeds[i, j] = hall_entries[i, j] and passable[i, j]
            connected = 1 if _all_reach(passable, seeds, stack) else 0
        if connected == 1 and _ring_connected(blocked, r, c, h, w, ring):
            pass
        else:
            for i in range(n_rows):
                for j in range(n_cols):
                    inside = r <= i < r + h and c <= j < c + w
                    free = not (blocked[i, j] or inside)
                    passable[i, j] = free
                    seeds[i, j] = hall_entries[i, j] and free
            if not _all_reach(passable, seeds, stack):
                continue
            connected = 1
        n_out = _add(
            rng,
            heightmap_m,
            albedo,
            covered,
            blocked,
            kind,
            r,
            c,
            h,
            w,
            height_m,
            row0,
            col0,
            p,
            consts,
            colours,
            out_cells,
            out_heights,
            n_out,
        )
        n_covered += h * w
    for _ in range(120):
        left = target - n_covered
        if left < 4:
            break
        h = _randint(bg, 1, 4)
        w = _randint(bg, 1, 5)
        if h > n_rows or w > n_cols or h * w > left:
            continue
        r = _randint(bg, 0, n_rows - h + 1)
        c = _randint(bg, 0, n_cols - w + 1)
        if not _box_free(covered, keep_clear, r, c, h, w):
            continue
        height_m = _uniform(bg, 0.12, 0.30)
        n_out = _add(
            rng,
            heightmap_m,
            albedo,
            covered,
            blocked,
            _KIND_CLIMB,
            r,
            c,
            h,
            w,
            height_m,
            row0,
            col0,
            p,
            consts,
            colours,
            out_cells,
            out_heights,
            n_out,
        )
        n_covered += h * w
    return n_out


@njit
def render_victim_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    py: np.ndarray,
    px: np.ndarray,
    hz: np.ndarray,
    part: np.ndarray,
    n_cover: int,
    skin_rgb: np.ndarray,
    cloth_rgbs: np.ndarray,
    concrete_rgb: np.ndarray,
    cover_raise_m: np.float32,
    visible: np.ndarray,
) -> int:
    """:func:`usarteam.scene.render.render_victim` on the body's samples (its draws, its
    writes); the visible skin samples' indices go to ``visible``, their number is returned."""
    bg = rng.bit_generator
    n = py.shape[0]
    for k in range(n):
        b = np.float64(heightmap_m[py[k], px[k]])
        heightmap_m[py[k], px[k]] = max(b, b + hz[k])
    n_skin = 0
    for k in range(n):
        if part[k] == 1:
            n_skin += 1
    skin_scale = _uniform(bg, 0.85, 1.04)
    cloth = _randint(bg, 0, cloth_rgbs.shape[0])
    # The reference's batches of colour deltas ([skin samples, 3], then [cloth samples,
    # 3]), drawn one by one in their (C) order.
    s = pcg64.bg_load(bg)  # (the batches on the bit generator's registers)
    for k in range(n):
        if part[k] == 1:
            for ch in range(3):
                d, s = _randint_s(s, -5, 6)
                v = np.rint(skin_rgb[ch] * skin_scale) + d
                albedo[py[k], px[k], ch] = np.uint8(min(max(v, 0.0), 255.0))
    for k in range(n):
        if part[k] != 1:
            for ch in range(3):
                d, s = _randint_s(s, -6, 7)
                v = np.rint(cloth_rgbs[cloth, ch] * 1.0) + d
                albedo[py[k], px[k], ch] = np.uint8(min(max(v, 0.0), 255.0))
    pcg64.bg_store(bg, s)
    skin_idx = np.empty(n_skin, dtype=np.int64)
    j = 0
    for k in range(n):
        if part[k] == 1:
            skin_idx[j] = k
            j += 1
    # rng.permutation(skin_idx): numpy's (and numba's) shuffle of a copy, Fisher-Yates with
    # random_interval draws, here in place on the bit generator (skin_idx is this call's).
    for i in range(n_skin - 1, 0, -1):
        j = np.intp(random_interval(bg, i))
        if i != j:
            t = skin_idx[j]
            skin_idx[j] = skin_idx[i]
            skin_idx[i] = t
    covered = skin_idx[:n_cover]
    keep = part == 1
    if covered.shape[0] > 0:
        for c in covered:
            heightmap_m[py[c], px[c]] = heightmap_m[py[c], px[c]] + cover_raise_m
        for i in range(covered.shape[0]):  # the batch of greys, drawn one by one
            c = covered[i]
            grey = _randint(bg, -14, 15)
            for ch in range(3):
                albedo[py[c], px[c], ch] = min(max(concrete_rgb[ch] + grey, 0), 255)
            keep[c] = False
    m = 0
    for k in range(n):
        if keep[k]:
            visible[m] = k
            m += 1
    return m


@njit
def reach_all_kernel(terrain: np.ndarray, hall_entries: np.ndarray, reach: np.ndarray) -> bool:
    """``reach`` = traversable cells (OPEN or CLIMBABLE) 4-connected to a traversable hall
    entry; returns whether that is every traversable cell (``_victim_ok``'s first test)."""
    n_rows, n_cols = terrain.shape
    passable = np.empty((n_rows, n_cols), dtype=np.bool_)
    seeds = np.empty((n_rows, n_cols), dtype=np.bool_)
    stack = np.empty(n_rows * n_cols, dtype=np.int64)
    return _reach_classes(terrain, hall_entries, reach, passable, seeds, stack)


@njit
def _reach_classes(
    terrain: np.ndarray,
    hall_entries: np.ndarray,
    reach: np.ndarray,
    passable: np.ndarray,
    seeds: np.ndarray,
    stack: np.ndarray,
) -> bool:
    """:func:`reach_all_kernel` with its scratch (``passable``, ``seeds``, ``stack``) given."""
    n_rows, n_cols = terrain.shape
    for i in range(n_rows):
        for j in range(n_cols):
            t = terrain[i, j]
            passable[i, j] = t == 1 or t == 2
            seeds[i, j] = passable[i, j] and hall_entries[i, j]
    return _flood_fill(passable, seeds, stack, reach)


@njit
def _body_kept(terrain: np.ndarray, r: int, c: int, fr: int, fc: int, ring: np.ndarray) -> bool:
    """Whether every traversable cell is still 4-connected to a traversable hall entry after
    a body on the two adjacent cells ``(r, c)``, ``(fr, fc)`` changed their classes alone,
    given that every traversable cell was connected before and neither cell is a hall entry:
    the traversable cells around the pair connected around it (:func:`_ring_connected`; a
    path through the pair goes round it) and each traversable cell of the pair next to a
    traversable cell outside it, directly or through the other. False: not shown (the flood
    fill decides)."""
    n_rows, n_cols = terrain.shape
    br0, bc0 = min(r, fr), min(c, fc)
    bh, bw = max(r, fr) - br0 + 1, max(c, fc) - bc0 + 1
    if bh * bw != 2 or not _ring_connected(terrain, br0, bc0, bh, bw, ring, True):
        return False
    n0 = False  # cell (r, c) has a traversable neighbour outside the pair
    n1 = False  # and (fr, fc)
    for q in range(2):
        a, b = (r, c) if q == 0 else (fr, fc)
        for k4 in range(4):
            nr = a + (0 if k4 < 2 else (1 if k4 == 2 else -1))
            nc = b + ((1 if k4 == 0 else -1) if k4 < 2 else 0)
            inside = (nr == r and nc == c) or (nr == fr and nc == fc)
            if (
                not inside
                and 0 <= nr < n_rows
                and 0 <= nc < n_cols
                and _free_cell(terrain, nr, nc, True)
            ):
                if q == 0:
                    n0 = True
                else:
                    n1 = True
    t0 = _free_cell(terrain, r, c, True)
    t1 = _free_cell(terrain, fr, fc, True)
    linked = (n0 and t0) or (n1 and t1)  # the pair reaches outside
    return (not t0 or n0 or (t1 and linked)) and (not t1 or n1 or (t0 and linked))


@njit
def render_unit_piles_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    cells: np.ndarray,
    heights_m: np.ndarray,
    p: int,
    consts: np.ndarray,
    colours: np.ndarray,
) -> None:
    """:func:`usarteam.scene.render.render_unit_piles` (its draws, its writes)."""
    bg = rng.bit_generator
    k = cells.shape[0]
    noise = rng.uniform(-0.01, 0.01, size=(k, p, p))
    # Then the batch of colour deltas [k, p, p], drawn one by one in its (C) order (on the
    # bit generator's registers).
    s = pcg64.bg_load(bg)
    for n in range(k):
        cap = max(heights_m[n], consts[5])
        r0, c0 = cells[n, 0] * p, cells[n, 1] * p
        for i in range(p):
            for j in range(p):
                d = float(min(min(i, p - 1 - i), min(j, p - 1 - j)))
                rise = consts[0] * (d + 0.5) * consts[2]
                v = consts[3] + rise + noise[n, i, j]
                v = math.ceil(v / consts[4]) * consts[4]
                v = min(v, cap)
                delta, s = _randint_s(s, -14, 15)
                if v >= heightmap_m[r0 + i, c0 + j]:
                    heightmap_m[r0 + i, c0 + j] = v
                    for ch in range(3):
                        albedo[r0 + i, c0 + j, ch] = min(max(colours[0, ch] + delta, 0), 255)
    pcg64.bg_store(bg, s)


@njit
def _mean_f32(heightmap_m: np.ndarray, r0: int, c0: int, p: int) -> np.float32:
    """numpy's float32 ``mean`` of the ``p x p`` block at ``(r0, c0)``: its pairwise sum
    (for up to 128 values: eight running sums, combined pairwise, then the remainder), divided
    by the count."""
    n = p * p
    if n < 8:
        res = np.float32(0.0)
        for i in range(n):
            res = np.float32(res + heightmap_m[r0 + i // p, c0 + i % p])
        return np.float32(res / np.float32(n))
    r = np.empty(8, dtype=np.float32)
    for j in range(8):
        r[j] = heightmap_m[r0 + j // p, c0 + j % p]
    i = 8
    while i < n - (n % 8):
        for j in range(8):
            r[j] = np.float32(r[j] + heightmap_m[r0 + (i + j) // p, c0 + (i + j) % p])
        i += 8
    res = np.float32(
        np.float32(np.float32(r[0] + r[1]) + np.float32(r[2] + r[3]))
        + np.float32(np.float32(r[4] + r[5]) + np.float32(r[6] + r[7]))
    )
    while i < n:
        res = np.float32(res + heightmap_m[r0 + i // p, c0 + i % p])
        i += 1
    return np.float32(res / np.float32(n))


_SELECT_FIRST = 8
"""Viewpoints taken nearest first by selection before the rest are sorted: the first few
usually see the skin, and a selection of those costs less than sorting them all."""


@njit
def skin_visible_kernel(
    heightmap_m: np.ndarray,
    viewpoint_mask: np.ndarray,
    mr0: int,
    mc0: int,
    skin_px: np.ndarray,
    p: int,
    cell_size_m: float,
    camera_height_m: float,
    max_range_m: float,
    clearance_m: float,
    n_steps: int,
) -> bool:
    """:func:`usarteam.scene.visibility.skin_visible` (``p * p <= 128``): the same targets,
    viewpoint order (nearest first, stable), cell means and per-ray arithmetic, stopping at
    the first viewpoint that sees a target (the reference's chunks give the same answer).

    ``viewpoint_mask`` is the window of the canvas's mask whose first cell is ``(mr0, mc0)``
    (``0, 0``: the whole mask; the canvas's mask is false outside the window): the same
    viewpoints in the same (row-major) order. The nearest viewpoints come by selection (the
    least distance, the first of equals: the stable order) until one sees the skin, the
    rest, if needed, by the stable sort."""
    k = skin_px.shape[0]
    sample_m = cell_size_m / p
    tw = np.empty((3, k))
    sr = 0.0
    sc = 0.0
    for i in range(k):
        tw[0, i] = (skin_px[i, 1] + 0.5) * sample_m
        tw[1, i] = (skin_px[i, 0] + 0.5) * sample_m
        tw[2, i] = heightmap_m[skin_px[i, 0], skin_px[i, 1]]
        sr += skin_px[i, 0]  # integers: exact in any order
        sc += skin_px[i, 1]
    cr = sr / k / p
    cc_ = sc / k / p
    rows, cols = viewpoint_mask.shape
    n_vp = 0
    for r in range(rows):
        for c in range(cols):
            if viewpoint_mask[r, c]:
                n_vp += 1
    vw = np.empty((3, n_vp), dtype=np.int64)  # row, col, taken
    near = np.empty(n_vp)
    m = 0
    for r in range(rows):
        for c in range(cols):
            if viewpoint_mask[r, c]:
                d = math.hypot(mr0 + r + 0.5 - cr, mc0 + c + 0.5 - cc_) * cell_size_m
                if d <= max_range_m + cell_size_m:
                    vw[0, m] = mr0 + r
                    vw[1, m] = mc0 + c
                    vw[2, m] = 0
                    near[m] = d
                    m += 1
    if m == 0:
        return False
    order = np.empty(0, dtype=np.int64)
    h_px, w_px = heightmap_m.shape
    for q in range(m):
        if q < _SELECT_FIRST:
            best = -1
            for e in range(m):
                if vw[2, e] == 0 and (best < 0 or near[e] < near[best]):
                    best = e
            vw[2, best] = 1
        else:
            if q == _SELECT_FIRST:
                order = np.argsort(near[:m], kind="mergesort")  # stable, as the reference's
            best = order[q]
        r = vw[0, best]
        c = vw[1, best]
        cx = (c + 0.5) * cell_size_m
        cy = (r + 0.5) * cell_size_m
        cz = np.float64(_mean_f32(heightmap_m, r * p, c * p, p)) + camera_height_m
        for t in range(k):
            dx = tw[0, t] - cx
            dy = tw[1, t] - cy
            dm = math.hypot(dx, dy)
            if not dm <= max_range_m:
                continue
            dz = tw[2, t] - cz
            blocked = False
            for s in range(1, n_steps):
                fs = s / n_steps
                x = cx + dx * fs
                y = cy + dy * fs
                z = cz + dz * fs
                iy = min(max(int(y / sample_m), 0), h_px - 1)
                ix = min(max(int(x / sample_m), 0), w_px - 1)
                if heightmap_m[iy, ix] > z + 1e-6 and not (dm * (1.0 - fs) < clearance_m):
                    blocked = True
                    break
            if not blocked:
                return True
    return False


@njit
def reachable_kernel(passable: np.ndarray, seeds: np.ndarray, reach: np.ndarray) -> None:
    """:func:`usarteam.scene.traversability.reachable_from` into ``reach``: the passable
    cells 4-connected to a passable seed (a flood fill: the same cells as the labelling)."""
    _flood_fill(passable, seeds, np.empty(passable.size, dtype=np.int64), reach)


@njit
def regions_kernel(
    terrain: np.ndarray,
    region: np.ndarray,
    rects: np.ndarray,
    hall_row0: int,
    hall_col0: int,
    hall_row1: int,
    hall_col1: int,
    doors: np.ndarray,
    width: int,
    accessible: np.ndarray,
) -> int:
    """A generated canvas's region ids and accessible cells after :func:`generate_kernel`,
    in one call: ``region`` (the structural walls' ``-1``) gets sub-scene ``i`` over
    ``rects[i]`` (``int64 [n, 4]`` row0, col0, row1, col1), the hall ``n`` over its box, and
    each doorway of ``doors`` (``int64 [k, 4]`` sub-scene, row, col, into the hall; ``width``
    cells) the sub-scene it opens, in that order (``generator._doorway_regions``'s);
    ``accessible`` gets the traversable cells 4-connected to a hall cell
    (:func:`reachable_kernel` of ``traversable(terrain)`` from the hall). Returns the number
    of traversable cells of the regions that are not accessible
    (``generator._check_connected``'s lost cells)."""
    n = rects.shape[0]
    for i in range(n):
        region[rects[i, 0] : rects[i, 2], rects[i, 1] : rects[i, 3]] = i
    region[hall_row0:hall_row1, hall_col0:hall_col1] = n
    for d in range(doors.shape[0]):
        i, r, c = doors[d, 0], doors[d, 1], doors[d, 2]
        if doors[d, 3]:
            region[r, c : c + width] = i
        else:
            region[r : r + width, c] = i
    n_rows, n_cols = terrain.shape
    passable = np.empty((n_rows, n_cols), dtype=np.bool_)
    seeds = np.zeros((n_rows, n_cols), dtype=np.bool_)
    for r in range(n_rows):
        for c in range(n_cols):
            t = terrain[r, c]
            passable[r, c] = t in (_CLASS_OPEN, _CLASS_CLIMBABLE)
    seeds[hall_row0:hall_row1, hall_col0:hall_col1] = True
    _flood_fill(passable, seeds, np.empty(passable.size, dtype=np.int64), accessible)
    lost = 0
    for r in range(n_rows):
        for c in range(n_cols):
            if passable[r, c] and not accessible[r, c] and region[r, c] >= 0:
                lost += 1
    return lost


@njit
def grey_texture_kernel(rng, albedo: np.ndarray, levels: np.ndarray, noise: int) -> None:
    """:func:`usarteam.scene.render._grey_texture` written into ``albedo [h, w, 3]`` (a view):
    one batch of ``integers(-noise, noise + 1)`` in C order (drawn one by one), each
    sample's colour looked up."""
    bg = rng.bit_generator
    h, w = albedo.shape[0], albedo.shape[1]
    s = pcg64.bg_load(bg)  # (the batch on the bit generator's registers)
    for i in range(h):
        for j in range(w):
            k, s = _randint_s(s, -noise, noise + 1)
            k += noise
            for ch in range(3):
                albedo[i, j, ch] = levels[k, ch]
    pcg64.bg_store(bg, s)


@njit
def step_kernel(z: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """``(z - plane).max(-1) - (z - plane).min(-1)`` as float32 (``cell_surface_stats``'s
    step; max and min are exact, so their order does not matter)."""
    rows, cols, n = z.shape
    out = np.empty((rows, cols), dtype=np.float32)
    for i in range(rows):
        for j in range(cols):
            r = z[i, j, 0] - plane[i, j, 0]
            mx = r
            mn = r
            for k in range(1, n):
                r = z[i, j, k] - plane[i, j, k]
                if r > mx:
                    mx = r
                if r < mn:
                    mn = r
            out[i, j] = mx - mn
    return out


@njit
def terrain_kernel(
    heightmap_m: np.ndarray,
    r0: int,
    c0: int,
    rows: int,
    cols: int,
    p: int,
    proj: np.ndarray,
    design: np.ndarray,
    sample_m: float,
    thresholds: np.ndarray,
    out: np.ndarray,
    known: np.ndarray | None = None,
) -> None:
    """:func:`usarteam.scene.traversability.ground_truth_terrain` of the ``rows x cols``
    cells whose first sample is ``(r0, c0)`` of ``heightmap_m`` (no copy of the block): the
    plane fit's coefficients as sums in sample order (not OpenBLAS's ``matmul``: the last
    bits of a fit may differ, the classes are checked equal on generated scenes), the step,
    slope and height rounded to float32 and compared with the float32 thresholds
    (``open_slope, open_step, climb_slope, climb_step, climb_height``), as numpy compares a
    float32 array with a Python float. ``known`` (``bool [rows, cols]``): cells left as
    they are in ``out``."""
    deg = 180.0 / math.pi
    # A level cell (every sample the same height: floors, structural walls) has the class
    # of its height alone: the classes of the last four heights computed are kept (in
    # scalars: no allocation per call) and handed out again for the next level cells of
    # those heights (the same operations on the same inputs give the same class; a signed
    # zero gives the class of zero; a height is kept once, so the slots hold distinct ones).
    lh0 = lh1 = lh2 = lh3 = np.nan
    lc0 = lc1 = lc2 = lc3 = np.uint8(0)
    n_level = 0
    for i in range(rows):
        for j in range(cols):
            if known is not None and known[i, j]:
                continue
            y, x = r0 + i * p, c0 + j * p
            z0 = np.float64(heightmap_m[y, x])
            level = True
            for ii in range(p):
                for jj in range(p):
                    if np.float64(heightmap_m[y + ii, x + jj]) != z0:
                        level = False
                        break
                if not level:
                    break
            if level:
                if z0 == lh0:
                    out[i, j] = lc0
                    continue
                if z0 == lh1:
                    out[i, j] = lc1
                    continue
                if z0 == lh2:
                    out[i, j] = lc2
                    continue
                if z0 == lh3:
                    out[i, j] = lc3
                    continue
            a = 0.0
            b = 0.0
            c = 0.0
            k = 0
            for ii in range(p):  # the samples read in place, in sample order
                for jj in range(p):
                    v = np.float64(heightmap_m[y + ii, x + jj])
                    a += v * proj[k, 0]
                    b += v * proj[k, 1]
                    c += v * proj[k, 2]
                    k += 1
            r = z0 - (a * design[0, 0] + b * design[0, 1] + c * design[0, 2])
            mx = r
            mn = r
            k = 0
            for ii in range(p):
                for jj in range(p):
                    v = np.float64(heightmap_m[y + ii, x + jj])
                    r = v - (a * design[k, 0] + b * design[k, 1] + c * design[k, 2])
                    k += 1
                    if r > mx:
                        mx = r
                    if r < mn:
                        mn = r
            step = np.float32(mx - mn)
            if a == 0.0 and b == 0.0:  # a level cell (atan(0) is 0)
                slope = np.float32(0.0)
            else:
                slope = np.float32(math.atan(math.hypot(a, b) / sample_m) * deg)
            height = np.float32(c)
            cls = np.uint8(2)  # CLIMBABLE
            if slope <= thresholds[0] and step <= thresholds[1] and height <= thresholds[1]:
                cls = np.uint8(1)  # OPEN
            if slope > thresholds[2] or step > thresholds[3] or height > thresholds[4]:
                cls = np.uint8(3)  # NON_CLIMBABLE
            out[i, j] = cls
            if level:
                slot = n_level % 4
                if slot == 0:
                    lh0, lc0 = z0, cls
                elif slot == 1:
                    lh1, lc1 = z0, cls
                elif slot == 2:
                    lh2, lc2 = z0, cls
                else:
                    lh3, lc3 = z0, cls
                n_level += 1


@njit
def place_victims_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    covered: np.ndarray,
    keep_clear: np.ndarray,
    occupied: np.ndarray,
    hall_entries: np.ndarray,
    geometry: np.ndarray,
    fit: np.ndarray,
    thresholds: np.ndarray,
    views: np.ndarray,
    headings: np.ndarray,
    templates: np.ndarray,
    t_hz: np.ndarray,
    colours: np.ndarray,
    n_victims: int,
    out: np.ndarray,
    terrain: np.ndarray,
    fit_terrain: bool,
) -> int:
    """``n_victims`` calls of :func:`usarteam.scene.generator._place_victim` (stopping at
    the first that fails, as ``all()`` does): per victim the free cells from the ground
    truth, then up to 40 tries of a cell, heading and cover (the same draws), the body
    rendered (:func:`render_victim_kernel`), :func:`usarteam.scene.generator._victim_ok`'s
    tests (:func:`terrain_kernel`, the flood fill, an accessible neighbour,
    :func:`skin_visible_kernel`) and the sub-scene's samples put back on a failed try.

    Arguments are packed to keep the call cheap (see
    :func:`usarteam.scene.generator._place_victims_jit`): ``geometry`` ``int64 [row0, col0,
    row1, col1, canvas rows, canvas cols, p, n_skin, max_cover]``; ``fit`` ``[p*p, 6]`` the
    plane fit's projection and design; ``views`` ``[sample_m, cell_size_m, camera height,
    range, clearance, ray steps, cover raise]``; ``headings`` ``int64 [4, 3]`` (heading, row
    and col step); ``templates`` ``int64 [offsets | rows, cols, parts]`` and ``t_hz`` the
    bodies per heading; ``colours`` skin, concrete, then the cloths. Writes ``(row, col,
    heading, cover count)`` (local cells) of each victim placed to ``out`` and returns how
    many were placed. ``terrain`` (``uint8 [rows, cols]``) holds the sub-scene's classes as
    its samples stand (``fit_terrain``: fitted first): a try changes the samples of the
    body's cells only (their bounding box), so only those cells are fitted again, and put
    back with the samples when the try fails; afterwards it holds the classes with the
    victims placed.
    """
    bg = rng.bit_generator
    row0, col0, row1, col1 = geometry[0], geometry[1], geometry[2], geometry[3]
    p = geometry[6]
    n_skin_count, max_cover = geometry[7], geometry[8]
    rows, cols = row1 - row0, col1 - col0
    pr0, pc0 = row0 * p, col0 * p
    n = p * p
    proj = fit[:n, 0:3]
    design = fit[:n, 3:6]
    sample_m = views[0]
    cell_size_m, cam_h, max_range, clearance = views[1], views[2], views[3], views[4]
    n_steps = np.int64(views[5])
    cover_raise = np.float32(views[6])
    if fit_terrain:
        terrain_kernel(
            heightmap_m, pr0, pc0, rows, cols, p, proj, design, sample_m, thresholds, terrain
        )
    skin_rgb = colours[0, :3].copy()
    concrete = np.empty(3, dtype=np.int64)
    for ch in range(3):
        concrete[ch] = np.int64(colours[1, ch])
    cloth = colours[2:, :3].copy()
    reach = np.empty((rows, cols), dtype=np.bool_)
    free = np.empty((rows, cols), dtype=np.bool_)
    cand = np.empty(rows * cols, dtype=np.int64)
    passable = np.empty((rows, cols), dtype=np.bool_)
    seeds = np.empty((rows, cols), dtype=np.bool_)
    stack = np.empty(rows * cols, dtype=np.int64)
    ring = np.empty((2, 2 * (rows + cols) + 8), dtype=np.int64)
    # Whether every traversable cell is connected to a hall entry (-1: not known): a flood
    # fill once, then kept by every victim placed; while it holds, a try's two cells are
    # checked locally (_body_kept) before the whole fill.
    connected = -1
    hm0 = np.empty((2 * p, 2 * p), dtype=np.float32)
    al0 = np.empty((2 * p, 2 * p, 3), dtype=np.uint8)
    saved = np.empty((2, 2), dtype=np.uint8)
    placed = 0
    for _v in range(n_victims):
        n_cand = 0
        for i in range(rows):
            for j in range(cols):
                f = terrain[i, j] == 1 and not (covered[i, j] or keep_clear[i, j] or occupied[i, j])
                free[i, j] = f
                if f:
                    cand[n_cand] = i * cols + j
                    n_cand += 1
        if n_cand == 0:
            return placed
        ok = False
        for _try in range(40):
            r, c = divmod(cand[_randint(bg, 0, n_cand)], cols)
            h = _randint(bg, 0, headings.shape[0])
            k_cover = _randint(bg, 0, max_cover + 1)
            heading, dr, dc = headings[h, 0], headings[h, 1], headings[h, 2]
            fr, fc = r - dr, c - dc
            if not (0 <= fr < rows and 0 <= fc < cols) or not free[fr, fc]:
                continue
            br0, bc0 = min(r, fr), min(c, fc)
            bh, bw = max(r, fr) - br0 + 1, max(c, fc) - bc0 + 1
            if connected < 0:  # the classes before the try
                ok_all = _reach_classes(terrain, hall_entries, reach, passable, seeds, stack)
                connected = 1 if ok_all else 0
            y0, x0 = pr0 + br0 * p, pc0 + bc0 * p
            for i in range(bh * p):
                for j in range(bw * p):
                    hm0[i, j] = heightmap_m[y0 + i, x0 + j]
                    for ch in range(3):
                        al0[i, j, ch] = albedo[y0 + i, x0 + j, ch]
            for i in range(bh):
                for j in range(bw):
                    saved[i, j] = terrain[br0 + i, bc0 + j]
            a, b = templates[h, 0], templates[h + 1, 0]
            m_body = b - a
            sy = (row0 + min(r, fr)) * p
            sx = (col0 + min(c, fc)) * p
            py = np.empty(m_body, dtype=np.int64)
            px = np.empty(m_body, dtype=np.int64)
            hz = np.empty(m_body)
            part = np.empty(m_body, dtype=np.int8)
            n_skin_t = 0
            for q in range(m_body):
                py[q] = templates[a + q, 1] + sy
                px[q] = templates[a + q, 2] + sx
                part[q] = templates[a + q, 3]
                hz[q] = t_hz[a + q]
                if part[q] == 1:
                    n_skin_t += 1
            n_cover = np.int64(np.rint(k_cover / n_skin_count * n_skin_t))
            visible = np.empty(n_skin_t, dtype=np.int64)
            m = render_victim_kernel(
                rng,
                heightmap_m,
                albedo,
                py,
                px,
                hz,
                part,
                n_cover,
                skin_rgb,
                cloth,
                concrete,
                cover_raise,
                visible,
            )
            # _victim_ok: nothing cut off, an accessible neighbour, the skin seen from one.
            good = False
            terrain_kernel(
                heightmap_m,
                y0,
                x0,
                bh,
                bw,
                p,
                proj,
                design,
                sample_m,
                thresholds,
                terrain[br0 : br0 + bh, bc0 : bc0 + bw],
            )
            if connected == 1 and _body_kept(terrain, r, c, fr, fc, ring):
                for i in range(rows):  # every traversable cell reached
                    for j in range(cols):
                        reach[i, j] = _free_cell(terrain, i, j, True)
                all_reached = True
            else:
                all_reached = _reach_classes(terrain, hall_entries, reach, passable, seeds, stack)
            if all_reached:
                for q in range(8):
                    br, bc = (r, c) if q < 4 else (fr, fc)
                    k4 = q % 4
                    nr = br + (0 if k4 < 2 else (1 if k4 == 2 else -1))
                    nc = bc + ((1 if k4 == 0 else -1) if k4 < 2 else 0)
                    if (nr == r and nc == c) or (nr == fr and nc == fc):
                        continue
                    if 0 <= nr < rows and 0 <= nc < cols and reach[nr, nc]:
                        good = True
                        break
            if good:
                good = False
                if m > 0:
                    skin = np.empty((m, 2), dtype=np.int64)
                    for q in range(m):
                        skin[q, 0] = py[visible[q]]
                        skin[q, 1] = px[visible[q]]
                    good = skin_visible_kernel(
                        heightmap_m,
                        reach,
                        row0,
                        col0,
                        skin,
                        p,
                        cell_size_m,
                        cam_h,
                        max_range,
                        clearance,
                        n_steps,
                    )
            if good:
                connected = 1  # this try's fill (or check) reached every traversable cell
                out[placed, 0] = r
                out[placed, 1] = c
                out[placed, 2] = heading
                out[placed, 3] = k_cover
                placed += 1
                for br, bc in ((r, c), (fr, fc)):
                    for i in range(max(0, br - 1), min(rows, br + 2)):
                        for j in range(max(0, bc - 1), min(cols, bc + 2)):
                            occupied[i, j] = True
                ok = True
                break
            for i in range(bh * p):
                for j in range(bw * p):
                    heightmap_m[y0 + i, x0 + j] = hm0[i, j]
                    for ch in range(3):
                        albedo[y0 + i, x0 + j, ch] = al0[i, j, ch]
            for i in range(bh):
                for j in range(bw):
                    terrain[br0 + i, bc0 + j] = saved[i, j]
        if not ok:
            return placed
    return placed


@njit
def place_distractors_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    covered: np.ndarray,
    keep_clear: np.ndarray,
    occupied: np.ndarray,
    geometry: np.ndarray,
    fit: np.ndarray,
    thresholds: np.ndarray,
    sample_m: float,
    sizes: np.ndarray,
    colours: np.ndarray,
    heights: np.ndarray,
    n_distractors: int,
    out: np.ndarray,
    terrain: np.ndarray,
    fit_terrain: bool,
) -> int:
    """``n_distractors`` calls of :func:`usarteam.scene.generator._place_distractor` with
    :func:`usarteam.scene.render.render_distractor` (the same draws and writes): per
    distractor the free floor cells from the ground truth (none: skipped), a cell, a kind,
    the plank's orientation, the offset in the cell, the raise and the tinted texture.

    ``geometry`` ``int64 [row0, col0, row1, col1, p]``; ``sizes`` ``int64 [plank long side,
    plank short side, sheet side]`` in samples; ``colours`` ``[2, 3]`` and ``heights``
    ``float32 [2]`` by kind (wood, cardboard). Writes ``(row, col, kind)`` (local cells) to
    ``out``; returns how many were placed. ``terrain`` (``uint8 [rows, cols]``) holds the
    sub-scene's classes as its samples stand (``fit_terrain``: fitted first), then of the
    one cell each distractor changes."""
    bg = rng.bit_generator
    row0, col0, row1, col1, p = geometry[0], geometry[1], geometry[2], geometry[3], geometry[4]
    rows, cols = row1 - row0, col1 - col0
    n = p * p
    proj = fit[:n, 0:3]
    design = fit[:n, 3:6]
    if fit_terrain:
        terrain_kernel(
            heightmap_m,
            row0 * p,
            col0 * p,
            rows,
            cols,
            p,
            proj,
            design,
            sample_m,
            thresholds,
            terrain,
        )
    cand = np.empty(rows * cols, dtype=np.int64)
    placed = 0
    for _d in range(n_distractors):
        n_cand = 0
        for i in range(rows):
            for j in range(cols):
                if terrain[i, j] == 1 and not (covered[i, j] or keep_clear[i, j] or occupied[i, j]):
                    cand[n_cand] = i * cols + j
                    n_cand += 1
        if n_cand == 0:
            continue
        r, c = divmod(cand[_randint(bg, 0, n_cand)], cols)
        kind = _randint(bg, 0, 2)
        if kind == 0:
            if next_double(bg) < 0.5:
                h, w = sizes[0], sizes[1]
            else:
                h, w = sizes[1], sizes[0]
        else:
            h, w = sizes[2], sizes[2]
        oy = _randint(bg, 0, p - h + 1)
        ox = _randint(bg, 0, p - w + 1)
        y0 = (row0 + r) * p + oy
        x0 = (col0 + c) * p + ox
        for i in range(h):
            for j in range(w):
                heightmap_m[y0 + i, x0 + j] = heightmap_m[y0 + i, x0 + j] + heights[kind]
        scale = _uniform(bg, 0.92, 1.05)
        s = pcg64.bg_load(bg)  # (the batch on the bit generator's registers)
        for i in range(h):  # the batch of deltas [h, w, 3], drawn one by one in C order
            for j in range(w):
                for ch in range(3):
                    d, s = _randint_s(s, -6, 7)
                    v = np.rint(colours[kind, ch] * scale) + d
                    albedo[y0 + i, x0 + j, ch] = np.uint8(min(max(v, 0.0), 255.0))
        pcg64.bg_store(bg, s)
        out[placed, 0] = r
        out[placed, 1] = c
        out[placed, 2] = kind
        placed += 1
        occupied[r, c] = True
        terrain_kernel(
            heightmap_m,
            (row0 + r) * p,
            (col0 + c) * p,
            1,
            1,
            p,
            proj,
            design,
            sample_m,
            thresholds,
            terrain[r : r + 1, c : c + 1],
        )
    return placed


@njit
def _choice_no_replace(rng, pop: int, size: int, out: np.ndarray) -> None:
    """``rng.choice(pop, size, replace=False)`` into ``out[:size]`` (numpy's algorithm for
    ``pop <= 10000``: Floyd's sampling through a linear-probing hash set, then a shuffle of
    the sample; the same draws)."""
    bg = rng.bit_generator
    set_size = np.uint64(1.2 * size)
    mask = set_size
    for s in (1, 2, 4, 8, 16, 32):
        mask |= mask >> np.uint64(s)
    empty = np.uint64(0xFFFFFFFFFFFFFFFF)
    hash_set = np.full(np.int64(mask) + 1, empty, dtype=np.uint64)
    for j in range(pop - size, pop):
        val = np.uint64(_randint(bg, 0, j + 1))
        loc = val & mask
        while hash_set[loc] != empty and hash_set[loc] != val:
            loc = (loc + np.uint64(1)) & mask
        if hash_set[loc] == empty:
            hash_set[loc] = val
            out[j - pop + size] = np.int64(val)
        else:
            loc = np.uint64(j) & mask
            while hash_set[loc] != empty:
                loc = (loc + np.uint64(1)) & mask
            hash_set[loc] = np.uint64(j)
            out[j - pop + size] = j
    for i in range(size - 1, 0, -1):  # numpy's _shuffle_int(size, 1, ...)
        k = _randint(bg, 0, i + 1)
        t = out[k]
        out[k] = out[i]
        out[i] = t


@njit
def choice_kernel(rng, pop: int, size: int) -> np.ndarray:
    """``rng.choice(pop, size, replace=False)`` (:func:`_choice_no_replace`; for its test)."""
    out = np.empty(size, dtype=np.int64)
    _choice_no_replace(rng, pop, size, out)
    return out


@njit
def rubble_all_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    covered: np.ndarray,
    blocked: np.ndarray,
    keep_clear: np.ndarray,
    entries: np.ndarray,
    hall_entries: np.ndarray,
    geometry: np.ndarray,
    nc_cdf: np.ndarray,
    nc_kinds: np.ndarray,
    consts: np.ndarray,
    colours: np.ndarray,
    fit: np.ndarray,
    thresholds: np.ndarray,
    sample_m: float,
    out_cells: np.ndarray,
    out_heights: np.ndarray,
    terrain: np.ndarray,
) -> int:
    """:func:`usarteam.scene.generator._place_rubble` after steps (a) and (b): steps (c) and
    (d) (:func:`rubble_kernel`), the single-cell piles to the target (``rng.choice`` of the
    free cells, caps rounded as ``np.round(x, 3)``, :func:`render_unit_piles_kernel`), the
    ground-truth check and the pockets turned into obstacles, the same draws in the same
    order. ``keep_clear`` holds the entries and the reserved cells (ridges, dead ends),
    ``entries`` the entries alone. ``geometry`` ``int64 [row0, col0, p, target, nc_target,
    max_pocket_cells or -1]``. Writes the objects (``kind, row0, col0, row1, col1`` and
    height) and returns their number, or ``-1 - number`` when the attempt fails (not enough
    free cells, or too large pockets); on success ``terrain`` (``uint8 [rows, cols]``) holds
    the sub-scene's classes after the rubble (the pockets made obstacles)."""
    row0, col0, p = geometry[0], geometry[1], geometry[2]
    target, nc_target, max_pockets = geometry[3], geometry[4], geometry[5]
    n_rows, n_cols = covered.shape
    k = rubble_kernel(
        rng,
        heightmap_m,
        albedo,
        covered,
        blocked,
        keep_clear,
        hall_entries,
        row0,
        col0,
        p,
        target,
        nc_target,
        nc_cdf,
        nc_kinds,
        consts,
        colours,
        out_cells,
        out_heights,
    )
    n_covered = 0
    n_free = 0
    free = np.empty(n_rows * n_cols, dtype=np.int64)
    for i in range(n_rows):
        for j in range(n_cols):
            if covered[i, j]:
                n_covered += 1
            elif not keep_clear[i, j]:
                free[n_free] = i * n_cols + j
                n_free += 1
    left = target - n_covered
    if left > n_free:
        return -1 - k
    if left > 0:
        pick = np.empty(left, dtype=np.int64)
        _choice_no_replace(rng, n_free, left, pick)
        flat = np.sort(free[pick])
        caps = rng.uniform(0.12, 0.30, size=left)
        cells = np.empty((left, 2), dtype=np.int64)
        for q in range(left):
            r, c = divmod(flat[q], n_cols)
            caps[q] = np.rint(caps[q] * 1000.0) / 1000.0
            cells[q, 0] = row0 + r
            cells[q, 1] = col0 + c
            covered[r, c] = True
            out_cells[k, 0] = _KIND_CLIMB
            out_cells[k, 1] = row0 + r
            out_cells[k, 2] = col0 + c
            out_cells[k, 3] = row0 + r + 1
            out_cells[k, 4] = col0 + c + 1
            out_heights[k] = caps[q]
            k += 1
        render_unit_piles_kernel(rng, heightmap_m, albedo, cells, caps, p, consts, colours)
    n = p * p
    terrain_kernel(
        heightmap_m,
        row0 * p,
        col0 * p,
        n_rows,
        n_cols,
        p,
        fit[:n, 0:3],
        fit[:n, 3:6],
        sample_m,
        thresholds,
        terrain,
    )
    passable = np.empty((n_rows, n_cols), dtype=np.bool_)
    reach = np.empty((n_rows, n_cols), dtype=np.bool_)
    for i in range(n_rows):
        for j in range(n_cols):
            passable[i, j] = terrain[i, j] == 1 or terrain[i, j] == 2
    _flood_fill(passable, hall_entries, np.empty(n_rows * n_cols, dtype=np.int64), reach)
    n_pockets = 0
    for i in range(n_rows):
        for j in range(n_cols):
            if passable[i, j] and not reach[i, j]:
                n_pockets += 1
    if max_pockets >= 0 and n_pockets > max_pockets:
        return -1 - k
    for i in range(n_rows):
        for j in range(n_cols):
            if passable[i, j] and not reach[i, j]:
                k = _add(
                    rng,
                    heightmap_m,
                    albedo,
                    covered,
                    blocked,
                    _KIND_NC,
                    i,
                    j,
                    1,
                    1,
                    0.6,
                    row0,
                    col0,
                    p,
                    consts,
                    colours,
                    out_cells,
                    out_heights,
                    k,
                )
    for i in range(n_rows):  # the pockets' classes, as the piles left them
        for j in range(n_cols):
            if passable[i, j] and not reach[i, j]:
                terrain_kernel(
                    heightmap_m,
                    (row0 + i) * p,
                    (col0 + j) * p,
                    1,
                    1,
                    p,
                    fit[:n, 0:3],
                    fit[:n, 3:6],
                    sample_m,
                    thresholds,
                    terrain[i : i + 1, j : j + 1],
                )
    return k


@njit(inline=True)
def _floor_box(bg, heightmap_m, albedo, r0, r1, c0, c1, levels, noise) -> None:
    """``heightmap_m[r0:r1, c0:c1] = 0`` and a floor texture there (``paint_floor``)."""
    s = pcg64.bg_load(bg)  # (the draws on the bit generator's registers)
    for i in range(r1 - r0):  # the batch of deltas, drawn one by one in C order
        for j in range(c1 - c0):
            heightmap_m[r0 + i, c0 + j] = 0.0
            k, s = _randint_s(s, -noise, noise + 1)
            k += noise
            for ch in range(3):
                albedo[r0 + i, c0 + j, ch] = levels[k, ch]
    pcg64.bg_store(bg, s)


@njit
def carve_kernel(
    rng, heightmap_m: np.ndarray, albedo: np.ndarray, boxes: np.ndarray, levels: np.ndarray
) -> None:
    """:meth:`usarteam.scene.build.Canvas.carve_region` of every region in turn (the heights
    and the floor textures; the region ids are written by the caller): ``boxes`` ``int64
    [k, 5]`` sample rows and cols ``r0, r1, c0, c1`` and the texture ``levels`` index (``[2,
    13, 3]``: sub-scene floor, hall floor)."""
    bg = rng.bit_generator
    for b in range(boxes.shape[0]):
        _floor_box(
            bg,
            heightmap_m,
            albedo,
            boxes[b, 0],
            boxes[b, 1],
            boxes[b, 2],
            boxes[b, 3],
            levels[boxes[b, 4]],
            6,
        )


@njit
def doorways_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    rects: np.ndarray,
    hall_row0: int,
    width: int,
    side_door_prob: float,
    p: int,
    levels: np.ndarray,
    out: np.ndarray,
) -> int:
    """:func:`usarteam.scene.generator._cut_doorways`' draws and writes (heights, floor
    textures; the caller writes the regions and records the doorways): a doorway from
    every sub-scene (``rects`` ``int64 [n, 4]`` cells ``row0, col0, row1, col1``) into the
    hall, then one between row neighbours with probability ``side_door_prob``. Writes
    ``(sub-scene, first cell row, first cell col, horizontal)`` per doorway to ``out`` and
    returns their number."""
    bg = rng.bit_generator
    k = 0
    n = rects.shape[0]
    for i in range(n):
        row0, col0, row1, col1 = rects[i, 0], rects[i, 1], rects[i, 2], rects[i, 3]
        wall_row = row1 if row1 == hall_row0 - 1 else row0 - 1
        c = _randint(bg, col0 + 1, col1 - width)
        for j in range(width):
            _floor_box(
                bg,
                heightmap_m,
                albedo,
                wall_row * p,
                (wall_row + 1) * p,
                (c + j) * p,
                (c + j + 1) * p,
                levels,
                6,
            )
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = i, wall_row, c, 1
        k += 1
    for i in range(n - 1):
        if rects[i, 0] != rects[i + 1, 0] or rects[i, 3] + 1 != rects[i + 1, 1]:
            continue
        if next_double(bg) >= side_door_prob:
            continue
        r = _randint(bg, rects[i, 0] + 1, rects[i, 2] - width)
        col = rects[i, 3]
        for j in range(width):
            _floor_box(
                bg,
                heightmap_m,
                albedo,
                (r + j) * p,
                (r + j + 1) * p,
                col * p,
                (col + 1) * p,
                levels,
                6,
            )
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = i, r, col, 0
        k += 1
    return k


@njit
def furnish_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    entries: np.ndarray,
    hall_entries: np.ndarray,
    geometry: np.ndarray,
    nc_share: np.ndarray,
    tables: tuple,
    out_cells: np.ndarray,
    out_heights: np.ndarray,
    out_victims: np.ndarray,
    out_distractors: np.ndarray,
    counts: np.ndarray,
    out_terrain: np.ndarray,
) -> bool:
    """:func:`usarteam.scene.generator._furnish_subscene`'s attempts for a layout without
    ridges or dead ends, in one call: per attempt the sub-scene's samples put back, the
    target and non-climbable share drawn, :func:`rubble_all_kernel`, the clutter check,
    :func:`place_victims_kernel` and :func:`place_distractors_kernel` (the same draws in the
    same order). ``geometry`` ``int64 [row0, col0, row1, col1, canvas rows, canvas cols, p,
    n_skin, max_cover, lo_n, hi_n, victims lo, hi, distractors lo, hi, attempts,
    max_pocket_cells or -1]``; ``nc_share`` ``[lo, hi]``; ``tables`` the other tables as
    those kernels take them: ``(nc_cdf, nc_kinds, consts, colours, fit, thresholds, views,
    headings, templates, t_hz, victim_colours, sizes, d_colours, d_heights)``. On success
    writes the records of the last attempt, ``counts`` ``[objects, victims, distractors,
    covered cells]`` and the sub-scene's ground-truth classes (``out_terrain`` ``uint8
    [rows, cols]``) and returns True; False when every attempt failed."""
    bg = rng.bit_generator
    nc_cdf, nc_kinds, consts, colours, fit, thresholds, views = tables[:7]
    headings, templates, t_hz, victim_colours, sizes, d_colours, d_heights = tables[7:]
    row0, col0, row1, col1 = geometry[0], geometry[1], geometry[2], geometry[3]
    p = geometry[6]
    lo_n, hi_n = geometry[9], geometry[10]
    v_lo, v_hi, d_lo, d_hi = geometry[11], geometry[12], geometry[13], geometry[14]
    attempts, max_pockets = geometry[15], geometry[16]
    rows, cols = row1 - row0, col1 - col0
    y0, x0, hp, wp = row0 * p, col0 * p, rows * p, cols * p
    hm0 = heightmap_m[y0 : y0 + hp, x0 : x0 + wp].copy()
    al0 = albedo[y0 : y0 + hp, x0 : x0 + wp].copy()
    v_geometry = geometry[:9].copy()
    d_geometry = np.array([row0, col0, row1, col1, p], dtype=np.int64)
    r_geometry = np.zeros(6, dtype=np.int64)
    r_geometry[0], r_geometry[1], r_geometry[2], r_geometry[5] = row0, col0, p, max_pockets
    covered = np.empty((rows, cols), dtype=np.bool_)
    blocked = np.empty((rows, cols), dtype=np.bool_)
    keep_clear = np.empty((rows, cols), dtype=np.bool_)
    occupied = np.empty((rows, cols), dtype=np.bool_)
    # The sub-scene's classes: fitted once per attempt after the rubble, then kept up to
    # date by the victims' and distractors' steps (which refit the cells they change).
    terrain = np.empty((rows, cols), dtype=np.uint8)
    for _attempt in range(attempts):
        heightmap_m[y0 : y0 + hp, x0 : x0 + wp] = hm0
        albedo[y0 : y0 + hp, x0 : x0 + wp] = al0
        covered[:] = False
        blocked[:] = False
        keep_clear[:] = entries
        occupied[:] = False
        target = _randint(bg, lo_n, hi_n + 1)
        nc_target = np.int64(np.rint(target * _uniform(bg, nc_share[0], nc_share[1])))
        r_geometry[3], r_geometry[4] = target, nc_target
        k = rubble_all_kernel(
            rng,
            heightmap_m,
            albedo,
            covered,
            blocked,
            keep_clear,
            entries,
            hall_entries,
            r_geometry,
            nc_cdf,
            nc_kinds,
            consts,
            colours,
            fit,
            thresholds,
            views[0],
            out_cells,
            out_heights,
            terrain,
        )
        if k < 0:
            continue
        n_covered = 0
        for i in range(rows):
            for j in range(cols):
                if covered[i, j]:
                    n_covered += 1
        if n_covered > hi_n:
            continue
        n_victims = _randint(bg, v_lo, v_hi + 1)
        placed = place_victims_kernel(
            rng,
            heightmap_m,
            albedo,
            covered,
            entries,
            occupied,
            hall_entries,
            v_geometry,
            fit,
            thresholds,
            views,
            headings,
            templates,
            t_hz,
            victim_colours,
            n_victims,
            out_victims,
            terrain,
            False,
        )
        if placed != n_victims:
            continue
        n_distractors = _randint(bg, d_lo, d_hi + 1)
        n_d = place_distractors_kernel(
            rng,
            heightmap_m,
            albedo,
            covered,
            entries,
            occupied,
            d_geometry,
            fit,
            thresholds,
            views[0],
            sizes,
            d_colours,
            d_heights,
            n_distractors,
            out_distractors,
            terrain,
            False,
        )
        counts[0], counts[1], counts[2], counts[3] = k, placed, n_d, n_covered
        out_terrain[:] = terrain
        return True
    return False


@njit
def generate_kernel(
    rng,
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    wall_levels: np.ndarray,
    boxes: np.ndarray,
    floor_levels: np.ndarray,
    rects: np.ndarray,
    doors: np.ndarray,
    layout: np.ndarray,
    geometries: np.ndarray,
    nc_share: np.ndarray,
    tables: tuple,
    outs: tuple,
    terrain: np.ndarray,
) -> int:
    """:func:`usarteam.scene.generator.generate_scene`'s steps 2 and 3 on a canvas of
    structural wall (``heightmap_m`` at the wall height), in one call: the walls' texture
    (:func:`grey_texture_kernel`, ``wall_levels``, noise 4), the regions' floors
    (:func:`carve_kernel` of ``boxes``), the doorways (:func:`doorways_kernel` of ``rects``
    into ``doors``; ``layout`` ``int64 [hall row0, doorway width]`` and ``nc_share``'s third
    value the side-door probability), every sub-scene's doorway entries
    (``generator._entry_mask``'s cells) and the furnishing (below; ``tables`` as
    :func:`furnish_kernel` takes it). Returns the number of doorways, or ``-1 - i`` if
    sub-scene ``i`` could not be furnished (the later ones are not furnished, ``terrain`` is
    not written).

    The furnishing: :func:`furnish_kernel` for every sub-scene in turn (``geometries``
    ``int64 [n, 17]``, one ``geometry`` row per sub-scene; ``entries`` and ``hall_entries``
    of the whole canvas hold every sub-scene's in its own cells); the records go one
    sub-scene after the other to ``outs`` ``(out_cells, out_heights, out_victims,
    out_distractors, counts)`` (``counts [n, 4]`` says how many each has, as
    :func:`furnish_kernel`'s ``counts``). Then ``terrain`` (``uint8 [canvas rows, canvas
    cols]``) gets the canvas's ground-truth classes: the sub-scenes' as their furnishing left
    them, the other cells (hall, doorways, walls: final before the furnishing) fitted."""
    fit, thresholds, views = tables[4], tables[5], tables[6]
    out_cells, out_heights, out_victims, out_distractors, counts = outs
    p = geometries[0, 6]
    grey_texture_kernel(rng, albedo, wall_levels, 4)
    carve_kernel(rng, heightmap_m, albedo, boxes, floor_levels)
    hall_row0, width = layout[0], layout[1]
    n_doors = doorways_kernel(
        rng, heightmap_m, albedo, rects, hall_row0, width, nc_share[2], p, floor_levels[0], doors
    )
    n = rects.shape[0]
    entries = np.zeros(terrain.shape, dtype=np.bool_)
    hall_entries = np.zeros(terrain.shape, dtype=np.bool_)
    for d in range(n_doors):
        i, r, c, into_hall = doors[d, 0], doors[d, 1], doors[d, 2], doors[d, 3]
        a = i
        b = n if into_hall else i + 1
        for j in range(width):
            cr = r if into_hall else r + j
            cc = c + j if into_hall else c
            for k4 in range(4):
                rr = cr + (0 if k4 < 2 else (1 if k4 == 2 else -1))
                c2 = cc + ((1 if k4 == 0 else -1) if k4 < 2 else 0)
                for idx in (a, b):
                    if idx >= n:
                        continue
                    if rects[idx, 0] <= rr < rects[idx, 2] and rects[idx, 1] <= c2 < rects[idx, 3]:
                        entries[rr, c2] = True
                        if b == n:
                            hall_entries[rr, c2] = True
    known = np.zeros(terrain.shape, dtype=np.bool_)
    k_obj = 0
    k_vic = 0
    k_dis = 0
    for i in range(geometries.shape[0]):
        g = geometries[i].copy()
        r0, c0, r1, c1 = g[0], g[1], g[2], g[3]
        sub_terrain = np.empty((r1 - r0, c1 - c0), dtype=np.uint8)
        ok = furnish_kernel(
            rng,
            heightmap_m,
            albedo,
            entries[r0:r1, c0:c1].copy(),
            hall_entries[r0:r1, c0:c1].copy(),
            g,
            nc_share[:2],
            tables,
            out_cells[k_obj:],
            out_heights[k_obj:],
            out_victims[k_vic:],
            out_distractors[k_dis:],
            counts[i],
            sub_terrain,
        )
        if not ok:
            return -1 - i
        terrain[r0:r1, c0:c1] = sub_terrain
        known[r0:r1, c0:c1] = True
        k_obj += counts[i, 0]
        k_vic += counts[i, 1]
        k_dis += counts[i, 2]
    n = p * p
    terrain_kernel(
        heightmap_m,
        0,
        0,
        terrain.shape[0],
        terrain.shape[1],
        p,
        fit[:n, 0:3],
        fit[:n, 3:6],
        views[0],
        thresholds,
        terrain,
        known,
    )
    return n_doors
