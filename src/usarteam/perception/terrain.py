"""Terrain classification by a least-squares plane fit of the depth points of each cell.

Paper section 4.2: "Terrain classification is accomplished by fitting a plane to the 3D data
using a least-squares method." For every ``(robot, cell)`` pair of one :class:`DepthScan` we
fit ``z = a x + b y + c`` to that robot's points in that cell, then derive

- ``slope_deg = atan(hypot(a, b))``, the inclination of the plane;
- ``step_m``, the rise of the surface inside the cell that the plane does not explain (see
  :class:`PlaneFitConfig` for the estimator and why it is robust to sensor noise);
- ``height_m``, the mean ``z`` of the points (height above the floor, ``z = 0``);

and classify them with :func:`usarteam.scene.traversability.classify_surface`, the one rule
shared with the ground truth, with the same :class:`TerrainThresholds`:

=====================  =======  =========================================================
threshold              default  meaning
=====================  =======  =========================================================
``open_slope_deg``     8.0      steepest plane still counted as open floor
``open_step_m``        0.04     largest step / height above the floor on open floor
``climb_slope_deg``    30.0     steepest climbable plane; steeper is non-climbable
``climb_step_m``       0.16     largest climbable step; higher is non-climbable
``climb_height_m``     0.40     highest surface a robot can be on; higher is non-climbable
=====================  =======  =========================================================

(The defaults live in ``usarteam.scene.traversability.DEFAULT_THRESHOLDS``; this table mirrors
them and ``docs/perception.md`` documents the same numbers.)

Speed. Everything is vectorised over the whole scan (many robots at once): one combined
``(robot, cell)`` key per point, the sufficient statistics of the fit are accumulated with
a sparse product over that key, and the normal equations are solved in closed form for all
groups at once; the step (max minus min residual, the ground truth's definition) takes one more
vectorised pass (``np.maximum.at`` / ``np.minimum.at``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.sparse import csc_array

from usarteam.scene.cells import CellClass
from usarteam.scene.traversability import (
    DEFAULT_THRESHOLDS,
    TerrainThresholds,
    classify_surface,
)
from usarteam.world.types import DepthScan

__all__ = [
    "DEFAULT_PLANE_FIT",
    "CellPlanes",
    "PlaneFitConfig",
    "TerrainClassifier",
    "TerrainObservation",
    "classify_terrain",
    "fit_cell_planes",
]


@dataclass(frozen=True)
class PlaneFitConfig:
    """How the per-cell plane fit turns points into slope and step estimates."""

    min_spread_m: float = 0.04
    """Smallest standard deviation of the points along the minor axis of their xy footprint.
    Below it the points are (nearly) collinear, the plane's tilt across the line is not
    determined, and the cell is left unobserved rather than guessed."""
    step_method: Literal["range", "rms"] = "range"
    """``"range"`` (default): the ground truth's definition, max minus min residual of the
    plane fit, less a noise allowance of ``range_noise_k * noise_sigma_m`` (one extra pass over
    the points). ``"rms"``: ``step_rms_scale * sqrt(max(0, s^2 - noise_sigma_m^2))`` with
    ``s^2`` the unbiased residual variance, computed from the sufficient statistics alone (no
    extra pass; exact for a step through the middle of a cell, but it underestimates a step
    over a small part of a cell, e.g. a victim's body, so it agrees less with the ground
    truth)."""
    min_points_tall: int = 1
    """A cell with fewer points than needed for a plane is still classified NON_CLIMBABLE when
    it has at least this many points and their mean height exceeds ``climb_height_m``: the
    front edge of a wall or of tall furniture, whose top is above the sensors and so yields
    only one or two points per ray. Its ``slope_deg`` and ``step_m`` are NaN (not fitted)."""
    noise_sigma_m: float = 0.003
    """Effective vertical noise of the points about the true surface. The depth sensors' range
    noise (1 cm) acts along the beam, which is nearly horizontal, so its vertical part is a few
    millimetres."""
    range_noise_k: float = 2.0
    """``"range"``: noise allowance in units of ``noise_sigma_m`` (range of ~6 noisy points
    is about 2.5 sigma)."""
    step_rms_scale: float = 4.0
    """``"rms"``: factor from residual RMS to step height (a step of height ``h`` through the
    middle of a cell leaves a residual RMS of ``h / 4`` after the plane fit)."""


DEFAULT_PLANE_FIT = PlaneFitConfig()


@dataclass(frozen=True)
class TerrainObservation:
    """Classified cells of one scan: one entry per ``(robot, cell)`` with enough points.

    All fields are 1-D arrays of the same length ``M``. Each ``(robot, row, col)`` triple
    appears at most once.
    """

    robot: np.ndarray
    """``int32 [M]``: robot whose depth points were fitted."""
    row: np.ndarray
    """``int32 [M]``: cell row."""
    col: np.ndarray
    """``int32 [M]``: cell column."""
    cls: np.ndarray
    """``uint8 [M]``: :class:`~usarteam.scene.cells.CellClass` (OPEN, CLIMBABLE, NON_CLIMBABLE)."""
    n_points: np.ndarray
    """``int32 [M]``: number of depth points in the fit."""
    slope_deg: np.ndarray
    """``float32 [M]``: slope of the fitted plane in degrees (NaN: too few points for a plane,
    classified by height alone, see ``PlaneFitConfig.min_points_tall``)."""
    step_m: np.ndarray
    """``float32 [M]``: estimated step height inside the cell (see :class:`PlaneFitConfig`;
    NaN when not fitted)."""
    height_m: np.ndarray
    """``float32 [M]``: mean height of the points above the floor."""

    def __len__(self) -> int:
        return int(self.robot.shape[0])

    @classmethod
    def empty(cls) -> TerrainObservation:
        """An observation with no cells (e.g. a scan with no points)."""
        i32 = np.zeros(0, dtype=np.int32)
        f32 = np.zeros(0, dtype=np.float32)
        return cls(i32, i32, i32, np.zeros(0, dtype=np.uint8), i32, f32, f32, f32)


@dataclass(frozen=True)
class CellPlanes:
    """Plane fits of groups of points (see :func:`fit_cell_planes`)."""

    group: np.ndarray
    """``int64 [G]``: key of each fitted group, ascending."""
    n_points: np.ndarray
    """``int32 [G]``: points in the group."""
    slope_deg: np.ndarray
    """``float64 [G]``: plane slope in degrees."""
    step_m: np.ndarray
    """``float64 [G]``: step estimate in metres."""
    height_m: np.ndarray
    """``float64 [G]``: mean z of the group's points."""
    coef: np.ndarray
    """``float64 [G, 3]``: plane ``(a, b, c)`` of ``z = a dx + b dy + c`` (dx, dy in metres)."""


