"""Hand-made scenes for the world tests: a flat floor with boxes, ramps and colour patches."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from usarteam.scene.cells import CellClass
from usarteam.scene.traversability import classify_surface
from usarteam.scene.types import Pose, Scene

FLOOR_RGB = (110, 110, 115)
BOX_RGB = (90, 80, 70)
SKIN_RGB = (225, 170, 140)

Box = tuple[int, int, int, int, float]
"""``(row0, col0, row1, col1, height_m)`` in cells, end exclusive."""
Ramp = tuple[int, int, int, int, float]
"""``(row0, col0, row1, col1, rise_m)``: height grows linearly with col from 0 to ``rise_m``."""
Patch = tuple[int, int, int, int, tuple[int, int, int]]
"""``(row0, col0, row1, col1, rgb)`` albedo patch in cells, end exclusive."""


def terrain_from_heightmap(heightmap_m: np.ndarray, px_per_cell: int, px_m: float) -> np.ndarray:
    """Ground truth per cell: least-squares plane of the cell's samples, then the shared rule."""
    hp, wp = heightmap_m.shape
    rows, cols = hp // px_per_cell, wp // px_per_cell
    z = heightmap_m.reshape(rows, px_per_cell, cols, px_per_cell).transpose(0, 2, 1, 3)
    z = z.reshape(rows, cols, -1).astype(np.float64)
    yy, xx = np.meshgrid(np.arange(px_per_cell), np.arange(px_per_cell), indexing="ij")
    design = np.stack([xx.ravel() * px_m, yy.ravel() * px_m, np.ones(xx.size)], axis=1)
    coef, *_ = np.linalg.lstsq(design, z.reshape(-1, z.shape[-1]).T, rcond=None)
    coef = coef.T.reshape(rows, cols, 3)
    slope_deg = np.degrees(np.arctan(np.hypot(coef[..., 0], coef[..., 1])))
    resid = z - np.einsum("ij,rcj->rci", design, coef)
    step_m = resid.max(axis=-1) - resid.min(axis=-1)
    height_m = z.mean(axis=-1)
    return classify_surface(slope_deg, step_m, height_m)


def make_scene(
    rows: int,
    cols: int,
    *,
    starts: Sequence[tuple[int, int, int]] = ((1, 1, 0),),
    boxes: Sequence[Box] = (),
    ramps: Sequence[Ramp] = (),
    patches: Sequence[Patch] = (),
    cell_size_m: float = 0.5,
    px_per_cell: int = 5,
    name: str = "test",
) -> Scene:
    """A ``rows x cols`` flat scene with the given boxes, ramps, colour patches and starts."""
    ppc = px_per_cell
    px_m = cell_size_m / ppc
    hm = np.zeros((rows * ppc, cols * ppc), dtype=np.float32)
    albedo = np.empty((rows * ppc, cols * ppc, 3), dtype=np.uint8)
    albedo[:] = FLOOR_RGB
    for r0, c0, r1, c1, height in boxes:
        hm[r0 * ppc : r1 * ppc, c0 * ppc : c1 * ppc] = height
        albedo[r0 * ppc : r1 * ppc, c0 * ppc : c1 * ppc] = BOX_RGB
    for r0, c0, r1, c1, rise in ramps:
        n = (c1 - c0) * ppc
        ramp = ((np.arange(n) + 0.5) / n * rise).astype(np.float32)
        hm[r0 * ppc : r1 * ppc, c0 * ppc : c1 * ppc] = ramp[None, :]
    for r0, c0, r1, c1, rgb in patches:
        albedo[r0 * ppc : r1 * ppc, c0 * ppc : c1 * ppc] = rgb
    terrain = terrain_from_heightmap(hm, ppc, px_m)
    return Scene(
        name=name,
        cell_size_m=cell_size_m,
        px_per_cell=ppc,
        heightmap_m=hm,
        albedo=albedo,
        terrain=terrain,
        region=np.zeros((rows, cols), dtype=np.int16),
        accessible=terrain != CellClass.NON_CLIMBABLE,
        subscenes=(),
        doorways=(),
        objects=(),
        victims=(),
        distractors=(),
        starts=tuple(Pose(r, c, h) for r, c, h in starts),
    )


def walled_scene(
    rows: int = 12,
    cols: int = 12,
    *,
    starts: Sequence[tuple[int, int, int]] = ((2, 2, 0),),
    boxes: Sequence[Box] = (),
    ramps: Sequence[Ramp] = (),
    patches: Sequence[Patch] = (),
) -> Scene:
    """:func:`make_scene` with a 1-cell, 1 m high wall around the border."""
    border: list[Box] = [
        (0, 0, 1, cols, 1.0),
        (rows - 1, 0, rows, cols, 1.0),
        (0, 0, rows, 1, 1.0),
        (0, cols - 1, rows, cols, 1.0),
    ]
    return make_scene(
        rows, cols, starts=starts, boxes=[*border, *boxes], ramps=ramps, patches=patches
    )


def cell_counts(points_m: np.ndarray, shape: tuple[int, int], cell_size_m: float) -> np.ndarray:
    """Number of points falling in each cell of a ``shape`` grid."""
    r = np.floor(points_m[:, 1] / cell_size_m).astype(np.int64)
    c = np.floor(points_m[:, 0] / cell_size_m).astype(np.int64)
    ok = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
    return np.bincount(r[ok] * shape[1] + c[ok], minlength=shape[0] * shape[1]).reshape(shape)
