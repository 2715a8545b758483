"""The four depth sensors: vectorised ray casting with line of sight on the 2.5D heightmap.

Every robot sits at a cell centre on one of 8 headings, so the ray pattern of a sensor head,
expressed as heightmap-pixel offsets from the robot's pixel, takes only 8 forms. They are
computed once per world (:class:`DepthSensors`); a scan of ``k`` robots is then a handful of
numpy operations on a ``[samples, k, rays]`` array:

1. gather the heights at ``robot pixel + offsets[heading]``;
2. elevation tangent of each sample seen from the sensor, ``(z - z_sensor) / distance``;
3. line of sight: a sample is visible iff its elevation is >= the running maximum of the
   elevations of the nearer samples of its ray (a cumulative max along the samples);
4. keep the visible samples that survive the precomputed thinning mask (distinct pixels only,
   at most ``points_per_cell`` well-spread samples per cell, since near the robot the rays
   oversample the floor; plus every rising edge such as the front of a wall), and return
   their pixel centres and heights as world points, with Gaussian noise on the horizontal
   range (each point moves along its beam).

The scene is static, so the samples a pose (cell, heading) returns never change: they are
cached per pose (``DepthSensorConfig.visibility_cache_poses``) and a revisited pose only draws
new noise; scans are identical with or without the cache.

Model limits: all four sensors sit at the robot's cell centre; line of sight is per ray on
the 2.5D heightmap (no overhangs); a vertical face shows as the points along its top edge
(every rising edge is returned); other robots are not seen by the depth sensors (the camera
draws them).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from usarteam import pcg64
from usarteam.scene.types import Deferred, DeferredField, Scene
from usarteam.world import jit
from usarteam.world.config import DepthSensorConfig
from usarteam.world.types import DepthScan

_new_instance = object.__new__

SENSOR_NAMES: tuple[str, ...] = ("front", "left", "right", "back")
"""Names of the four sensors, in the order of ``DepthScan.sensor`` codes 0..3."""

SENSOR_CENTRES_RAD: np.ndarray = np.array([0.0, 0.5 * np.pi, -0.5 * np.pi, np.pi])
"""Direction of each sensor's axis relative to the heading (counter-clockwise positive)."""

_EMPTY_F32 = np.zeros(0, dtype=np.float32)

OUTSIDE_HEIGHT_M: float = -1.0e3
"""Height stored around the scene in the padded heightmap: far below every elevation, so it
never occludes, and behind the virtual first sample at the robot's own pixel it is never
visible either (the camera treats it as background)."""


def _padded_albedo(albedo: np.ndarray, pad_px: int) -> np.ndarray:
    """``albedo [H, W, 3]`` padded by ``pad_px`` black pixels on every side, flattened to
    ``[(H + 2 pad) * (W + 2 pad), 3]``."""
    h_px, w_px = albedo.shape[:2]
    out = np.zeros((h_px + 2 * pad_px, w_px + 2 * pad_px, 3), dtype=np.uint8)
    out[pad_px : pad_px + h_px, pad_px : pad_px + w_px] = albedo
    return out.reshape(-1, 3)