# Columns of the per-group sums: count, then the sums of x, y, z and of their products.
_N, _SX, _SY, _SZ, _SXX, _SXY, _SYY, _SXZ, _SYZ, _SZZ = range(10)


def _planes_from_sums(
    sums: np.ndarray, unit_m: float, min_points: int, fit: PlaneFitConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Solve the normal equations of every group from its sums.

    ``sums`` (float64 ``[G, 10]``) holds ``(n, Sx, Sy, Sz, Sxx, Sxy, Syy, Sxz, Syz, Szz)`` with
    x, y in units of ``unit_m`` metres and z in metres; every group must have ``n >= 1``.
    Returns ``(ok, slope_deg, rms_step_m, mean_z, a, b)`` with ``a, b`` per metre; ``ok``
    marks groups with at least ``min_points`` points and a determined plane.
    """
    st = np.ascontiguousarray(sums.T)  # rows: contiguous per-statistic arrays
    n = st[_N]
    inv_n = 1.0 / n
    m = st[1:] * inv_n
    mx, my, mz = m[0], m[1], m[2]
    # Centred moments: the 3x3 normal equations reduce exactly to this 2x2 system.
    cxx = m[3] - mx * mx
    cxy = m[4] - mx * my
    cyy = m[5] - my * my
    cxz = m[6] - mx * mz
    cyz = m[7] - my * mz
    czz = np.maximum(m[8] - mz * mz, 0.0)
    det = cxx * cyy - cxy * cxy
    half_tr = 0.5 * (cxx + cyy)
    lam_min = half_tr - np.sqrt(np.maximum(half_tr * half_tr - det, 0.0))
    spread = fit.min_spread_m / unit_m
    ok = (n >= min_points) & (lam_min >= spread * spread)
    inv_det = 1.0 / np.where(ok, det, 1.0)
    a = (cyy * cxz - cxy * cyz) * inv_det
    b = (cxx * cyz - cxy * cxz) * inv_det
    # Residual variance per point from the same moments; unbiased with n - 3 dof.
    resid_var = np.maximum(czz - (a * cxz + b * cyz), 0.0)
    unbiased = resid_var * n / np.maximum(n - 3.0, 1.0)
    rms_step = fit.step_rms_scale * np.sqrt(np.maximum(unbiased - fit.noise_sigma_m**2, 0.0))
    a *= 1.0 / unit_m
    b *= 1.0 / unit_m
    slope_deg = np.degrees(np.arctan(np.sqrt(a * a + b * b)))
    return ok, slope_deg, rms_step, mz, a, b


def _range_step(
    g: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    z_m: np.ndarray,
    n_groups: int,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    fit: PlaneFitConfig,
) -> np.ndarray:
    """Max minus min residual per group, less the noise allowance (``step_method="range"``)."""
    r = z_m - (a[g] * x_m + b[g] * y_m + c[g])
    rmax = np.full(n_groups, -np.inf)
    rmin = np.full(n_groups, np.inf)
    np.maximum.at(rmax, g, r)
    np.minimum.at(rmin, g, r)
    with np.errstate(invalid="ignore"):
        return np.maximum(rmax - rmin - fit.range_noise_k * fit.noise_sigma_m, 0.0)


def _check_fit_args(min_points: int, fit: PlaneFitConfig) -> None:
    if min_points < 3:
        raise ValueError(f"min_points must be >= 3 to fit a plane, got {min_points}")
    if fit.step_method not in ("rms", "range"):
        raise ValueError(f"step_method must be 'rms' or 'range', got {fit.step_method!r}")


def fit_cell_planes(
    dx_m: np.ndarray,
    dy_m: np.ndarray,
    z_m: np.ndarray,
    group: np.ndarray,
    n_groups: int,
    *,
    min_points: int = 4,
    fit: PlaneFitConfig = DEFAULT_PLANE_FIT,
) -> CellPlanes:
    """Fit ``z = a dx + b dy + c`` by least squares to every group of points at once.

    The reference implementation (``np.bincount`` sums); :class:`TerrainClassifier` computes
    the same fits with reusable buffers and one sparse product for speed. ``dx_m, dy_m``
    should be small offsets (e.g. from the cell centre) so that the sums are well conditioned.
    Groups with fewer than ``min_points`` points or a (nearly) collinear footprint (minor-axis
    spread below ``fit.min_spread_m``) are dropped: their tilt is not determined.

    Args:
        dx_m: ``[N]`` x offsets of the points in metres.
        dy_m: ``[N]`` y offsets in metres.
        z_m: ``[N]`` heights above the floor in metres.
        group: ``[N]`` integer group key of each point, in ``[0, n_groups)``.
        n_groups: Number of possible keys.
        min_points: Fewest points for a fit (at least 3).
        fit: Step-estimator settings.

    Returns:
        The fits of the groups that passed, in ascending key order.

    Raises:
        ValueError: If ``min_points < 3`` or the step method is unknown.
    """
    _check_fit_args(min_points, fit)
    g = np.asarray(group, dtype=np.int64)
    x = np.asarray(dx_m, dtype=np.float64)
    y = np.asarray(dy_m, dtype=np.float64)
    z = np.asarray(z_m, dtype=np.float64)
    cols = (np.ones_like(x), x, y, z, x * x, x * y, y * y, x * z, y * z, z * z)
    all_sums = np.stack([np.bincount(g, weights=w, minlength=n_groups) for w in cols], axis=1)
    keep = np.flatnonzero(all_sums[:, _N] >= min_points)
    sums = all_sums[keep]
    ok, slope, step, mz, a, b = _planes_from_sums(sums, 1.0, min_points, fit)
    c = mz - (a * sums[:, _SX] + b * sums[:, _SY]) / sums[:, _N]
    if fit.step_method == "range":
        lut = np.full(n_groups, -1, dtype=np.intp)
        lut[keep] = np.arange(keep.size)
        gi = lut[g]
        sel = gi >= 0
        step = _range_step(gi[sel], x[sel], y[sel], z[sel], keep.size, a, b, c, fit)
    return CellPlanes(
        group=keep[ok].astype(np.int64),
        n_points=sums[ok, _N].astype(np.int32),
        slope_deg=slope[ok],
        step_m=step[ok],
        height_m=mz[ok],
        coef=np.stack([a[ok], b[ok], c[ok]], axis=1),
    )


class TerrainClassifier:
    """Plane-fit terrain classifier with reusable buffers (the fast path of one pipeline).

    Fresh 40,000-point temporaries cost page faults on every call; this object keeps its
    work buffers between calls (grown as needed), so reuse one instance per world. Not
    thread-safe: use one instance per thread.

    Groups are keyed per robot inside the bounding box of that robot's points (a window of a
    few hundred cells around each robot), which keeps the sums small and cache resident. The
    ten sums per group are taken in one sparse-matrix product (float32 sums of float32 points;
    the moments are then formed in float64).

    Args:
        shape: ``(rows, cols)`` of the cell grid.
        cell_size_m: Cell side in metres.
        min_points: Fewest points for a cell to be classified.
        thresholds: Thresholds of the shared rule (use the ground truth's).
        fit: Plane-fit and step-estimator settings.

    Raises:
        ValueError: On a bad shape, cell size, ``min_points`` or step method.
    """

    def __init__(
        self,
        shape: tuple[int, int],
        cell_size_m: float,
        *,
        min_points: int = 4,
        thresholds: TerrainThresholds = DEFAULT_THRESHOLDS,
        fit: PlaneFitConfig = DEFAULT_PLANE_FIT,
    ) -> None:
        rows, cols = int(shape[0]), int(shape[1])
        if rows <= 0 or cols <= 0:
            raise ValueError(f"shape must be positive (rows, cols), got {shape}")
        if not cell_size_m > 0:
            raise ValueError(f"cell_size_m must be > 0, got {cell_size_m}")
        _check_fit_args(min_points, fit)
        self.shape = (rows, cols)
        self.cell_size_m = float(cell_size_m)
        self.min_points = int(min_points)
        self.thresholds = thresholds
        self.fit = fit
        self._cap = 0
        self._grow(4096)

    def _grow(self, n: int) -> None:
        cap = max(self._cap, 1)
        while cap < n:
            cap *= 2
        if cap == self._cap:
            return
        self._cap = cap
        self._feat = np.empty((10, cap), dtype=np.float32)
        self._feat[0] = 1.0
        self._feat_t = np.empty((cap, 10), dtype=np.float32)
        self._ones = np.ones(cap, dtype=np.float32)
        self._indptr = np.arange(cap + 1, dtype=np.int32)
        self._row = np.empty(cap, dtype=np.int32)
        self._col = np.empty(cap, dtype=np.int32)
        self._key = np.empty(cap, dtype=np.int32)
        self._tmp = np.empty(cap, dtype=np.float32)

    def classify(self, scan: DepthScan, n_robots: int | None = None) -> TerrainObservation:
        """Classify every ``(robot, cell)`` of ``scan``; see :func:`classify_terrain`."""
        pts = scan.points_m
        robot = scan.robot
        if pts.ndim != 2 or pts.shape[1] != 3 or robot.shape[0] != pts.shape[0]:
            raise ValueError(
                f"scan.points_m must be [N, 3] with one robot index per point, got "
                f"points {pts.shape} and robot {robot.shape}"
            )
        n = int(pts.shape[0])
        if n == 0:
            return TerrainObservation.empty()
        rmin, rmax = int(robot.min()), int(robot.max())
        if rmin < 0 or (n_robots is not None and rmax >= n_robots):
            raise ValueError(f"scan robot indices must be in [0, {n_robots}), got [{rmin}, {rmax}]")
        rows, cols = self.shape
        cs = self.cell_size_m
        self._grow(n)
        feat = self._feat
        fc, fr, z = feat[1, :n], feat[2, :n], feat[3, :n]
        inv = np.float32(1.0 / cs)
        np.multiply(pts[:, 0], inv, out=fc)
        np.multiply(pts[:, 1], inv, out=fr)
        z[...] = pts[:, 2]
        lo = min(float(fc.min()), float(fr.min()))
        ok_x = float(fc.max()) < cols
        ok_y = float(fr.max()) < rows
        z_lo, z_hi = float(z.min()), float(z.max())
        if not (lo >= 0 and ok_x and ok_y and np.isfinite(z_lo) and np.isfinite(z_hi)):
            inside = (fc >= 0) & (fc < cols) & (fr >= 0) & (fr < rows) & np.isfinite(z)
            inside &= np.isfinite(fc) & np.isfinite(fr)
            if not inside.any():
                return TerrainObservation.empty()
            sub = DepthScan(pts[inside], robot[inside], scan.sensor[inside])
            return self.classify(sub, n_robots)
        col, row, key, tmp = self._col[:n], self._row[:n], self._key[:n], self._tmp[:n]
        np.floor(fc, out=tmp)
        col[...] = tmp
        np.subtract(fc, tmp, out=fc)
        fc -= np.float32(0.5)  # dx in cells, in [-0.5, 0.5)
        np.floor(fr, out=tmp)
        row[...] = tmp
        np.subtract(fr, tmp, out=fr)
        fr -= np.float32(0.5)
        # Per-robot windows: bounding box of each robot's cells.
        nr = rmax + 1
        r0, c0, width, base, area, counts = self._windows(robot, row, col, nr)
        # key = base[robot] + row * width[robot] + col  (base folds in the window offsets)
        if counts is not None:
            # Sorted by robot: per-point window parameters by repetition (cheaper than a gather).
            np.multiply(row, np.repeat(width, counts), out=key)
            key += col
            key += np.repeat(base, counts)
        else:
            r_idx = robot.astype(np.intp)
            np.multiply(row, width[r_idx], out=key)
            key += col
            key += base[r_idx]
        n_keys = int(area.sum())
        dx, dy = fc, fr
        np.multiply(dx, dx, out=feat[4, :n])
        np.multiply(dx, dy, out=feat[5, :n])
        np.multiply(dy, dy, out=feat[6, :n])
        np.multiply(dx, z, out=feat[7, :n])
        np.multiply(dy, z, out=feat[8, :n])
        np.multiply(z, z, out=feat[9, :n])
        feat_t = self._feat_t[:n]
        for i in range(0, n, _TRANSPOSE_BLOCK):
            # Blocked transpose: cache-friendly; the sparse product wants points as rows.
            np.copyto(feat_t[i : i + _TRANSPOSE_BLOCK], feat[:, i : min(i + _TRANSPOSE_BLOCK, n)].T)
        onehot = csc_array((self._ones[:n], key, self._indptr[: n + 1]), shape=(n_keys, n))
        all_sums = onehot @ feat_t
        k = np.flatnonzero(all_sums[:, _N] >= 1)
        sums = all_sums[k].astype(np.float64)
        ok, slope, step, mz, a, b = _planes_from_sums(sums, cs, self.min_points, self.fit)
        if self.fit.step_method == "range":
            c = mz - (a * sums[:, _SX] + b * sums[:, _SY]) * cs / sums[:, _N]
            lut = np.empty(n_keys, dtype=np.intp)
            lut[k] = np.arange(k.size)
            step = _range_step(lut[key], dx * cs, dy * cs, z, k.size, a, b, c, self.fit)
        # Too few points for a plane, but higher than any robot can climb: the front edge of a
        # wall or tall furniture (the top is above the sensors, so only its edge is seen).
        tall = (
            ~ok & (sums[:, _N] >= self.fit.min_points_tall) & (mz > self.thresholds.climb_height_m)
        )
        keep = ok | tall
        if not keep.all():
            k, sums, slope, step, mz, tall = (
                k[keep],
                sums[keep],
                slope[keep],
                step[keep],
                mz[keep],
                tall[keep],
            )
            if k.size == 0:
                return TerrainObservation.empty()
        if tall.any():
            slope[tall] = np.nan
            step[tall] = np.nan
        # Back from window keys to (robot, row, col).
        offs = np.cumsum(area) - area
        # Robots without points have empty windows (same offset as the next one); the
        # right-most window starting at or before the key is the one holding it.
        win = np.searchsorted(offs, k, side="right") - 1
        local = k - offs[win]
        w_row, w_col = np.divmod(local, width[win])
        cls = classify_surface(slope, step, mz, self.thresholds)
        cls[tall] = CellClass.NON_CLIMBABLE
        return TerrainObservation(
            robot=win.astype(np.int32),
            row=(w_row + r0[win]).astype(np.int32),
            col=(w_col + c0[win]).astype(np.int32),
            cls=cls.astype(np.uint8, copy=False),
            n_points=sums[:, _N].astype(np.int32),
            slope_deg=slope.astype(np.float32),
            step_m=step.astype(np.float32),
            height_m=mz.astype(np.float32),
        )

    @staticmethod
    def _windows(
        robot: np.ndarray, row: np.ndarray, col: np.ndarray, nr: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Bounding box of each robot's cells.

        Returns ``(r0, c0, width, base, area, counts)``; ``counts`` (points per robot) is given
        only when the points are sorted by robot, else ``None``.
        """
        n = robot.shape[0]
        counts: np.ndarray | None = None
        if n == 1 or bool((robot[1:] >= robot[:-1]).all()):
            # Sorted by robot (the world emits robot after robot): contiguous segments.
            bounds = np.searchsorted(robot, np.arange(nr + 1))
            counts = np.diff(bounds)
            ids = np.flatnonzero(counts)
            starts = bounds[ids]
            r0 = np.zeros(nr, np.int64)
            c0 = np.zeros(nr, np.int64)
            r1 = np.full(nr, -1, np.int64)
            c1 = np.full(nr, -1, np.int64)
            r0[ids] = np.minimum.reduceat(row, starts)
            r1[ids] = np.maximum.reduceat(row, starts)
            c0[ids] = np.minimum.reduceat(col, starts)
            c1[ids] = np.maximum.reduceat(col, starts)
        else:
            r_idx = robot.astype(np.intp)
            big = np.iinfo(np.int64).max
            r0 = np.full(nr, big, np.int64)
            c0 = np.full(nr, big, np.int64)
            r1 = np.full(nr, -1, np.int64)
            c1 = np.full(nr, -1, np.int64)
            np.minimum.at(r0, r_idx, row)
            np.maximum.at(r1, r_idx, row)
            np.minimum.at(c0, r_idx, col)
            np.maximum.at(c1, r_idx, col)
            absent = r1 < 0
            r0[absent] = 0
            c0[absent] = 0
        present = r1 >= 0
        width = np.where(present, c1 - c0 + 1, 0)
        height = np.where(present, r1 - r0 + 1, 0)
        area = width * height
        offs = np.cumsum(area) - area
        base = offs - r0 * width - c0
        return r0, c0, width.astype(np.int32), base.astype(np.int32), area, counts


_TRANSPOSE_BLOCK = 4096
_CACHE = threading.local()
_CACHE_SIZE = 8


def classify_terrain(
    scan: DepthScan,
    shape: tuple[int, int],
    cell_size_m: float,
    *,
    min_points: int = 4,
    thresholds: TerrainThresholds = DEFAULT_THRESHOLDS,
    fit: PlaneFitConfig = DEFAULT_PLANE_FIT,
    n_robots: int | None = None,
) -> TerrainObservation:
    """Classify every cell seen by every robot of one depth scan.

    Points are binned into cells (``col = floor(x / cell_size_m)``, ``row = floor(y /
    cell_size_m)``); points outside the grid or not finite are ignored. Each robot's points of a
    cell are fitted separately (robots keep their own maps; merging is the map's job), so the
    result has one entry per ``(robot, cell)`` with at least ``min_points`` points and a
    determined plane. Uses a per-thread cached :class:`TerrainClassifier` (its buffers are
    reused between calls with the same arguments).

    Args:
        scan: Depth points of one or more robots, in the world frame.
        shape: ``(rows, cols)`` of the cell grid.
        cell_size_m: Cell side in metres.
        min_points: Fewest points for a cell to be classified (fewer: left unobserved).
        thresholds: Thresholds of the shared rule; use the ground truth's.
        fit: Plane-fit and step-estimator settings.
        n_robots: Number of robots, to validate robot indices (optional).

    Returns:
        The classified ``(robot, cell)`` pairs, sorted by robot, then row, then column.

    Raises:
        ValueError: On a bad shape, cell size, ``min_points`` or robot index, or a malformed
            scan.
    """
    cache: dict = getattr(_CACHE, "classifiers", None) or {}
    _CACHE.classifiers = cache
    key = (int(shape[0]), int(shape[1]), float(cell_size_m), int(min_points), thresholds, fit)
    clf = cache.get(key)
    if clf is None:
        clf = TerrainClassifier(
            shape, cell_size_m, min_points=min_points, thresholds=thresholds, fit=fit
        )
        if len(cache) >= _CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = clf
    return clf.classify(scan, n_robots=n_robots)
