"""Traversability of a cell from its surface: the rule shared by ground truth and perception.

Ground truth (:func:`ground_truth_terrain`) fits a plane to the true heightmap samples of each
0.5 m cell; perception fits the same plane to noisy depth points. Both then call
:func:`classify_surface` with the same thresholds, so that terrain agreement measures sensing
and not two different rules.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from usarteam.scene import jit as _jit
from usarteam.scene.cells import CellClass


@dataclass(frozen=True)
class TerrainThresholds:
    """Thresholds of the open / climbable / non-climbable rule (a P3AT-like robot)."""

    open_slope_deg: float = 8.0
    """Steepest plane that still counts as open floor."""
    open_step_m: float = 0.05
    """Largest step (rise of the surface inside the cell, or above the floor) on open floor."""
    climb_slope_deg: float = 30.0
    """Steepest plane the robot can climb; steeper is non-climbable."""
    climb_step_m: float = 0.16
    """Largest step the robot can climb."""
    climb_height_m: float = 0.40
    """Highest surface above the floor the robot can be on (higher is non-climbable)."""


DEFAULT_THRESHOLDS = TerrainThresholds()


def classify_surface(
    slope_deg: np.ndarray,
    step_m: np.ndarray,
    height_m: np.ndarray,
    thresholds: TerrainThresholds = DEFAULT_THRESHOLDS,
) -> np.ndarray:
    """Classify cells from their fitted surface.

    Args:
        slope_deg: Slope of the least-squares plane of each cell, in degrees.
        step_m: Step height of each cell (largest rise of the surface within the cell).
        height_m: Mean surface height of each cell above the floor (z = 0).
        thresholds: The rule's thresholds.

    Returns:
        ``uint8`` array of :class:`CellClass` values (OPEN, CLIMBABLE or NON_CLIMBABLE), of the
        broadcast shape of the inputs.
    """
    t = thresholds
    if not (
        isinstance(slope_deg, np.ndarray)
        and isinstance(step_m, np.ndarray)
        and isinstance(height_m, np.ndarray)
        and slope_deg.shape == step_m.shape == height_m.shape
    ):
        slope_deg, step_m, height_m = np.broadcast_arrays(slope_deg, step_m, height_m)
    # Plain ints: numpy converts IntEnum members slowly (perception calls this per scan).
    out = np.full(slope_deg.shape, int(CellClass.CLIMBABLE), dtype=np.uint8)
    is_open = (
        (slope_deg <= t.open_slope_deg) & (step_m <= t.open_step_m) & (height_m <= t.open_step_m)
    )
    non_climb = (
        (slope_deg > t.climb_slope_deg) | (step_m > t.climb_step_m) | (height_m > t.climb_height_m)
    )
    out[is_open] = int(CellClass.OPEN)
    out[non_climb] = int(CellClass.NON_CLIMBABLE)
    return out


HEIGHTMAP_SAMPLE_M: float = 0.1
"""Spacing of heightmap samples (0.5 m cells with 5 samples per side)."""


def cell_surface_stats(
    heightmap_m: np.ndarray, px_per_cell: int, sample_m: float = HEIGHTMAP_SAMPLE_M
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit ``z = a x + b y + c`` to each cell's samples; return its slope, step and height.

    The fit is vectorised over all cells at once. The samples of a cell sit on a regular
    ``px_per_cell x px_per_cell`` grid, so with coordinates centred in the cell the normal
    equations decouple: ``a = sum(u z) / sum(u^2)``, ``b = sum(v z) / sum(v^2)``,
    ``c = mean(z)``.

    * ``slope_deg = atan(hypot(a, b))`` in degrees.
    * ``step_m = max(residual) - min(residual)`` with ``residual = z - plane``: the rise of the
      surface that the plane does not explain (a ledge, a body lying on the floor, a terrace).
      It only uses the cell's own samples, so a floor cell next to a wall stays a floor cell.
      Perception estimates the same quantity from the residuals of its fit to depth points.
    * ``height_m = c``: the mean height of the cell above the floor (z = 0).

    Args:
        heightmap_m: ``[rows * px_per_cell, cols * px_per_cell]`` surface heights in metres.
        px_per_cell: Samples per cell side.
        sample_m: Spacing of the samples in metres.

    Returns:
        ``(slope_deg, step_m, height_m)``, each ``float32 [rows, cols]``.
    """
    if heightmap_m.ndim != 2:
        raise ValueError(f"heightmap_m must be 2-D, got shape {heightmap_m.shape}")
    h_px, w_px = heightmap_m.shape
    p = int(px_per_cell)
    if p < 2 or h_px % p or w_px % p:
        raise ValueError(
            f"heightmap shape {heightmap_m.shape} is not a whole number of {p}x{p}-sample cells"
        )
    rows, cols = h_px // p, w_px // p
    # [rows, cols, p*p]: each cell's samples, row-major inside the cell.
    z = (
        heightmap_m.astype(np.float64, copy=False)
        .reshape(rows, p, cols, p)
        .transpose(0, 2, 1, 3)
        .reshape(rows, cols, p * p)
    )
    design, proj = _plane_design(p)
    # Orthogonal design: the least-squares solution is a plain projection.
    coef = z @ proj  # [rows, cols, 3] = (a, b, c)
    if _jit.enabled():
        from usarteam.scene import kernels  # the same step: max and min are exact

        step = kernels.step_kernel(z, coef @ design.T)
    else:
        resid = z - coef @ design.T
        step = (resid.max(axis=-1) - resid.min(axis=-1)).astype(np.float32)
    a, b, c = coef[..., 0], coef[..., 1], coef[..., 2]
    slope = np.degrees(np.arctan(np.hypot(a, b) / sample_m))
    return slope.astype(np.float32), step, c.astype(np.float32)


