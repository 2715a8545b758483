"""Rasterise rubble, victims and distractors into the heightmap and the albedo.

Everything here writes into full-scene arrays in place, at ``px_per_cell`` samples per cell
(0.1 m). Shapes are fixed functions of an object's kind, footprint and height; only surface
texture (colour noise, pile roughness) draws on the ``numpy.random.Generator`` passed in, so a
scenario file with a seed always renders to the same arrays.

Colours are chosen so that only victims' skin and the distractors (wood, cardboard) are
skin-like: floors, concrete and walls are neutral greys (their noise changes brightness only,
never the hue), furniture is desaturated blue/green-grey, clothes are saturated or dark.
"""

from __future__ import annotations

import functools

import numpy as np

from usarteam.scene import jit as _jit
from usarteam.scene.cells import HEADING_DELTAS, DistractorKind, ObjectKind
from usarteam.scene.types import Distractor, RubbleObject, Victim

PX_M: float = 0.1
"""Heightmap sample spacing in metres."""

STRUCTURAL_WALL_HEIGHT_M: float = 2.0
"""Height of the structural walls between regions."""

# --- colours (RGB) ---------------------------------------------------------------------------
FLOOR_RGB = (112, 114, 120)
HALL_FLOOR_RGB = (124, 126, 132)
STRUCTURAL_WALL_RGB = (196, 196, 202)
CONCRETE_RGB = (150, 150, 153)
"""Climbable concrete piles, and the debris that covers victims."""
NC_PILE_RGB = (116, 116, 120)
WALL_SEGMENT_RGB = (172, 172, 178)
FURNITURE_RGBS = ((84, 96, 112), (78, 92, 84), (70, 72, 80), (96, 100, 110))
SKIN_RGB = (225, 175, 145)
CLOTH_RGBS = ((50, 70, 130), (60, 105, 70), (150, 35, 45), (95, 95, 105), (40, 40, 45))
WOOD_RGB = (185, 135, 90)
CARDBOARD_RGB = (200, 160, 115)

# --- shapes ----------------------------------------------------------------------------------
CLIMBABLE_SLOPE_DEG: float = 16.0
"""Flank slope of a climbable pile (the robot climbs up to 30 deg)."""
CLIMBABLE_RIM_M: float = 0.04
"""Low step at the rim of a climbable pile, so its cells never look like open floor."""
CLIMBABLE_TERRACE_M: float = 0.03
"""Climbable piles are terraced into steps of this height ("low steps")."""
NC_SLOPE_DEG: float = 55.0
"""Flank slope of a non-climbable pile."""
NC_RIM_M: float = 0.10
COVER_RAISE_M: float = 0.03
"""Debris lying on a victim's covered skin raises the surface by this much."""


def boundary_distance_px(h_px: int, w_px: int) -> np.ndarray:
    """Chebyshev distance (in samples) of each sample of a footprint to its boundary."""
    i = np.arange(h_px)[:, None]
    j = np.arange(w_px)[None, :]
    return np.minimum(np.minimum(i, h_px - 1 - i), np.minimum(j, w_px - 1 - j)).astype(np.float64)


def _grey_texture(
    rgb: tuple[int, int, int], shape: tuple[int, int], noise: int, rng: np.random.Generator
) -> np.ndarray:
    """``uint8 [h, w, 3]`` of ``rgb`` with brightness-only noise (the hue never changes)."""
    delta = rng.integers(-noise, noise + 1, size=shape)
    return _grey_levels(tuple(int(v) for v in rgb), int(noise))[delta + noise]


@functools.lru_cache(maxsize=64)
def _grey_levels(rgb: tuple[int, int, int], noise: int) -> np.ndarray:
    """``uint8 [2 noise + 1, 3]``: ``clip(rgb + k, 0, 255)`` for ``k = -noise .. noise`` (the
    texture's colours, looked up by its noise instead of computed per sample)."""
    k = np.arange(-noise, noise + 1)[:, None]
    out = np.clip(np.asarray(rgb, dtype=np.int32) + k, 0, 255).astype(np.uint8)
    out.setflags(write=False)
    return out