@dataclass(frozen=True)
class PaddedHeights:
    """The scene heightmap with a border of :data:`OUTSIDE_HEIGHT_M`, flattened for gathers."""

    flat: np.ndarray
    """``float32 [(H + 2 pad) * (W + 2 pad)]`` padded heights, C order."""
    albedo_flat: np.ndarray = DeferredField()  # type: ignore[assignment]  # noqa: RUF009
    """``uint8 [(H + 2 pad) * (W + 2 pad), 3]`` padded albedo (black outside); made on
    first read by :meth:`from_scene`'s heights (only the camera reads it)."""
    pad_px: int
    """Border width in heightmap pixels."""
    width_px: int
    """Width of the padded heightmap (the row stride of ``flat``)."""
    px_m: float
    """Heightmap resolution (metres per pixel)."""
    px_per_cell: int

    @classmethod
    def from_scene(cls, scene: Scene, pad_px: int) -> PaddedHeights:
        """Pad ``scene.heightmap_m`` (and its albedo) by ``pad_px`` pixels on every side."""
        hm = np.asarray(scene.heightmap_m, dtype=np.float32)
        if hm.ndim != 2:
            raise ValueError(f"scene.heightmap_m must be 2-D, got shape {hm.shape}")
        rows, cols = scene.shape
        ppc = int(scene.px_per_cell)
        if hm.shape != (rows * ppc, cols * ppc):
            raise ValueError(
                f"scene.heightmap_m has shape {hm.shape}, expected {(rows * ppc, cols * ppc)} "
                f"for a {rows}x{cols} cell grid at px_per_cell={ppc}"
            )
        albedo = np.asarray(scene.albedo, dtype=np.uint8)
        if albedo.shape != (*hm.shape, 3):
            raise ValueError(
                f"scene.albedo has shape {albedo.shape}, expected {(*hm.shape, 3)} (RGB per "
                "heightmap sample)"
            )
        # np.pad's constant border, written directly (np.pad costs ~10x the copy here).
        h_px, w_px = hm.shape
        padded = np.empty((h_px + 2 * pad_px, w_px + 2 * pad_px), np.float32)
        padded[:pad_px] = OUTSIDE_HEIGHT_M
        padded[pad_px + h_px :] = OUTSIDE_HEIGHT_M
        padded[pad_px : pad_px + h_px, :pad_px] = OUTSIDE_HEIGHT_M
        padded[pad_px : pad_px + h_px, pad_px + w_px :] = OUTSIDE_HEIGHT_M
        padded[pad_px : pad_px + h_px, pad_px : pad_px + w_px] = hm
        return cls(
            flat=padded.ravel(),
            albedo_flat=Deferred(functools.partial(_padded_albedo, albedo, pad_px)),
            pad_px=int(pad_px),
            width_px=int(padded.shape[1]),
            px_m=float(scene.cell_size_m) / ppc,
            px_per_cell=ppc,
        )

    def robot_pixel(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Flat padded-pixel index of the centre pixel of each cell ``(rows, cols)``."""
        c0 = self.px_per_cell // 2 + self.pad_px
        return (rows * self.px_per_cell + c0) * self.width_px + (cols * self.px_per_cell + c0)

    def pixel_xy_m(self, flat_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World ``(x_m, y_m)`` (float32) of the centres of padded pixels ``flat_idx``."""
        prow, pcol = np.divmod(flat_idx, self.width_px)
        shift = self.pad_px - 0.5
        x = ((pcol - shift) * self.px_m).astype(np.float32)
        y = ((prow - shift) * self.px_m).astype(np.float32)
        return x, y


def _ray_pixels(
    heading: int, ray_rel: np.ndarray, dist: np.ndarray, px_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel offsets ``(d_row, d_col)`` of every sample, ``int64 [S, R]``, for one heading."""
    beta = heading * (np.pi / 4.0) + ray_rel
    dc = np.rint(np.cos(beta)[None, :] * dist[:, None] / px_m).astype(np.int64)
    dr = np.rint(-np.sin(beta)[None, :] * dist[:, None] / px_m).astype(np.int64)
    return dr, dc


def _farthest_points(pos: np.ndarray, centre: np.ndarray, n: int) -> np.ndarray:
    """Indices of ``n`` well-spread rows of ``pos``: the one nearest ``centre``, then greedy
    farthest-point sampling (the plane fit of a cell wants its points spread out)."""
    chosen = [int(np.argmin(((pos - centre) ** 2).sum(axis=1)))]
    d2 = ((pos - pos[chosen[0]]) ** 2).sum(axis=1)
    while len(chosen) < n:
        j = int(np.argmax(d2))
        chosen.append(j)
        d2 = np.minimum(d2, ((pos - pos[j]) ** 2).sum(axis=1))
    return np.array(chosen, dtype=np.int64)


@functools.lru_cache(maxsize=16)
def _keep_masks(
    config: DepthSensorConfig, ppc: int, px_m: float, ray_rel_b: bytes, dist_b: bytes
) -> np.ndarray:
    """``bool [8, S * R]``: the samples whose visible points are returned, per heading.

    Only distinct pixels (the nearest sample of a pixel wins), none in the robot's own cell,
    and, if ``config.points_per_cell > 0``, at most that many per cell, spread over the cell.
    Cached: it depends on the geometry only, not on the scene's size.
    """
    ray_rel = np.frombuffer(ray_rel_b, dtype=np.float64)
    dist = np.frombuffer(dist_b, dtype=np.float64)
    n_s, n_r = dist.size, ray_rel.size
    keep = np.zeros((8, n_s * n_r), dtype=bool)
    half = ppc // 2
    target = math.ceil(config.points_per_cell)
    for h in range(8):
        dr, dc = _ray_pixels(h, ray_rel, dist, px_m)
        dr, dc = dr.ravel(), dc.ravel()
        span = int(max(np.abs(dr).max(), np.abs(dc).max())) + 1
        key = (dr + span) * (2 * span + 1) + (dc + span)
        _, first = np.unique(key, return_index=True)
        cand = first[~((np.abs(dr[first]) <= half) & (np.abs(dc[first]) <= half))]
        if target <= 0:
            keep[h, cand] = True
            continue
        # Relative cell of each candidate (the robot pixel is the cell's centre pixel).
        cr = np.floor_divide(dr[cand] + half, ppc)
        cc = np.floor_divide(dc[cand] + half, ppc)
        cell_key = (cr + span) * (2 * span + 1) + (cc + span)
        order = np.argsort(cell_key, kind="stable")
        cand, cr, cc, cell_key = cand[order], cr[order], cc[order], cell_key[order]
        starts = np.flatnonzero(np.r_[True, cell_key[1:] != cell_key[:-1]])
        ends = np.r_[starts[1:], cand.size]
        for a, b in zip(starts, ends, strict=True):
            group = cand[a:b]
            if group.size <= target:
                keep[h, group] = True
                continue
            pos = np.stack([dr[group], dc[group]], axis=1).astype(np.float64)
            centre = np.array([cr[a] * ppc, cc[a] * ppc], dtype=np.float64)
            keep[h, group[_farthest_points(pos, centre, target)]] = True
    keep.flags.writeable = False
    return keep


@jit.njit
def _lookup_kernel(
    sel: np.ndarray,
    pixel: np.ndarray,
    origin: np.ndarray,
    headings: np.ndarray,
    off: np.ndarray,
    inv_dist: np.ndarray,
    keep: np.ndarray,
    heights: np.ndarray,
    edge_step_m: np.float32,
    pose_start: np.ndarray,
    pose_len: np.ndarray,
    store: np.ndarray,
    store_h: np.ndarray,
    state: np.ndarray,
    cap_poses: int,
    centre_px: int,
    px_per_cell: int,
    width_px: int,
    n_cols: int,
) -> tuple[np.ndarray, np.ndarray, int, int, int]:
    """The returned samples of the poses ``sel`` (rows of ``pixel``, ``origin``,
    ``headings``), as runs of ``store`` (numba): :meth:`DepthSensors._line_of_sight`'s float32
    elevations, visibility against the running maximum, thinning and rising edges, computed
    for the poses the visibility cache does not hold (all of them when ``cap_poses == 0``:
    then the store is scratch space). The tables are ``[heading, ray, sample]``, so a ray's
    samples are adjacent; a pose's run lists its samples ``sample * R + ray`` ascending, and
    ``store_h`` their surface heights (so the points are read in order, not gathered).

    Returns ``(starts, counts, hits, misses, total)``: pose ``j``'s samples are
    ``store[starts[j] : starts[j] + counts[j]]``. The caller makes room in the store for
    ``len(sel)`` poses first (:meth:`DepthSensors.cache_args`)."""
    n_r = off.shape[1]
    s1 = off.shape[2]
    k = sel.shape[0]
    vis = np.empty((s1, n_r), np.bool_)
    hgt = np.empty((s1, n_r), np.float32)
    hits = 0
    misses = 0
    starts = np.empty(k, np.int64)
    counts = np.empty(k, np.int64)
    cached = cap_poses > 0
    if not cached:
        state[0] = 0
    elif state[1] + k > cap_poses:
        # Cache full: forget every pose, as the dict cache is cleared (never in mid-scan,
        # so the poses of this scan stay valid).
        for i in range(pose_start.shape[0]):
            pose_start[i] = -1
        state[0] = 0
        state[1] = 0
    for j in range(k):
        px = pixel[sel[j]]
        hd = headings[sel[j]]
        pose = 0
        if cached:
            row = (px // width_px - centre_px) // px_per_cell
            col = (px % width_px - centre_px) // px_per_cell
            pose = (row * n_cols + col) * 8 + hd
            if pose_start[pose] >= 0:
                hits += 1
                starts[j] = pose_start[pose]
                counts[j] = pose_len[pose]
                continue
        misses += 1
        z = origin[sel[j], 2]
        # Branch-free (visibility flips unpredictably along a ray): selects and bitwise ands.
        for r in range(n_r):
            run = -np.inf
            h_prev = np.float32(0.0)
            for s in range(s1):
                h = heights[px + off[hd, r, s]]
                e = (h - z) * inv_dist[hd, r, s]
                run = e if e > run else run
                kept = keep[hd, r, s] | ((s > 0) & (h > h_prev + edge_step_m))
                vis[s, r] = (e >= run) & kept
                hgt[s, r] = h
                h_prev = h
        f0 = state[0]
        m = 0
        for s in range(s1):
            for r in range(n_r):
                # Written always, kept when visible (the caller made room for a whole pose).
                store[f0 + m] = s * n_r + r
                store_h[f0 + m] = hgt[s, r]
                m += np.int64(vis[s, r])
        starts[j] = f0
        counts[j] = m
        state[0] = f0 + m
        if cached:
            pose_start[pose] = f0
            pose_len[pose] = m
            state[1] += 1
    total = 0
    for j in range(k):
        total += counts[j]
    return starts, counts, hits, misses, total


@jit.njit
def _points_kernel(
    sel: np.ndarray,
    starts: np.ndarray,
    counts: np.ndarray,
    pixel: np.ndarray,
    origin: np.ndarray,
    headings: np.ndarray,
    ids: np.ndarray,
    store: np.ndarray,
    store_h: np.ndarray,
    rel_x: np.ndarray,
    rel_y: np.ndarray,
    sigma_inv_dist: np.ndarray,
    sensor_of: np.ndarray,
    normals: np.ndarray,
    start: int,
    noisy: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points of the samples :func:`_lookup_kernel` returned (numba):
    :meth:`DepthSensors.scan_from`'s float32 gathers, range noise along the beam and origin
    shift, in the same operations; with each point's robot id (``ids`` of its pose) and
    sensor code. Returns ``(points, robot, sensor)``. (``pixel`` is unused: the heights come
    from ``store_h``; kept so both kernels take the poses alike.)"""
    k = sel.shape[0]
    n_r_s = rel_x.shape[0] // 8
    n = 0
    for j in range(k):
        n += counts[j]
    points = np.empty((n, 3), np.float32)
    robot = np.empty(n, np.int32)
    sensor = np.empty(n, np.uint8)
    one = np.float32(1.0)
    i = 0
    for j in range(k):
        q = sel[j]
        base = headings[q] * n_r_s
        ox = origin[q, 0]
        oy = origin[q, 1]
        oz = origin[q, 2]
        rid = ids[q]
        a = starts[j]
        for c in range(counts[j]):
            t = base + store[a + c]
            dx = rel_x[t]
            dy = rel_y[t]
            dz = store_h[a + c] - oz  # (the height at pixel + offset, stored at lookup)
            if noisy:
                g = normals[start + i] * sigma_inv_dist[t] + one
                dx = dx * g
                dy = dy * g
                dz = dz * g
            points[i, 0] = dx + ox
            points[i, 1] = dy + oy
            points[i, 2] = dz + oz
            robot[i] = rid
            sensor[i] = sensor_of[t]
            i += 1
    return points, robot, sensor


def make_noise_table(
    rng: np.random.Generator, size: int, out: np.ndarray | None = None
) -> np.ndarray | None:
    """A table of ``size`` i.i.d. standard normals (float32) drawn from ``rng``.

    Scans take their noise as a window of the table at an offset drawn from the world's
    generator: within a scan the values are i.i.d. Gaussian, and the window moves at random
    between scans. Drawing fresh normals costs ~10 ns each on the reference machine, the
    largest single cost of a scan; a window costs ~0.5 ns. ``size == 0`` gives ``None``
    (fresh draws). ``out`` (float32 ``[size]``) is filled in place and returned instead of a
    new array (a world re-seeded many times keeps one table).

    The values are ``rng.standard_normal(size, dtype=np.float32)``'s, drawn by a numba
    kernel when the kernels are on (:func:`_ziggurat_f32`), and ``rng`` is left as that call
    leaves it.
    """
    if size <= 0:
        return None
    size = int(size)
    if out is None or out.shape != (size,) or out.dtype != np.float32:
        out = np.empty(size, dtype=np.float32)
    state = rng.bit_generator.state
    if not jit.enabled() or state.get("bit_generator") != "PCG64":
        return rng.standard_normal(size, dtype=np.float32, out=out)
    return _ziggurat_f32(rng, out)


def _ziggurat_f32(rng: np.random.Generator, out: np.ndarray) -> np.ndarray:
    """``rng.standard_normal(out.shape[0], dtype=np.float32)`` into ``out``, with numba: the
    same values, and ``rng`` left in the same state.

    numpy draws each float32 normal with a 256-step ziggurat on the generator's 32-bit
    outputs (PCG64: the low, then the high half of each 64-bit output, the high half kept in
    the state until used). :func:`_ziggurat_f32_kernel` steps the same PCG64 inline
    (:mod:`usarteam.pcg64`) from the generator's state and runs the same ziggurat with
    numpy's tables (as numba ships them); the generator gets the kernel's final state back.
    ``tests/test_scene_digests.py`` compares both.
    """
    st = pcg64.words(rng)
    _ziggurat_f32_kernel(st, out, *_zig_tables())
    pcg64.restore(rng, st)
    return out


@functools.cache
def _zig_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """numpy's float32 ziggurat tables, as numba ships them, for
    :func:`_ziggurat_f32_kernel`: ``(wi2, ki, fi)``, ``wi2`` (``float32 [512]``) being ``wi``
    then ``-wi``, indexed by a word's low 9 bits (the strip and the sign bit): the product
    by ``-wi`` is the negated product, bit for bit."""
    from numba.np.random import _constants as zig

    wi2 = np.concatenate([zig.wi_float, -zig.wi_float]).astype(np.float32)
    return wi2, zig.ki_float, zig.fi_float


class NoiseTable:
    """:func:`make_noise_table`'s values, drawn as far as they are read.

    ``rng.standard_normal(size, dtype=np.float32)`` draws the normals in order from one
    stream, so its first ``k`` values are the first ``k`` of any longer draw: the table
    keeps the generator's state after the values drawn so far and draws more when a window
    reaches past them (:meth:`upto`). A world's first scan (at reset) reads one window at a
    random offset, i.e. about half the table on average; the first scans after it fill the
    rest. The same values as :func:`make_noise_table` (``tests/test_world_sensors.py``).
    Without the kernels (or for another bit generator) the whole table is drawn at once, by
    numpy.
    """

    def __init__(self, seed: int, size: int, out: np.ndarray | None = None) -> None:
        """Start the table of ``size`` normals from ``numpy.random.default_rng(seed)``;
        ``out`` (float32 ``[size]``) is reused as its storage."""
        self.size = int(size)
        if out is None or out.shape != (self.size,) or out.dtype != np.float32:
            out = np.empty(self.size, dtype=np.float32)
        self.values = out
        """``float32 [size]``; valid up to :attr:`filled`."""
        if jit.enabled() and 0 <= seed < 2**63:
            # default_rng(seed)'s bit generator's words, without making it (an eighth of
            # the cost: a fresh world starts a table).
            self._state = pcg64.seeded_words(seed)
            self.filled = 0
            return
        # default_rng(seed)'s bit generator (its Generator only when numpy draws the table).
        bit_generator = np.random.PCG64(seed)
        state = bit_generator.state
        if jit.enabled() and state.get("bit_generator") == "PCG64":
            self._state = pcg64.state_words(state)
            self.filled = 0
        else:
            np.random.Generator(bit_generator).standard_normal(self.size, dtype=np.float32, out=out)
            self.filled = self.size

    def upto(self, end: int) -> np.ndarray:
        """:attr:`values` with at least the first ``end`` drawn."""
        if end > self.filled:
            end = min(int(end), self.size)
            _ziggurat_f32_kernel(self._state, self.values[self.filled : end], *_zig_tables())
            self.filled = end
        return self.values


def _table_size(table: np.ndarray | NoiseTable | None) -> int:
    """Size of a noise table (0 for ``None``)."""
    if table is None:
        return 0
    return table.size if isinstance(table, NoiseTable) else int(table.shape[0])


def _table_upto(table: np.ndarray | NoiseTable, end: int) -> np.ndarray:
    """The table's values, drawn at least up to ``end``."""
    return table.upto(end) if isinstance(table, NoiseTable) else table


_ZIG_BLOCK = 8 * pcg64.BLOCK_STATES
"""64-bit outputs (two words each) per block of :func:`_ziggurat_f32_kernel`, at most."""


@jit.njit
def _ziggurat_f32_kernel(
    st: np.ndarray, out: np.ndarray, wi2: np.ndarray, ki: np.ndarray, fi: np.ndarray
) -> None:
    """Fill ``out`` as numpy's ``random_standard_normal_f`` does, drawing 32-bit words from
    the PCG64 words ``st`` (:mod:`usarteam.pcg64`, updated: the state after the last word
    used); ``(wi2, ki, fi)`` are :func:`_zig_tables`.

    The words come in blocks: a block's first word is a buffered high half if ``st`` holds
    one, then the 64-bit outputs of up to :data:`_ZIG_BLOCK` states (fewer near the end of
    ``out``), low half first, written at once by :func:`usarteam.pcg64.outputs`. Each word
    is an attempt (a strip, a sign, 23 bits); about 1.5 % are rejected and take the next
    words of the stream as their uniforms (numpy's tail and wedge), from the block while it
    lasts and past its end from the state at its end, in order. When ``out`` is full inside
    a block, the state is rebuilt from the block's start and the number of words used."""
    r_f = np.float32(3.6541528853610087963519472518)  # numpy's ziggurat_nor_r_f
    inv_r_f = np.float32(0.27366123732975827203338247596)  # ziggurat_nor_inv_r_f
    scale = np.float32(1.0) / np.float32(16777216.0)
    u9 = np.uint32(9)
    m8 = np.uint32(0xFF)
    m9 = np.uint32(0x1FF)
    zero = np.uint64(0)
    s32 = np.uint64(32)
    nout = out.shape[0]
    ih, il = st[2], st[3]
    add = np.empty(pcg64.N_ADDENDS, np.uint64)
    pcg64.block_addends(ih, il, add)
    last = np.empty(2, np.uint64)
    # The block's words at w[1:] (a buffered half) or w[2:], the outputs at w64[1:].
    w64 = np.empty(_ZIG_BLOCK + 1, np.uint64)
    w = w64.view(np.uint32)
    se = np.empty(pcg64.N_WORDS, np.uint64)  # the state at the block's end, then past it
    se[2] = ih
    se[3] = il
    n = 0
    while n < nout:
        need = nout - n  # words: about need * 1.03 (the rejections and their uniforms)
        n_out = (need + (need >> 4) + 2) // 2
        turns = min(_ZIG_BLOCK, n_out + pcg64.BLOCK_STATES - 1) // pcg64.BLOCK_STATES
        n_out = turns * pcg64.BLOCK_STATES
        off = 2
        if st[4] != zero:
            w[1] = np.uint32(st[5])
            off = 1
        pcg64.outputs(w64, 1, turns, st[0], st[1], add, last)
        se[0] = last[0]
        se[1] = last[1]
        se[4] = zero
        se[5] = w64[n_out] >> s32
        q = 2 + 2 * n_out
        p = off
        while True:
            # The accepted attempts up to the next rejection, four a turn. Unsigned indices
            # spare numba's negative-index wraparound.
            lim = min(q, p + nout - n)
            d = n - p
            while p + 4 <= lim:
                r0 = w[np.uint64(p)]
                r1 = w[np.uint64(p + 1)]
                r2 = w[np.uint64(p + 2)]
                r3 = w[np.uint64(p + 3)]
                a0 = r0 >> u9
                a1 = r1 >> u9
                a2 = r2 >> u9
                a3 = r3 >> u9
                if a0 >= ki[r0 & m8]:
                    break
                out[np.uint64(p + d)] = np.float32(a0) * wi2[r0 & m9]
                if a1 >= ki[r1 & m8]:
                    p += 1
                    break
                out[np.uint64(p + d + 1)] = np.float32(a1) * wi2[r1 & m9]
                if a2 >= ki[r2 & m8]:
                    p += 2
                    break
                out[np.uint64(p + d + 2)] = np.float32(a2) * wi2[r2 & m9]
                if a3 >= ki[r3 & m8]:
                    p += 3
                    break
                out[np.uint64(p + d + 3)] = np.float32(a3) * wi2[r3 & m9]
                p += 4
            while p < lim:
                r = w[np.uint64(p)]
                rabs = r >> u9
                if rabs >= ki[r & m8]:
                    break
                out[np.uint64(p + d)] = np.float32(rabs) * wi2[r & m9]
                p += 1
            n = p + d
            if n == nout or p == q:
                break
            # The rejected attempt at word p, and its uniforms from the words after it. The
            # code is written out here: a helper taking the arrays would count references
            # (atomic) at each call.
            r = w[np.uint64(p)]
            p += 1
            idx = r & m8
            rabs = r >> u9
            if idx == 0:  # the tail: Marsaglia's exponential method
                while True:
                    if p < q:
                        r1 = w[np.uint64(p)]
                        p += 1
                    else:
                        s = pcg64.load(se)
                        r1, s = pcg64.next32(s)
                        pcg64.store(se, s)
                    if p < q:
                        r2 = w[np.uint64(p)]
                        p += 1
                    else:
                        s = pcg64.load(se)
                        r2, s = pcg64.next32(s)
                        pcg64.store(se, s)
                    f1 = np.float32(r1 >> np.uint32(8)) * scale
                    f2 = np.float32(r2 >> np.uint32(8)) * scale
                    xx = -inv_r_f * np.float32(np.log1p(np.float32(-f1)))
                    yy = -np.float32(np.log1p(np.float32(-f2)))
                    if yy + yy > xx * xx:
                        x = r_f + xx
                        if (rabs >> np.uint32(8)) & np.uint32(1):
                            x = -x
                        break
                out[np.uint64(n)] = x
                n += 1
            else:  # the wedge: numpy compares in double precision
                if p < q:
                    r1 = w[np.uint64(p)]
                    p += 1
                else:
                    s = pcg64.load(se)
                    r1, s = pcg64.next32(s)
                    pcg64.store(se, s)
                f = np.float32(r1 >> np.uint32(8)) * scale
                lhs = (fi[idx - 1] - fi[idx]) * f + fi[idx]
                x = np.float32(rabs) * wi2[r & m9]
                xd = np.float64(x)
                # Stored either way, kept by the count: the test is a coin a branch on it
                # would mispredict.
                out[np.uint64(n)] = x
                n += np.float64(lhs) < math.exp(-0.5 * xd * xd)
        if p == q:  # the block used up: the state at its end (or past it)
            st[0] = se[0]
            st[1] = se[1]
            st[4] = se[4]
            st[5] = se[5]
            continue
        # out is full inside the block: the state after its first p words
        c = p - 2  # words used from the block's outputs
        if c > 0:
            s = pcg64.load(st)
            v = zero
            for _ in range((c + 1) // 2):
                v, s = pcg64.next64(s)
            st[0] = s[0]
            st[1] = s[1]
            st[4] = np.uint64(c & 1)
            st[5] = v >> s32
        elif c == 0:
            st[4] = zero
        break


@dataclass(frozen=True)
class _RayTables:
    """The depth sensors' per-heading ray tables of one geometry (read-only, shared)."""

    n_samples: int
    n_rays: int
    sensor_of_ray: np.ndarray
    off_shr: np.ndarray
    inv_dist_shr: np.ndarray
    keep_shr: np.ndarray
    keep_hsr: np.ndarray
    off_hrs: np.ndarray
    inv_dist_hrs: np.ndarray
    keep_hrs: np.ndarray
    off_flat: np.ndarray
    rel_x_flat: np.ndarray
    rel_y_flat: np.ndarray
    sigma_inv_dist_flat: np.ndarray
    sensor_flat: np.ndarray


@functools.lru_cache(maxsize=32)
def _ray_tables(config: DepthSensorConfig, ppc: int, px: float, width_px: int) -> _RayTables:
    """The ray tables of sensors ``config`` on a padded heightmap of row stride ``width_px``
    (``px`` metres per pixel, ``ppc`` pixels per cell side). They depend on that geometry
    only, not on the scene's heights, so scenes of one padded width share them: cached (at
    most 32 widths, 0.36 MB each with the default sensors: ``default``'s layouts have 19),
    every array read-only. Only the flat pixel offsets depend on the width (``d_row *
    width_px + d_col``); the rest comes from :func:`_ray_geometry`."""
    g = _ray_geometry(config, ppc, px)
    off = g.off_shr * width_px + g.off_hrs  # the geometry holds d_row, d_col [h, s, r] there
    off_hrs = np.ascontiguousarray(off.transpose(0, 2, 1), dtype=np.int64)
    tables = dataclasses.replace(
        g,
        # Line of sight runs on [sample, robot, ray] batches (gathered as [:, headings]):
        # numpy's elementwise loops over the shifted sample slices are then contiguous and
        # about twice as fast as over a middle axis.
        off_shr=np.ascontiguousarray(off.transpose(1, 0, 2)),
        # The cache kernel walks each ray's samples in turn: [heading, ray, sample] tables.
        off_hrs=off_hrs,
        off_flat=off.reshape(-1),
    )
    for arr in (tables.off_shr, tables.off_hrs, tables.off_flat):
        arr.flags.writeable = False
    return tables


@functools.lru_cache(maxsize=4)
def _ray_geometry(config: DepthSensorConfig, ppc: int, px: float) -> _RayTables:
    """:func:`_ray_tables` but the offsets: ``off_shr`` and ``off_hrs`` hold each sample's
    pixel ``d_row`` and ``d_col`` ``[heading, sample, ray]`` instead (cached, read-only)."""
    n_rays = int(config.rays_per_sensor)
    fov = math.radians(config.fov_deg)
    rel = -0.5 * fov + (np.arange(n_rays) + 0.5) * (fov / n_rays)
    ray_rel = (SENSOR_CENTRES_RAD[:, None] + rel[None, :]).ravel()  # sensor-major
    n_total = ray_rel.size
    n_samples = math.floor((config.range_m - config.min_range_m) / config.sample_step_m) + 1
    dist = config.min_range_m + config.sample_step_m * np.arange(n_samples)
    sensor_of_ray = np.repeat(np.arange(4, dtype=np.uint8), n_rays)

    keep = _keep_masks(config, ppc, px, ray_rel.tobytes(), dist.tobytes())
    # Tables per heading, [heading, sample, ray], with a virtual sample 0 at the robot's
    # own pixel: it is never returned, and it keeps samples outside the scene (stored far
    # below the floor) from ever being visible, so no bounds test is needed.
    s1 = n_samples + 1
    d_row = np.zeros((8, s1, n_total), dtype=np.intp)
    d_col = np.zeros((8, s1, n_total), dtype=np.intp)
    inv_dist = np.empty((8, s1, n_total), dtype=np.float32)
    inv_dist[:, 0] = 1.0 / (0.5 * px)
    keep3 = np.zeros((8, s1, n_total), dtype=bool)
    rel = np.zeros((8, s1, n_total, 3), dtype=np.float32)
    for h in range(8):
        dr, dc = _ray_pixels(h, ray_rel, dist, px)
        d_row[h, 1:] = dr
        d_col[h, 1:] = dc
        d_px = np.maximum(np.hypot(dr, dc), 0.5)
        inv_dist[h, 1:] = 1.0 / (d_px * px)
        keep3[h, 1:] = keep[h].reshape(n_samples, n_total)
        rel[h, 1:, :, 0] = dc * px
        rel[h, 1:, :, 1] = dr * px
    tables = _RayTables(
        n_samples=n_samples,
        n_rays=n_total,
        sensor_of_ray=sensor_of_ray,
        off_shr=d_row,
        inv_dist_shr=np.ascontiguousarray(inv_dist.transpose(1, 0, 2)),
        keep_shr=np.ascontiguousarray(keep3.transpose(1, 0, 2)),
        keep_hsr=keep3,
        off_hrs=d_col,
        inv_dist_hrs=np.ascontiguousarray(inv_dist.transpose(0, 2, 1)),
        keep_hrs=np.ascontiguousarray(keep3.transpose(0, 2, 1)),
        off_flat=d_row.reshape(-1),
        rel_x_flat=np.ascontiguousarray(rel[..., 0]).reshape(-1),
        rel_y_flat=np.ascontiguousarray(rel[..., 1]).reshape(-1),
        sigma_inv_dist_flat=(inv_dist * np.float32(config.range_noise_m)).reshape(-1),
        sensor_flat=np.tile(sensor_of_ray, 8 * s1),
    )
    for arr in vars(tables).values():
        if isinstance(arr, np.ndarray):
            arr.flags.writeable = False
    return tables


# DepthSensors._shared_attrs per (class, id(config), px_per_cell, px_m, width_px), with the
# config (which keeps its id valid while cached).
_SENSOR_ATTRS: dict[tuple, tuple[DepthSensorConfig, dict]] = {}


class DepthSensors:
    """Precomputed ray tables of the four depth sensors for one scene."""

    def __init__(self, heights: PaddedHeights, config: DepthSensorConfig) -> None:
        """Build the per-heading ray tables.

        Args:
            heights: The padded heightmap (its ``pad_px`` must cover ``config.range_m``).
            config: Sensor geometry, thinning and noise.
        """
        self.config = config
        self.heights = heights
        px = heights.px_m
        if heights.pad_px * px < config.range_m + px:
            raise ValueError(
                f"padded heightmap border {heights.pad_px} px x {px} m is narrower than the "
                f"depth range {config.range_m} m"
            )
        key = (type(self), id(config), heights.px_per_cell, px, heights.width_px)
        shared = _SENSOR_ATTRS.get(key)
        if shared is None or shared[0] is not config:
            if len(_SENSOR_ATTRS) >= 64:
                _SENSOR_ATTRS.clear()
            shared = _SENSOR_ATTRS[key] = (config, self._shared_attrs(heights, config))
        # The tables and scalars below (read-only, shared by every scene of this geometry).
        self.__dict__.update(shared[1])
        self.n_samples: int
        self.n_rays: int
        self.sensor_of_ray: np.ndarray
        self.sensor_of_sample: np.ndarray
        """``uint8 [8 * S * R]``: sensor code of each table index ``heading * S * R + sample``."""
        self.points_args: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
        """:func:`_points_kernel`'s table arguments (after the store, before the noise)."""
        self._cache: dict[int, np.ndarray] | None = (
            {} if config.visibility_cache_poses > 0 else None
        )
        self.cache_hits = 0
        """Scans answered from the visibility cache (poses seen before)."""
        self.cache_misses = 0
        """Scans whose line of sight was computed."""

    @classmethod
    def _shared_attrs(cls, heights: PaddedHeights, config: DepthSensorConfig) -> dict[str, Any]:
        """The attributes that follow from the geometry and ``config`` alone: the ray tables
        of :func:`_ray_tables` and the float32 scalars of the kernels."""
        px = heights.px_m
        ppc = heights.px_per_cell
        t = _ray_tables(config, ppc, px, heights.width_px)
        s1 = t.n_samples + 1
        return {
            "n_samples": t.n_samples,
            "n_rays": t.n_rays,
            "sensor_of_ray": t.sensor_of_ray,
            "_s1": s1,
            "_off": t.off_shr,
            "_inv_dist": t.inv_dist_shr,
            "_keep": t.keep_shr,
            "_keep_per_heading": t.keep_hsr,
            "_off_hrs": t.off_hrs,
            "_inv_dist_hrs": t.inv_dist_hrs,
            "_keep_hrs": t.keep_hrs,
            "_off_flat": t.off_flat,
            "_loc_dtype": np.int16 if s1 * t.n_rays < 2**15 else np.int32,
            "_cache_cap": int(config.visibility_cache_poses),
            "_rel_x_flat": t.rel_x_flat,
            "_rel_y_flat": t.rel_y_flat,
            "_sigma_inv_dist_flat": t.sigma_inv_dist_flat,
            "_sensor_flat": t.sensor_flat,
            "sensor_of_sample": t.sensor_flat,
            "_cell_m": np.float32(px * ppc),
            "_centre_m": np.float32((ppc // 2 + 0.5) * px),  # the robot pixel's centre
            "_edge_step_m": np.float32(cls.EDGE_STEP_M),
            "_height_m": np.float32(config.height_m),
            "_sigma": np.float32(config.range_noise_m),
            "points_args": (t.rel_x_flat, t.rel_y_flat, t.sigma_inv_dist_flat, t.sensor_flat),
        }

    EDGE_STEP_M: float = 0.08
    """A visible sample whose surface is this much higher than the previous sample of its ray
    is a rising edge (the front of a wall or pile) and is always returned, thinned or not."""

    @property
    def samples_per_robot(self) -> int:
        """Samples evaluated per robot and scan (rays x samples per ray)."""
        return self.n_samples * self.n_rays

    def max_points_per_robot(self) -> int:
        """Points per robot and scan on open floor: the kept samples of a heading (rising
        edges can add a few more)."""
        return int(self._keep_per_heading.sum(axis=(1, 2)).max())

    def origins(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sensor origins of robots at cells ``(rows, cols)``.

        Returns:
            ``(pixel, origin)``: ``int64 [k]`` flat padded-heightmap index of each robot's
            centre pixel, and ``float32 [k, 3]`` world ``(x_m, y_m, z_m)`` of its sensors
            (``height_m`` above the ground under the robot).
        """
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        k = rows.shape[0]
        if k <= 8:
            # A few robots (a world's start): origin_of's scalar arithmetic gives the same
            # values (float64 products and sums rounded once to float32) at a fraction of
            # the dozen numpy calls.
            pixel = np.empty(k, dtype=np.int64)
            origin = np.empty((k, 3), dtype=np.float32)
            for i, (r, c) in enumerate(zip(rows.tolist(), cols.tolist(), strict=True)):
                pixel[i], origin[i, 0], origin[i, 1], origin[i, 2] = self.origin_of(r, c)
            return pixel, origin
        pixel = self.heights.robot_pixel(rows, cols)
        origin = np.empty((k, 3), dtype=np.float32)
        origin[:, 0] = cols * self._cell_m + self._centre_m
        origin[:, 1] = rows * self._cell_m + self._centre_m
        origin[:, 2] = self.heights.flat[pixel] + self._height_m
        return pixel, origin

    def _line_of_sight(
        self, pixel: np.ndarray, z0: np.ndarray, headings: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Returned samples of ``k`` poses: flat indices into ``[k, S, R]`` and their robot."""
        s1 = self._s1
        # Line of sight over the [S, k, R] batch.
        idx = self._off[:, headings]
        idx += pixel[None, :, None]
        h = self.heights.flat.take(idx)
        e = h - z0[None, :, None]
        e *= self._inv_dist[:, headings]
        # Running max along the samples: a log-step (Hillis-Steele) scan, ping-ponging two
        # buffers; several times faster than np.maximum.accumulate.
        run = e.copy()
        nxt = np.empty_like(e)
        shift = 1
        while shift < s1:
            nxt[:shift] = run[:shift]
            np.maximum(run[shift:], run[:-shift], out=nxt[shift:])
            run, nxt = nxt, run
            shift *= 2
        vis = e >= run
        # Rising edges (fronts of walls and piles) are returned even where thinned out.
        sel = self._keep[:, headings]
        sel[1:] |= h[1:] > h[:-1] + self._edge_step_m
        vis &= sel
        # Points grouped by robot: index the [k, S, R] order.
        f = np.flatnonzero(vis.transpose(1, 0, 2))
        return f, f // (s1 * self.n_rays)

    @staticmethod
    def _normals(
        rng: np.random.Generator, n: int, table: np.ndarray | NoiseTable | None
    ) -> np.ndarray:
        """``n`` standard normals (float32): a window of ``table`` at a random offset."""
        size = _table_size(table)
        if size < 2 * n:
            return rng.standard_normal(n, dtype=np.float32)
        start = int(rng.integers(0, size - n + 1))
        return _table_upto(table, start + n)[start : start + n].copy()

    def cache_args(self, k: int) -> tuple:
        """The visibility cache's arrays and geometry, as :func:`_lookup_kernel` takes them
        after its first four arguments, with room in the store for ``k`` new poses (the
        kernel does not grow it). Builds the cache on first use."""
        hgt = self.heights
        if not hasattr(self, "_pose_start"):
            n_rows = (hgt.flat.shape[0] // hgt.width_px - 2 * hgt.pad_px) // hgt.px_per_cell
            n_cols = (hgt.width_px - 2 * hgt.pad_px) // hgt.px_per_cell
            n_poses = n_rows * n_cols * 8 if self._cache_cap > 0 else 0
            self._pose_cols = n_cols
            self._pose_start = np.empty(n_poses, dtype=np.int64)
            self._pose_start.fill(-1)
            self._pose_len = np.zeros(n_poses, dtype=np.int64)
            self._store = np.empty(1 << 16, dtype=self._loc_dtype)
            self._store_h = np.empty(1 << 16, dtype=np.float32)
            self._store_state = np.zeros(2, dtype=np.int64)  # fill, poses cached
            self._tab_geometry = (
                self._off_hrs,
                self._inv_dist_hrs,
                self._keep_hrs,
                hgt.flat,
                self._edge_step_m,
                self._pose_start,
                self._pose_len,
            )
            self._tab_shape = (
                self._cache_cap,
                hgt.px_per_cell // 2 + hgt.pad_px,
                hgt.px_per_cell,
                hgt.width_px,
                self._pose_cols,
            )
        fill = int(self._store_state[0]) if self._cache_cap > 0 else 0
        need = fill + k * self._s1 * self.n_rays
        args = self.__dict__.get("_cache_args")
        if args is not None and need <= self._store.shape[0]:
            return args
        if need > self._store.shape[0]:
            # Double the store (the poses cached so far stay valid) until k poses fit.
            size = self._store.shape[0]
            while size < need:
                size *= 2
            fill = self._store.shape[0]
            grown = np.empty(size, dtype=self._store.dtype)
            grown[:fill] = self._store
            self._store = grown
            grown_h = np.empty(size, dtype=np.float32)
            grown_h[:fill] = self._store_h
            self._store_h = grown_h
        args = self._cache_args = (
            *self._tab_geometry,
            self._store,
            self._store_h,
            self._store_state,
            *self._tab_shape,
        )
        return args

    def _scan_jit(
        self,
        sel: np.ndarray,
        pixel: np.ndarray,
        origin: np.ndarray,
        headings: np.ndarray,
        ids: np.ndarray,
        rng: np.random.Generator,
        noise_table: np.ndarray | NoiseTable | None,
        looked_up: tuple[np.ndarray, np.ndarray, int, int, int] | None = None,
    ) -> DepthScan:
        """A scan of the poses ``sel`` (rows of ``pixel``, ``origin``, ``headings``, ``ids``)
        with the compiled kernels: the visible samples through the visibility cache (or
        ``looked_up``, the world's fused step kernel's result), the noise offset drawn from
        ``rng`` as the numpy path draws it, then the points."""
        if looked_up is None:
            looked_up = _lookup_kernel(sel, pixel, origin, headings, *self.cache_args(sel.shape[0]))
        starts, counts, hits, misses, n = looked_up
        if self._cache_cap > 0:  # (without a cache nothing is counted, as in numpy)
            self.cache_hits += hits
            self.cache_misses += misses
        noisy = bool(self._sigma > 0 and n > 0)
        normals, start = _EMPTY_F32, 0
        if noisy:
            normals, start = self._normal_window(rng, n, noise_table)
        points, robot, sensor = _points_kernel(
            sel,
            starts,
            counts,
            pixel,
            origin,
            headings,
            ids,
            self._store,
            self._store_h,
            *self.points_args,
            normals,
            start,
            noisy,
        )
        # (The frozen dataclass's fields set in its dict directly: its __init__ sets each
        # through object.__setattr__, twice the cost, once a step.)
        scan = _new_instance(DepthScan)
        scan.__dict__.update(points_m=points, robot=robot, sensor=sensor, counts=counts)
        return scan

    @staticmethod
    def _normal_window(
        rng: np.random.Generator, n: int, table: np.ndarray | NoiseTable | None
    ) -> tuple[np.ndarray, int]:
        """:meth:`_normals` as ``(array, offset)`` without the copy (same draws from ``rng``)."""
        size = _table_size(table)
        if size < 2 * n:
            return rng.standard_normal(n, dtype=np.float32), 0
        start = int(rng.integers(0, size - n + 1))
        return _table_upto(table, start + n), start

    def origin_of(self, row: int, col: int) -> tuple[int, float, float, float]:
        """Scalar :meth:`origins` of one cell: ``(pixel, x_m, y_m, z_m)`` (cheap per move)."""
        hgt = self.heights
        c0 = hgt.px_per_cell // 2 + hgt.pad_px
        pixel = (row * hgt.px_per_cell + c0) * hgt.width_px + col * hgt.px_per_cell + c0
        cell, centre = float(self._cell_m), float(self._centre_m)
        z = float(hgt.flat[pixel]) + float(self._height_m)
        return pixel, col * cell + centre, row * cell + centre, z

    def scan(
        self,
        rows: np.ndarray,
        cols: np.ndarray,
        headings: np.ndarray,
        robots: np.ndarray,
        rng: np.random.Generator,
        *,
        ins_error: np.ndarray | None = None,
    ) -> DepthScan:
        """Scan from ``k`` robot poses at once.

        Args:
            rows: ``int [k]`` cell rows of the robots.
            cols: ``int [k]`` cell cols.
            headings: ``int [k]`` headings 0..7.
            robots: ``int [k]`` robot ids stored in ``DepthScan.robot``.
            rng: Source of the range noise (drawn once per scan, in point order).
            ins_error: ``float [k, 3]`` INS error ``(dx_m, dy_m, dheading_rad)`` per robot:
                the points are placed with the erroneous pose (``None``: exact pose).

        Returns:
            The visible points, grouped by robot in the order given, with ``counts``.
        """
        pixel, origin = self.origins(rows, cols)
        return self.scan_from(
            pixel,
            origin,
            np.asarray(headings, dtype=np.int64),
            np.asarray(robots, dtype=np.int32),
            rng,
            ins_error=ins_error,
        )

    def scan_from(
        self,
        pixel: np.ndarray,
        origin: np.ndarray,
        headings: np.ndarray,
        robots: np.ndarray,
        rng: np.random.Generator,
        *,
        ins_error: np.ndarray | None = None,
        noise_table: np.ndarray | NoiseTable | None = None,
        looked_up: tuple[np.ndarray, np.ndarray, int, int, int] | None = None,
    ) -> DepthScan:
        """:meth:`scan` from precomputed :meth:`origins` (the world caches them per robot).

        Args:
            pixel: ``int64 [k]`` centre pixels from :meth:`origins`.
            origin: ``float32 [k, 3]`` sensor origins from :meth:`origins`.
            headings: ``int64 [k]`` headings.
            robots: ``int32 [k]`` robot ids.
            rng: Noise source.
            ins_error: ``float [k, 3]`` INS error per robot, as in :meth:`scan`.
            noise_table: Standard normals to take the range noise from, at an offset drawn
                from ``rng`` (see :func:`make_noise_table`); ``None`` draws fresh normals.
            looked_up: These poses' visible samples as :func:`_lookup_kernel` returned them
                (the world's step kernel looks them up; kernels only).
        """
        k = int(pixel.shape[0])
        if k == 0:
            return DepthScan(
                points_m=np.empty((0, 3), dtype=np.float32),
                robot=np.empty(0, dtype=np.int32),
                sensor=np.empty(0, dtype=np.uint8),
                counts=np.zeros(0, dtype=np.int64),
            )
        sr = self._s1 * self.n_rays
        z0 = origin[:, 2]
        cache = self._cache
        if jit.enabled() and origin.dtype == np.float32 and pixel.dtype.kind == "i":
            pixel = pixel.astype(np.int64, copy=False)
            origin = np.ascontiguousarray(origin)
            headings = headings.astype(np.int64, copy=False)
            sel = np.arange(k)
            if ins_error is None and robots.dtype == np.int32 and looked_up is None:
                return self._scan_jit(sel, pixel, origin, headings, robots, rng, noise_table)
            # INS noise places the points in numpy: the samples as table indices.
            if looked_up is None:
                looked_up = _lookup_kernel(sel, pixel, origin, headings, *self.cache_args(k))
            starts, counts, hits, misses, _ = looked_up
            if self._cache_cap > 0:
                self.cache_hits += hits
                self.cache_misses += misses
            ki = np.repeat(sel, counts)
            first = np.cumsum(counts) - counts
            pos = np.arange(ki.shape[0]) + (starts - first).take(ki)
            tab = (headings * sr).take(ki) + self._store.take(pos)
        elif cache is None:
            f, ki = self._line_of_sight(pixel, z0, headings)
            tab = f + ((headings - np.arange(k)) * sr).take(ki)
            counts = np.diff(np.searchsorted(ki, np.arange(k + 1)))
        else:
            # The scene is static, so which samples a pose sees never changes: cache the
            # returned sample indices per (pixel, heading); only the noise is drawn anew.
            keys = (pixel * 8 + headings).tolist()
            parts = [cache.get(key) for key in keys]
            miss = [i for i, part in enumerate(parts) if part is None]
            self.cache_misses += len(miss)
            self.cache_hits += k - len(miss)
            if miss:
                m = np.array(miss, dtype=np.int64)
                f_m, ki_m = self._line_of_sight(pixel[m], z0[m], headings[m])
                loc_m = (f_m - ki_m * sr).astype(self._loc_dtype)
                bounds = np.searchsorted(ki_m, np.arange(m.shape[0] + 1)).tolist()
                if len(cache) + len(miss) > self._cache_cap:
                    cache.clear()
                for j, i in enumerate(miss):
                    part = loc_m[bounds[j] : bounds[j + 1]].copy()
                    part.flags.writeable = False
                    cache[keys[i]] = part
                    parts[i] = part
            lens = [part.shape[0] for part in parts]
            counts = np.array(lens, dtype=np.int64)
            if k == 1:
                loc = parts[0]
                ki = np.zeros(lens[0], dtype=np.int64)
            else:
                loc = np.concatenate(parts)
                ki = np.repeat(np.arange(k), counts)
            tab = (headings * sr).take(ki)
            tab += loc
        # Planar (x, y, z) arrays: numpy broadcasting over [n, 3] rows is several times
        # slower than three flat loops.
        dx = self._rel_x_flat.take(tab)
        dy = self._rel_y_flat.take(tab)
        pix = pixel.take(ki)
        pix += self._off_flat.take(tab)
        dz = self.heights.flat.take(pix)
        dz -= z0.take(ki)
        n = tab.shape[0]
        if self._sigma > 0 and n > 0:
            # Gaussian noise on the horizontal range, the point moving along its beam.
            g = self._normals(rng, n, noise_table)
            g *= self._sigma_inv_dist_flat.take(tab)
            g += np.float32(1.0)
            dx *= g
            dy *= g
            dz *= g
        ox, oy, oz = origin[:, 0], origin[:, 1], z0
        if ins_error is not None:
            err = np.asarray(ins_error, dtype=np.float64)
            ox = ox + err[:, 0].astype(np.float32)
            oy = oy + err[:, 1].astype(np.float32)
            # The heading error turns the sensed points about the robot; y is south, so a
            # counter-clockwise map rotation by a is (x, y) -> (x c + y s, -x s + y c).
            ca = np.cos(err[:, 2]).astype(np.float32).take(ki)
            sa = np.sin(err[:, 2]).astype(np.float32).take(ki)
            dx, dy = dx * ca + dy * sa, dy * ca - dx * sa
        points = np.empty((n, 3), dtype=np.float32)
        np.add(dx, ox.take(ki), out=points[:, 0])
        np.add(dy, oy.take(ki), out=points[:, 1])
        np.add(dz, oz.take(ki), out=points[:, 2])
        return DepthScan(
            points_m=points,
            robot=robots.take(ki),
            sensor=self._sensor_flat.take(tab),
            counts=counts,
        )