@functools.lru_cache(maxsize=8)
def _plane_design(p: int) -> tuple[np.ndarray, np.ndarray]:
    """The plane fit's design ``[p*p, 3]`` (``u``, ``v``, ``1`` per sample) and its projection
    ``design / sum(design**2, axis=0)`` (read-only; built once per ``p``)."""
    offs = np.arange(p, dtype=np.float64) - (p - 1) / 2.0  # sample offsets from the centre
    u = np.tile(offs, p)  # x offset (along cols) of each sample
    v = np.repeat(offs, p)  # y offset (along rows)
    design = np.stack([u, v, np.ones(p * p)], axis=1)  # [p*p, 3]
    proj = design / np.sum(design**2, axis=0)
    design.setflags(write=False)
    proj.setflags(write=False)
    return design, proj


def ground_truth_terrain(
    heightmap_m: np.ndarray,
    px_per_cell: int,
    thresholds: TerrainThresholds = DEFAULT_THRESHOLDS,
    sample_m: float = HEIGHTMAP_SAMPLE_M,
) -> np.ndarray:
    """Ground-truth class of every cell: plane fit of its true samples, then the shared rule.

    Args:
        heightmap_m: ``[rows * px_per_cell, cols * px_per_cell]`` surface heights in metres.
        px_per_cell: Samples per cell side.
        thresholds: Thresholds of :func:`classify_surface`.
        sample_m: Spacing of the samples in metres.

    Returns:
        ``uint8 [rows, cols]`` of :class:`CellClass` (OPEN, CLIMBABLE, NON_CLIMBABLE).
    """
    if _jit.enabled() and heightmap_m.ndim == 2:
        h_px, w_px = heightmap_m.shape
        p = int(px_per_cell)
        if p >= 2 and not h_px % p and not w_px % p:
            return terrain_of_block(
                heightmap_m, 0, 0, h_px // p, w_px // p, p, thresholds, sample_m
            )
    slope, step, height = cell_surface_stats(heightmap_m, px_per_cell, sample_m)
    return classify_surface(slope, step, height, thresholds)


def terrain_of_block(
    heightmap_m: np.ndarray,
    row0_px: int,
    col0_px: int,
    rows: int,
    cols: int,
    px_per_cell: int,
    thresholds: TerrainThresholds = DEFAULT_THRESHOLDS,
    sample_m: float = HEIGHTMAP_SAMPLE_M,
) -> np.ndarray:
    """:func:`ground_truth_terrain` of the ``rows x cols`` cells of ``heightmap_m`` whose
    first sample is ``(row0_px, col0_px)``, by one compiled kernel (numba on): the fit's sums
    run in sample order instead of OpenBLAS's, the classes are the reference's
    (``tests/test_scene_kernels_exact.py``, and every generated scene's digest)."""
    from usarteam.scene import kernels

    hm = heightmap_m
    if hm.dtype != np.float32 or not hm.flags.c_contiguous:
        hm = np.ascontiguousarray(hm, dtype=np.float32)
    design, proj = _plane_design(int(px_per_cell))
    out = np.empty((rows, cols), dtype=np.uint8)
    kernels.terrain_kernel(
        hm,
        int(row0_px),
        int(col0_px),
        int(rows),
        int(cols),
        int(px_per_cell),
        proj,
        design,
        float(sample_m),
        _threshold_array(thresholds),
        out,
    )
    return out


@functools.lru_cache(maxsize=8)
def _threshold_array(t: TerrainThresholds) -> np.ndarray:
    """``float32 [5]`` thresholds as :func:`classify_surface` compares them with float32
    arrays: ``open_slope, open_step, climb_slope, climb_step, climb_height``."""
    a = np.array(
        [t.open_slope_deg, t.open_step_m, t.climb_slope_deg, t.climb_step_m, t.climb_height_m],
        dtype=np.float32,
    )
    a.setflags(write=False)
    return a


def traversable(terrain: np.ndarray) -> np.ndarray:
    """``bool`` mask of cells a robot may drive on (OPEN or CLIMBABLE)."""
    # Plain ints: numpy converts IntEnum members slowly (a fresh layout asks twice).
    return (terrain == _OPEN) | (terrain == _CLIMBABLE)


_OPEN = int(CellClass.OPEN)
_CLIMBABLE = int(CellClass.CLIMBABLE)


FOUR_CONNECTIVITY: np.ndarray = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)
"""Structuring element of reachability. Robots move to their 8 neighbours, but a diagonal move
needs both orthogonal neighbours traversable (no corner cutting), so every diagonal move can be
replaced by two orthogonal ones: 8-moves without corner cutting reach exactly the 4-connected
component."""


def reachable_from(passable: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Cells of ``passable`` 4-connected to any ``True`` cell of ``seeds`` (itself passable).

    Args:
        passable: ``bool [rows, cols]``.
        seeds: ``bool [rows, cols]`` start cells; seeds outside ``passable`` are ignored.

    Returns:
        ``bool [rows, cols]``.
    """
    if (
        _jit.enabled()
        and passable.dtype == np.bool_
        and seeds.dtype == np.bool_
        and passable.ndim == 2
        and passable.shape == seeds.shape
    ):
        from usarteam.scene import kernels  # the same cells by a compiled flood fill

        reach = np.empty(passable.shape, dtype=bool)
        kernels.reachable_kernel(passable, seeds, reach)
        return reach
    from scipy import ndimage  # local import keeps module import light

    labels, n = ndimage.label(passable, structure=FOUR_CONNECTIVITY)
    hit = np.zeros(n + 1, dtype=bool)  # a lookup table by label (np.isin sorts: slower)
    hit[labels[seeds & passable]] = True
    hit[0] = False
    return hit[labels]