def _tinted_texture(
    rgb: tuple[int, int, int],
    shape: tuple[int, int],
    scale: float,
    noise: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """``rgb`` scaled by ``scale`` with small independent per-channel noise."""
    base = np.asarray(rgb, dtype=np.float64) * scale
    delta = rng.integers(-noise, noise + 1, size=(*shape, 3))
    return np.clip(np.rint(base) + delta, 0, 255).astype(np.uint8)


def paint_floor(
    albedo: np.ndarray,
    px_rows: slice,
    px_cols: slice,
    rgb: tuple[int, int, int],
    rng: np.random.Generator,
) -> None:
    """Paint a floor texture into ``albedo[px_rows, px_cols]``."""
    view = albedo[px_rows, px_cols]
    if _jit.enabled() and albedo.dtype == np.uint8:
        from usarteam.scene import kernels  # the same draws, written in place

        levels = _grey_levels(tuple(int(v) for v in rgb), 6)
        kernels.grey_texture_kernel(rng, view, levels, 6)
        return
    view[...] = _grey_texture(rgb, view.shape[:2], 6, rng)


def _climbable_z(d: np.ndarray, height_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Terraced pyramid of a climbable pile: rim step, gentle flanks, capped at ``height_m``."""
    rise = np.tan(np.radians(CLIMBABLE_SLOPE_DEG)) * (d + 0.5) * PX_M
    z = CLIMBABLE_RIM_M + rise + rng.uniform(-0.01, 0.01, size=d.shape)
    z = np.ceil(z / CLIMBABLE_TERRACE_M) * CLIMBABLE_TERRACE_M
    return np.minimum(z, np.maximum(height_m, CLIMBABLE_RIM_M + CLIMBABLE_TERRACE_M))


def object_surface(
    kind: ObjectKind, h_px: int, w_px: int, height_m: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Surface height and colour of one rubble object over its footprint.

    Args:
        kind: Object kind.
        h_px: Footprint height in samples.
        w_px: Footprint width in samples.
        height_m: Peak (piles) or top (walls, furniture) height.
        rng: Texture noise.

    Returns:
        ``(z_m float64 [h_px, w_px], rgb uint8 [h_px, w_px, 3])``.
    """
    d = boundary_distance_px(h_px, w_px)
    if kind == ObjectKind.CLIMBABLE_PILE:
        z = _climbable_z(d, np.asarray(height_m), rng)
        rgb = _grey_texture(CONCRETE_RGB, d.shape, 14, rng)
    elif kind == ObjectKind.NON_CLIMBABLE_PILE:
        rise = np.tan(np.radians(NC_SLOPE_DEG)) * (d + 0.5) * PX_M
        z = NC_RIM_M + rise + rng.uniform(-0.04, 0.04, size=d.shape)
        z = np.clip(z, NC_RIM_M, max(height_m, NC_RIM_M))
        rgb = _grey_texture(NC_PILE_RGB, d.shape, 14, rng)
    elif kind == ObjectKind.WALL:
        z = np.full(d.shape, height_m) + rng.uniform(-0.02, 0.0, size=d.shape)
        rgb = _grey_texture(WALL_SEGMENT_RGB, d.shape, 6, rng)
    elif kind == ObjectKind.FURNITURE:
        z = np.full(d.shape, height_m)
        base = FURNITURE_RGBS[int(rng.integers(len(FURNITURE_RGBS)))]
        rgb = _grey_texture(base, d.shape, 5, rng)
    else:  # pragma: no cover - ObjectKind is closed
        raise ValueError(f"unknown object kind {kind!r}")
    return z, rgb


def render_object(
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    obj: RubbleObject,
    px_per_cell: int,
    rng: np.random.Generator,
) -> None:
    """Rasterise ``obj`` into the arrays (surface = max of what is there and the object)."""
    p = px_per_cell
    if _jit.enabled() and heightmap_m.dtype == np.float32 and albedo.dtype == np.uint8:
        from usarteam.scene import kernels  # the same draws and values in one compiled pass

        kernels.render_object_kernel(
            rng,
            heightmap_m,
            albedo,
            int(obj.kind),
            int(obj.row0),
            int(obj.col0),
            int(obj.row1),
            int(obj.col1),
            float(obj.height_m),
            p,
            kernels.SURFACE_CONSTANTS,
            kernels.SURFACE_COLOURS,
        )
        return
    rs = slice(obj.row0 * p, obj.row1 * p)
    cs = slice(obj.col0 * p, obj.col1 * p)
    z, rgb = object_surface(
        obj.kind, (obj.row1 - obj.row0) * p, (obj.col1 - obj.col0) * p, obj.height_m, rng
    )
    hv = heightmap_m[rs, cs]
    top = z >= hv
    hv[top] = z[top]
    albedo[rs, cs][top] = rgb[top]


def render_unit_piles(
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    cells: np.ndarray,
    heights_m: np.ndarray,
    px_per_cell: int,
    rng: np.random.Generator,
) -> None:
    """Rasterise many one-cell climbable piles at once (the generator's fill debris).

    Same shape as :func:`render_object` of a 1x1 ``CLIMBABLE_PILE``; only the noise is drawn
    in one batch.

    Args:
        heightmap_m: Scene heights, written in place.
        albedo: Scene colours, written in place.
        cells: ``int [k, 2]`` ``(row, col)`` of the piles.
        heights_m: ``float [k]`` height caps.
        px_per_cell: Samples per cell side.
        rng: Texture noise.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    k, p = len(cells), px_per_cell
    if k == 0:
        return
    if _jit.enabled() and heightmap_m.dtype == np.float32 and albedo.dtype == np.uint8:
        from usarteam.scene import kernels

        kernels.render_unit_piles_kernel(
            rng,
            heightmap_m,
            albedo,
            np.ascontiguousarray(cells),
            np.ascontiguousarray(heights_m, dtype=np.float64).reshape(-1),
            int(p),
            kernels.SURFACE_CONSTANTS,
            kernels.SURFACE_COLOURS,
        )
        return
    d = np.broadcast_to(boundary_distance_px(p, p), (k, p, p))
    z = _climbable_z(d, np.asarray(heights_m, dtype=np.float64)[:, None, None], rng)
    rgb = _grey_texture(CONCRETE_RGB, (k, p, p), 14, rng)
    off = np.arange(p)
    py = cells[:, 0, None, None] * p + off[None, :, None]
    px = cells[:, 1, None, None] * p + off[None, None, :]
    py, px = np.broadcast_arrays(py, px)
    top = z >= heightmap_m[py, px]
    heightmap_m[py[top], px[top]] = z[top]
    albedo[py[top], px[top]] = rgb[top]


# --- victims ---------------------------------------------------------------------------------
# Body template, 10 samples (1.0 m) from feet (t = 0) to head (t = 9), 5 samples across.
# The body is a 0.3 m wide central strip with the arms beside the torso, so that every body
# cell keeps some floor beside it: the residual step of the plane fit is the body height
# (> the climbable step), which makes victim cells NON_CLIMBABLE in the ground truth.
_BODY_LEN = 10
_BODY_WID = 5
_T_HEIGHT = np.zeros((_BODY_LEN, _BODY_WID))
_T_PART = np.zeros((_BODY_LEN, _BODY_WID), dtype=np.int8)  # 0 none, 1 skin, 2 clothes
_T_HEIGHT[0:6, 1:4] = 0.19  # legs
_T_PART[0:6, 1:4] = 2
_T_HEIGHT[0, 1:4:2] = 0.17  # bare feet
_T_PART[0, 1:4:2] = 1
_T_HEIGHT[5:8, 1:4] = 0.24  # torso
_T_PART[5:8, 1:4] = 2
_T_HEIGHT[5:8, 0] = _T_HEIGHT[5:8, 4] = 0.11  # bare arms
_T_PART[5:8, 0] = _T_PART[5:8, 4] = 1
_T_HEIGHT[8:10, 1:4] = 0.21  # head
_T_PART[8:10, 1:4] = 1


def victim_cells(victim: Victim) -> tuple[tuple[int, int], tuple[int, int]]:
    """The two cells a victim's body lies on: ``(head cell, feet cell)``.

    The head lies on the pose cell ``(row, col)``; the body extends against the heading (the
    heading points from the feet to the head), so the feet are on
    ``(row, col) - HEADING_DELTAS[heading]``. A diagonal body also touches the two cells
    beside that diagonal.
    """
    dr, dc = (int(v) for v in HEADING_DELTAS[int(victim.heading) % 8])
    return (victim.row, victim.col), (victim.row - dr, victim.col - dc)


def victim_footprint_cells(victim: Victim) -> list[tuple[int, int]]:
    """Every cell whose samples the victim's body may touch."""
    (hr, hc), (fr, fc) = victim_cells(victim)
    cells = {(hr, hc), (fr, fc), (hr, fc), (fr, hc)}
    return sorted(cells)


def _victim_raster(
    victim: Victim, px_per_cell: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Samples of the body: ``(py, px, height_m, part)`` arrays (global sample indices).

    The body's shape depends only on the heading and ``px_per_cell`` (every coordinate below
    is a small multiple of 0.5, so the offsets from the cells' corner are exact wherever the
    victim lies): it is computed once per heading and shifted to the victim.
    """
    (hr, hc), (fr, fc) = victim_cells(victim)
    p = int(px_per_cell)
    oy, ox, height, part = _victim_template(int(victim.heading) % 8, p)
    return oy + min(hr, fr) * p, ox + min(hc, fc) * p, height, part


@functools.lru_cache(maxsize=64)
def _victim_template(
    heading: int, px_per_cell: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_victim_raster` of a victim with heading ``heading`` whose cells' corner is
    sample ``(0, 0)`` (read-only arrays)."""
    dr, dc = (int(v) for v in HEADING_DELTAS[heading])
    hr, hc = max(dr, 0), max(dc, 0)  # head cell such that min(head, feet) is cell (0, 0)
    out = _victim_raster_at(hr, hc, hr - dr, hc - dc, heading, px_per_cell)
    for a in out:
        a.setflags(write=False)
    return out


def _victim_raster_at(
    hr: int, hc: int, fr: int, fc: int, heading: int, px_per_cell: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The body's samples for head cell ``(hr, hc)`` and feet cell ``(fr, fc)``."""
    p = px_per_cell
    r0, r1 = min(hr, fr) * p, (max(hr, fr) + 1) * p
    c0, c1 = min(hc, fc) * p, (max(hc, fc) + 1) * p
    py, px = np.mgrid[r0:r1, c0:c1]
    # Body centre: midpoint of the two cell centres, in sample units.
    cy = ((hr + fr) / 2.0 + 0.5) * p
    cx = ((hc + fc) / 2.0 + 0.5) * p
    dy = py + 0.5 - cy
    dx = px + 0.5 - cx
    ang = np.pi / 4.0 * heading
    ux, uy = np.cos(ang), -np.sin(ang)  # heading unit vector in (x=col, y=row) samples
    t = dx * ux + dy * uy  # along the body, towards the head
    s = -dx * uy + dy * ux  # across
    scale = p / 5.0  # the template is drawn for 5 samples per cell
    ti = np.floor(t / scale + _BODY_LEN / 2.0).astype(np.int64)
    si = np.floor(s / scale + _BODY_WID / 2.0).astype(np.int64)
    inside = (ti >= 0) & (ti < _BODY_LEN) & (si >= 0) & (si < _BODY_WID)
    py, px, ti, si = py[inside], px[inside], ti[inside], si[inside]
    part = _T_PART[ti, si]
    keep = part > 0
    return py[keep], px[keep], _T_HEIGHT[ti, si][keep], part[keep]


def render_victim(
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    victim: Victim,
    px_per_cell: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Rasterise a victim: body heights, skin and clothes; cover part of the skin with debris.

    ``round(covered_fraction * n_skin)`` skin samples, drawn at random, are painted concrete
    and raised by :data:`COVER_RAISE_M`.

    Returns:
        ``int64 [k, 2]`` sample indices ``(py, px)`` of the skin that stays visible.
    """
    py, px, hz, part = _victim_raster(victim, px_per_cell)
    if _jit.enabled() and heightmap_m.dtype == np.float32 and albedo.dtype == np.uint8:
        from usarteam.scene import kernels

        n_skin = int(np.count_nonzero(part == 1))
        visible = np.empty(n_skin, dtype=np.int64)
        m = kernels.render_victim_kernel(
            rng,
            heightmap_m,
            albedo,
            py,
            px,
            hz,
            part,
            round(float(victim.covered_fraction) * n_skin),
            _SKIN_RGB_ARRAY,
            _CLOTH_RGB_ARRAY,
            _CONCRETE_RGB_ARRAY,
            np.float32(COVER_RAISE_M),
            visible,
        )
        return np.stack([py[visible[:m]], px[visible[:m]]], axis=1)
    base = heightmap_m[py, px]
    heightmap_m[py, px] = np.maximum(base, base + hz)
    skin = part == 1
    n = int(py.size)
    skin_scale = float(rng.uniform(0.85, 1.04))
    cloth = CLOTH_RGBS[int(rng.integers(len(CLOTH_RGBS)))]
    albedo[py[skin], px[skin]] = _tinted_texture(SKIN_RGB, (int(skin.sum()),), skin_scale, 5, rng)
    albedo[py[~skin], px[~skin]] = _tinted_texture(cloth, (n - int(skin.sum()),), 1.0, 6, rng)
    skin_idx = np.flatnonzero(skin)
    n_cover = round(float(victim.covered_fraction) * skin_idx.size)
    covered = rng.permutation(skin_idx)[:n_cover]
    if covered.size:
        heightmap_m[py[covered], px[covered]] += COVER_RAISE_M
        albedo[py[covered], px[covered]] = _grey_texture(
            CONCRETE_RGB, (int(covered.size),), 14, rng
        )
    keep = skin.copy()  # np.setdiff1d(skin_idx, covered): the skin left uncovered, in order
    keep[covered] = False
    visible = np.flatnonzero(keep)
    return np.stack([py[visible], px[visible]], axis=1)


_SKIN_RGB_ARRAY = np.array(SKIN_RGB, dtype=np.float64)
_CLOTH_RGB_ARRAY = np.array(CLOTH_RGBS, dtype=np.float64)
_CONCRETE_RGB_ARRAY = np.array(CONCRETE_RGB, dtype=np.int64)


def victim_skin_count() -> int:
    """Number of skin samples of a victim drawn at 5 samples per cell, heading east."""
    return int((_T_PART == 1).sum())


# --- distractors -----------------------------------------------------------------------------
DISTRACTOR_HEIGHT_M = {DistractorKind.WOOD: 0.025, DistractorKind.CARDBOARD: 0.02}
"""Distractors lie flat on the floor: their cells stay OPEN in the ground truth."""


def render_distractor(
    heightmap_m: np.ndarray,
    albedo: np.ndarray,
    distractor: Distractor,
    px_per_cell: int,
    rng: np.random.Generator,
) -> None:
    """Rasterise a flat skin-coloured object (a plank or a sheet of cardboard) in its cell."""
    p = px_per_cell
    if distractor.kind == DistractorKind.WOOD:
        long_px, short_px = max(1, round(0.8 * p)), max(1, round(0.4 * p))
        h_px, w_px = (long_px, short_px) if rng.random() < 0.5 else (short_px, long_px)
        rgb = WOOD_RGB
    else:
        h_px = w_px = max(1, round(0.6 * p))
        rgb = CARDBOARD_RGB
    oy = int(rng.integers(0, p - h_px + 1))
    ox = int(rng.integers(0, p - w_px + 1))
    rs = slice(distractor.row * p + oy, distractor.row * p + oy + h_px)
    cs = slice(distractor.col * p + ox, distractor.col * p + ox + w_px)
    heightmap_m[rs, cs] += DISTRACTOR_HEIGHT_M[DistractorKind(distractor.kind)]
    albedo[rs, cs] = _tinted_texture(rgb, (h_px, w_px), float(rng.uniform(0.92, 1.05)), 6, rng)
