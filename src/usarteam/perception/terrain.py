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
``open_step_m``        0.05     largest step / height above the floor on open floor
``climb_slope_deg``    30.0     steepest climbable plane; steeper is non-climbable
``climb_step_m``       0.16     largest climbable step; higher is non-climbable
``climb_height_m``     0.40     highest surface a robot can be on; higher is non-climbable
=====================  =======  =========================================================

(The defaults live in ``usarteam.scene.traversability.DEFAULT_THRESHOLDS``; this table mirrors
them and ``docs/perception.md`` documents the same numbers.)

Speed. Everything is vectorised over the whole scan (many robots at once): one combined
``(robot, cell)`` key per point, the ten sufficient statistics of the fit accumulated with
``np.bincount`` over that key, the normal equations solved in closed form for all groups at
once; the step (max minus min residual, the ground truth's definition) takes one more
vectorised pass (``np.maximum.at`` / ``np.minimum.at``). No Python loop runs over points or
cells.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from usarteam.scene.cells import CellClass
from usarteam.scene.traversability import (
    DEFAULT_THRESHOLDS,
    TerrainThresholds,
    classify_surface,
)
from usarteam.world import jit
from usarteam.world.types import DepthScan

_new_instance = object.__new__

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
    min_points_slope: int = 5
    """The few-points slope rule: a plane fitted to fewer points than this whose slope alone
    would make the cell NON_CLIMBABLE, but by no more than ``few_points_slope_deg``, is
    dropped (it casts no vote; the cell stays as the other fits say) when its step is
    climbable and the mean height of its points is at most ``climb_step_m`` (low rubble: a
    rise the robot climbs as a step). The tilt of a plane through four points of rubble is
    mostly the rubble's roughness: such fits of one climbable cell swing between 5 and 36
    degrees, while the steep four-point fits of true obstacles (the foot of a wall or of a
    block) are mostly steeper than 40 degrees. ``4`` (the fewest points of a fit) turns the
    rule off. See ``docs/perception.md`` for the figures."""
    few_points_slope_deg: float = 40.0
    """Steepest slope the few-points slope rule discounts (see ``min_points_slope``); a steeper
    plane makes the cell NON_CLIMBABLE however few its points."""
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
    """``float64 [G, 3]``: plane ``(a, b, c)`` of ``z = a dx + b dy + c`` (in the units of
    ``dx, dy``)."""


# Rows of the per-group sums: count, then the sums of u, v, z and of their products.
_N, _SU, _SV, _SZ = 0, 1, 2, 3
# Second moments (rows 4..9 of the sums) as products of the means (rows 1..3): uu uv vv uz vz zz.
_MOM_I = np.array([0, 0, 1, 0, 1, 2])
_MOM_J = np.array([0, 1, 1, 2, 2, 2])
# Rows of the centred moments (uu uv vv uz vz zz) for adj(C) (Cuz, Cvz):
# a = vv uz - uv vz, b = uu vz - uv uz.
_ADJ_I = np.array([2, 0])
_ADJ_J = np.array([3, 4])
_ADJ_K = np.array([4, 3])


def _group_sums(
    key: np.ndarray, u: np.ndarray, v: np.ndarray, z: np.ndarray, n_keys: int
) -> np.ndarray:
    """``float64 [10, n_keys]``: per key the count and the sums of u, v, z, uu, uv, vv, uz,
    vz, zz (one ``np.bincount`` per statistic, no Python loop over points)."""
    out = np.empty((10, n_keys))
    out[0] = np.bincount(key, minlength=n_keys)
    for i, w in enumerate((u, v, z, u * u, u * v, v * v, u * z, v * z, z * z), start=1):
        out[i] = np.bincount(key, weights=w, minlength=n_keys)
    return out


def _fit_stats(
    st: np.ndarray, unit_m: float, min_points: int, fit: PlaneFitConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
    """Least-squares planes ``z = a u + b v + c`` of every group from its sums.

    The 3x3 normal equations in ``(a, b, c)`` reduce exactly to the 2x2 system of the centred
    second moments, ``[[Cuu, Cuv], [Cuv, Cvv]] (a, b) = (Cuz, Cvz)``, solved in closed form
    for all groups at once; groups with fewer than ``min_points`` points or a (nearly)
    collinear footprint (smaller eigenvalue of the footprint covariance below
    ``fit.min_spread_m ** 2``) get ``ok = False``. Empty groups (``n = 0``) are allowed.

    Args:
        st: ``float64 [10, G]`` sums (see :func:`_group_sums`); ``u, v`` in units of
            ``unit_m`` metres, ``z`` in metres.
        unit_m: Metres per unit of ``u`` and ``v``.
        min_points: Fewest points for a fit.
        fit: Plane-fit settings.

    Returns:
        ``(ok, slope_deg, rms_step_m, mean_z, ab)`` with ``ab`` ``[2, G]`` the slopes
        ``(a, b)`` in the units of ``u, v``; ``rms_step_m`` is ``None`` unless
        ``fit.step_method == "rms"`` (the range step needs a pass over the points).
    """
    n = st[_N]
    m = st[1:] / np.maximum(n, 1.0)  # means of u, v, z and of the products
    c = m[3:] - m[_MOM_I] * m[_MOM_J]  # centred moments uu uv vv uz vz zz
    cuu, cuv, cvv = c[0], c[1], c[2]
    det = cuu * cvv - cuv * cuv
    tr = cuu + cvv
    # Smaller eigenvalue >= s2  <=>  s2 <= tr / 2 and s2^2 - tr s2 + det >= 0.
    s2 = (fit.min_spread_m / unit_m) ** 2
    ok = (n >= min_points) & (tr >= 2.0 * s2) & (det >= s2 * (tr - s2))
    # (a, b) = adj(C) (Cuz, Cvz) / det, both rows at once.
    ab = c[_ADJ_I] * c[_ADJ_J] - cuv * c[_ADJ_K]
    ab *= 1.0 / np.where(ok, det, 1.0)
    rms_step = None
    if fit.step_method == "rms":
        # Residual variance per point from the same moments; unbiased with n - 3 dof.
        resid_var = c[5] - (ab[0] * c[3] + ab[1] * c[4])
        resid_var = np.maximum(resid_var, 0.0) * (n / np.maximum(n - 3.0, 1.0))
        rms_step = fit.step_rms_scale * np.sqrt(np.maximum(resid_var - fit.noise_sigma_m**2, 0.0))
    slope_deg = np.arctan(np.sqrt((ab * ab).sum(axis=0)) * (1.0 / unit_m)) * (180.0 / math.pi)
    return ok, slope_deg, rms_step, m[2], ab


def _group_range(
    g: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    z: np.ndarray,
    ab: np.ndarray,
    n_groups: int,
    fit: PlaneFitConfig,
) -> np.ndarray:
    """Max minus min residual of the plane per group, less the noise allowance.

    The intercept is constant per group, so the range of ``z - a u - b v`` is the range of the
    residuals.
    """
    abg = ab.take(g, axis=1)  # (take: much cheaper than ab[:, g] on small arrays)
    resid = z - abg[0] * u - abg[1] * v
    rmax = np.full(n_groups, -np.inf)
    rmin = np.full(n_groups, np.inf)
    np.maximum.at(rmax, g, resid)
    np.minimum.at(rmin, g, resid)
    return np.maximum(rmax - rmin - fit.range_noise_k * fit.noise_sigma_m, 0.0)


@jit.njit
def _classify_kernel(
    pts: np.ndarray,
    robot: np.ndarray,
    counts: np.ndarray,
    scale_xy: np.float32,
    rows: int,
    cols: int,
    s2: float,
    min_points: int,
    min_points_tall: int,
    climb_height_m: float,
    range_allowance_m: float,
    inv_unit: float,
) -> tuple:
    """The ``"range"`` classification of one scan in one pass (numba): the same float
    operations, in the same order, as the numpy path of :meth:`TerrainClassifier.classify`
    (bincount sums in point order, the closed-form fit, max minus min residual).

    The robots' runs of points come from ``counts`` (points per run, robot after robot in
    ascending id: the world's scans, or :func:`_robot_segments` of a sorted scan). Returns
    ``(m, packed, first robot, last robot)``: ``packed [8, >= m]`` holds robot, row, col,
    points, tan(slope), step, mean z and the tall flag of the ``m`` classified cells in
    (robot, row, col) order; ``m = -2`` when ``counts`` do not describe ascending runs (the
    caller then sorts) and ``m = -1`` when a point is not finite or off the grid (the caller
    then takes the numpy path, which drops such points)."""
    n = pts.shape[0]
    none = np.empty((8, 0))
    n_seg = 0
    total = 0
    for c in counts:
        if c < 0:
            return -2, none, 0, 0
        total += c
        if c > 0:
            n_seg += 1
    if total != n or n_seg == 0:
        return -2, none, 0, 0
    seg_start = np.empty(n_seg, np.int64)
    seg_len = np.empty(n_seg, np.int64)
    pos = 0
    j = 0
    for c in counts:
        if c > 0:
            seg_start[j] = pos
            seg_len[j] = c
            if j > 0 and robot[pos] <= robot[seg_start[j - 1]]:
                return -2, none, 0, 0
            j += 1
        pos += c
    r_first = np.int64(robot[seg_start[0]])
    r_last = np.int64(robot[seg_start[n_seg - 1]])
    u_ = np.empty(n, np.float32)
    v_ = np.empty(n, np.float32)
    z_ = np.empty(n, np.float32)
    ci_ = np.empty(n, np.int64)
    ri_ = np.empty(n, np.int64)
    # Branch-free passes (the compiler vectorises them): offsets in the cell, then one test
    # of every point (NaN and inf fail the range tests), then the cells and their windows.
    bad = False
    colsf = np.float32(cols)
    rowsf = np.float32(rows)
    for i in range(n):
        x = pts[i, 0] * scale_xy
        y = pts[i, 1] * scale_xy
        z = pts[i, 2] * np.float32(1.0)
        fx = np.floor(x)
        fy = np.floor(y)
        u_[i] = x - fx
        v_[i] = y - fy
        z_[i] = z
        inside = (fx >= 0) & (fx < colsf) & (fy >= 0) & (fy < rowsf) & (z - z == 0)
        bad |= not inside
    if bad:
        return -1, none, r_first, r_last
    for i in range(n):
        ci_[i] = np.int64(np.floor(pts[i, 0] * scale_xy))
        ri_[i] = np.int64(np.floor(pts[i, 1] * scale_xy))
    lo_c = np.empty(n_seg, np.int64)
    lo_r = np.empty(n_seg, np.int64)
    w_c = np.empty(n_seg, np.int64)
    offs = np.empty(n_seg + 1, np.int64)
    offs[0] = 0
    for s in range(n_seg):
        a = seg_start[s]
        b = a + seg_len[s]
        c0 = cols
        c1 = -1
        r0 = rows
        r1 = -1
        for i in range(a, b):
            c0 = min(c0, ci_[i])
            c1 = max(c1, ci_[i])
            r0 = min(r0, ri_[i])
            r1 = max(r1, ri_[i])
        lo_c[s] = c0
        lo_r[s] = r0
        w_c[s] = c1 - c0 + 1
        offs[s + 1] = offs[s] + (c1 - c0 + 1) * (r1 - r0 + 1)
    n_keys = offs[n_seg]
    # Groups are numbered in the order their first point comes (``slot``): the sums, fits
    # and ranges live in [groups] arrays, and only the window's slot table spans every key.
    slot = np.full(n_keys, -1, np.int64)
    st = np.empty((min(n, n_keys), 10))
    g_of = np.empty(n, np.int64)
    n_g = 0
    for s in range(n_seg):
        a = seg_start[s]
        b = a + seg_len[s]
        base = offs[s] - lo_r[s] * w_c[s] - lo_c[s]
        wc = w_c[s]
        for i in range(a, b):
            k = base + ri_[i] * wc + ci_[i]
            g = slot[k]
            if g < 0:
                g = n_g
                slot[k] = g
                n_g += 1
                for j in range(10):
                    st[g, j] = 0.0
            g_of[i] = g
            u = u_[i]
            v = v_[i]
            z = z_[i]
            # float32 values and products, widened to float64 as they are added (exact), as
            # np.bincount adds its float32 weights.
            st[g, 0] += 1.0
            st[g, 1] += u
            st[g, 2] += v
            st[g, 3] += z
            st[g, 4] += u * u
            st[g, 5] += u * v
            st[g, 6] += v * v
            st[g, 7] += u * z
            st[g, 8] += v * z
            st[g, 9] += z * z
    ok = np.empty(n_g, np.bool_)
    coef = np.empty((n_g, 3))  # a, b, mean z
    rng_ = np.empty((n_g, 2))
    for g in range(n_g):
        cnt = st[g, 0]
        d = max(cnt, 1.0)
        mzk = st[g, 3] / d
        coef[g, 2] = mzk
        rng_[g, 0] = -np.inf
        rng_[g, 1] = np.inf
        if cnt < min_points:
            # Too few points for a plane: only the mean height counts (the tall-front rule;
            # the slope of such a cell is reported as NaN).
            ok[g] = False
            coef[g, 0] = 0.0
            coef[g, 1] = 0.0
            continue
        mu = st[g, 1] / d
        mv = st[g, 2] / d
        cuu = st[g, 4] / d - mu * mu
        cuv = st[g, 5] / d - mu * mv
        cvv = st[g, 6] / d - mv * mv
        cuz = st[g, 7] / d - mu * mzk
        cvz = st[g, 8] / d - mv * mzk
        det = cuu * cvv - cuv * cuv
        tr = cuu + cvv
        good = (cnt >= min_points) and (tr >= 2.0 * s2) and (det >= s2 * (tr - s2))
        inv = 1.0 / (det if good else 1.0)
        ok[g] = good
        coef[g, 0] = (cvv * cuz - cuv * cvz) * inv
        coef[g, 1] = (cuu * cvz - cuv * cuz) * inv
    for i in range(n):
        # Branch-free (the comparisons are coin flips): the residual's running max and min
        # per group; groups that were not fitted get a range nobody reads.
        g = g_of[i]
        r = z_[i] - coef[g, 0] * u_[i] - coef[g, 1] * v_[i]  # (float32 widened exactly)
        hi = rng_[g, 0]
        lo = rng_[g, 1]
        rng_[g, 0] = r if r > hi else hi
        rng_[g, 1] = r if r < lo else lo
    out = np.empty((8, n_g))  # robot, row, col, n, tan, step, mean z, tall (exact in float64)
    m = 0
    for s in range(n_seg):
        rob = np.float64(robot[seg_start[s]])
        for k in range(offs[s], offs[s + 1]):
            g = slot[k]
            if g < 0:
                continue
            cnt = st[g, 0]
            tall = (not ok[g]) and cnt >= min_points_tall and coef[g, 2] > climb_height_m
            if not (ok[g] or tall):
                continue
            wr = (k - offs[s]) // w_c[s]
            out[0, m] = rob
            out[1, m] = wr + lo_r[s]
            out[2, m] = (k - offs[s]) - wr * w_c[s] + lo_c[s]
            out[3, m] = cnt
            a_k = coef[g, 0]
            b_k = coef[g, 1]
            out[4, m] = np.sqrt(a_k * a_k + b_k * b_k) * inv_unit
            step = rng_[g, 0] - rng_[g, 1] - range_allowance_m
            out[5, m] = 0.0 if step < 0.0 else step
            out[6, m] = coef[g, 2]
            out[7, m] = 1.0 if tall else 0.0
            m += 1
    return m, out, r_first, r_last


@jit.njit
def _finish_kernel(
    m: int,
    packed: np.ndarray,
    deg_per_rad: float,
    min_points_slope: float,
    few_points_slope_deg: float,
    open_slope_deg: float,
    open_step_m: float,
    climb_slope_deg: float,
    climb_step_m: float,
    climb_height_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The slopes in degrees (``packed[4]`` holds numpy's arctan; the numpy path's product),
    the few-points slope rule (:meth:`TerrainClassifier._weak_slope`'s drops), the classes
    (``classify_surface``'s comparisons), the tall-front rule and the output dtypes of the
    numba path, for the ``k`` fits kept: ``int32 [4, k]`` robot, row, col, points;
    ``float32 [3, k]`` slope, step, height; ``uint8 [k]`` class."""
    keep = np.empty(m, np.bool_)
    k = 0
    for i in range(m):
        sl = packed[4, i] * deg_per_rad
        packed[4, i] = sl
        weak = (
            packed[3, i] < min_points_slope
            and sl > climb_slope_deg
            and sl <= few_points_slope_deg
            and packed[5, i] <= climb_step_m
            and packed[6, i] <= climb_step_m
            and packed[7, i] == 0.0  # (not a tall front)
        )
        keep[i] = not weak
        k += not weak
    ints = np.empty((4, k), np.int32)
    floats = np.empty((3, k), np.float32)
    cls = np.empty(k, np.uint8)
    j = -1
    for i in range(m):
        if not keep[i]:
            continue
        j += 1
        ints[0, j] = np.int32(packed[0, i])
        ints[1, j] = np.int32(packed[1, i])
        ints[2, j] = np.int32(packed[2, i])
        ints[3, j] = np.int32(packed[3, i])
        sl, sp, hz = packed[4, i], packed[5, i], packed[6, i]
        c = 2
        if sl <= open_slope_deg and sp <= open_step_m and hz <= open_step_m:
            c = 1
        if sl > climb_slope_deg or sp > climb_step_m or hz > climb_height_m:
            c = 3
        if packed[7, i] != 0.0:
            sl = np.nan
            sp = np.nan
            c = 3
        cls[j] = c
        floats[0, j] = np.float32(sl)
        floats[1, j] = np.float32(sp)
        floats[2, j] = np.float32(hz)
    return ints, floats, cls


def _check_fit_args(min_points: int, fit: PlaneFitConfig) -> None:
    if min_points < 3:
        raise ValueError(f"min_points must be >= 3 to fit a plane, got {min_points}")
    if fit.step_method not in ("rms", "range"):
        raise ValueError(f"step_method must be 'rms' or 'range', got {fit.step_method!r}")
    if fit.min_points_tall < 1:
        raise ValueError(f"min_points_tall must be >= 1, got {fit.min_points_tall}")
    if fit.min_points_slope < 0:
        raise ValueError(f"min_points_slope must be >= 0, got {fit.min_points_slope}")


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

    The plain form of the fit :class:`TerrainClassifier` runs (which adds the per-robot key
    windows and the terrain rule). ``dx_m, dy_m`` should be small offsets (e.g. from the cell
    centre) so that the sums are well conditioned. Groups with fewer than ``min_points`` points
    or a (nearly) collinear footprint (minor-axis spread below ``fit.min_spread_m``) are
    dropped: their tilt is not determined.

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
    g = np.asarray(group, dtype=np.intp)
    x = np.asarray(dx_m, dtype=np.float64)
    y = np.asarray(dy_m, dtype=np.float64)
    z = np.asarray(z_m, dtype=np.float64)
    st = _group_sums(g, x, y, z, n_groups)
    ok, slope, step, mz, ab = _fit_stats(st, 1.0, min_points, fit)
    if fit.step_method == "range":
        step = _group_range(g, x, y, z, ab, n_groups, fit)
    keep = np.flatnonzero(ok)
    st = st[:, keep]
    a, b, mz = ab[0, keep], ab[1, keep], mz[keep]
    return CellPlanes(
        group=keep.astype(np.int64),
        n_points=st[_N].astype(np.int32),
        slope_deg=slope[keep],
        step_m=step[keep],
        height_m=mz,
        coef=np.stack([a, b, mz - (a * st[_SU] + b * st[_SV]) / st[_N]], axis=1),
    )


class TerrainClassifier:
    """Plane-fit terrain classifier for one grid (the implementation of
    :func:`classify_terrain`).

    A scan holds the points of a few robots (a few hundred points each), so the cost is the
    number of numpy calls, not the points: everything is done in a fixed number of calls per
    scan, whatever the number of robots or points. Groups are keyed per robot inside the
    bounding box of that robot's cells (a window of some 13 x 13 cells around each robot),
    which keeps the key space small; the ten sums of every group are ten ``np.bincount``
    calls over that key.

    Args:
        shape: ``(rows, cols)`` of the cell grid.
        cell_size_m: Cell side in metres.
        min_points: Fewest points for a plane fit.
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
        inv = 1.0 / self.cell_size_m
        self._scale = np.array([inv, inv, 1.0], dtype=np.float32)
        self._limits = np.array([cols, rows], dtype=np.int64)
        th = thresholds
        self._kernel_args = (
            self._scale[0],
            rows,
            cols,
            (fit.min_spread_m / self.cell_size_m) ** 2,
            self.min_points,
            int(fit.min_points_tall),
            float(th.climb_height_m),
            fit.range_noise_k * fit.noise_sigma_m,
            1.0 / self.cell_size_m,
        )
        self._finish_args = (
            180.0 / math.pi,  # the numpy path's degrees: slope * (180 / pi), one product
            float(fit.min_points_slope),
            float(fit.few_points_slope_deg),
            float(th.open_slope_deg),
            float(th.open_step_m),
            float(th.climb_slope_deg),
            float(th.climb_step_m),
            float(th.climb_height_m),
        )

    def classify(self, scan: DepthScan, n_robots: int | None = None) -> TerrainObservation:
        """Classify every ``(robot, cell)`` of ``scan``; see :func:`classify_terrain`."""
        pts = scan.points_m
        robot = scan.robot
        if pts.ndim != 2 or pts.shape[1] != 3 or robot.shape != (pts.shape[0],):
            raise ValueError(
                f"scan.points_m must be [N, 3] with one robot index per point, got "
                f"points {pts.shape} and robot {robot.shape}"
            )
        n = int(pts.shape[0])
        if n == 0:
            return TerrainObservation.empty()
        rows, cols = self.shape
        counts = scan.counts
        fast = (
            jit.enabled()
            and self.fit.step_method == "range"
            and pts.dtype == np.float32
            and robot.dtype == np.int32
        )
        if fast and counts is not None and counts.dtype == np.int64 and counts.ndim == 1:
            # The world's scans: the runs of points come from the counts, inside the kernel.
            obs = self._classify_jit(pts, robot, counts, n_robots)
            if obs is not None:
                return obs
        seg_start, seg_robot, seg_len, order = _robot_segments(robot, counts)
        r_lo, r_hi = int(seg_robot[0]), int(seg_robot[-1])
        if r_lo < 0 or (n_robots is not None and r_hi >= n_robots):
            raise ValueError(f"scan robot indices must be in [0, {n_robots}), got [{r_lo}, {r_hi}]")
        if fast:
            obs = self._classify_jit(
                pts if order is None else pts[order],
                robot if order is None else robot[order],
                seg_len.astype(np.int64),
                n_robots,
            )
            if obs is not None:
                return obs
        p = pts * self._scale  # (col, row, z) in cells, cells, metres
        if order is not None:
            p = p[order]
        finite = math.isfinite(float(p.sum()))
        cell_f = np.floor(p[:, :2])
        ij = cell_f.astype(np.int64) if finite else np.zeros((0, 2), np.int64)  # (col, row)
        z = p[:, 2]
        # NaN or inf would make the int cast undefined: check them first.
        if not (finite and int(ij.min()) >= 0 and bool((ij < self._limits).all())):
            inside = (p[:, 0] >= 0) & (p[:, 0] < cols) & (p[:, 1] >= 0) & (p[:, 1] < rows)
            inside &= np.isfinite(z)
            if not inside.any():
                return TerrainObservation.empty()
            if order is not None:
                inside = inside[np.argsort(order)]  # back to the scan's point order
            return self.classify(DepthScan(pts[inside], robot[inside], scan.sensor[inside]))
        d = p[:, :2] - cell_f  # offsets inside the cell, in cells, [0, 1)
        u, v = d[:, 0], d[:, 1]
        # Per-robot windows: bounding box of each robot's cells.
        lo_ij = np.minimum.reduceat(ij, seg_start, axis=0)
        wh = np.maximum.reduceat(ij, seg_start, axis=0) - lo_ij + 1
        area = wh[:, 0] * wh[:, 1]
        offs = np.cumsum(area) - area
        n_keys = int(offs[-1] + area[-1])
        base = offs - lo_ij[:, 1] * wh[:, 0] - lo_ij[:, 0]
        key = ij[:, 1] * np.repeat(wh[:, 0], seg_len) + ij[:, 0] + np.repeat(base, seg_len)
        st = _group_sums(key, u, v, z, n_keys)
        ok, slope, step, mz, ab = _fit_stats(st, self.cell_size_m, self.min_points, self.fit)
        if self.fit.step_method == "range":
            step = _group_range(key, u, v, z, ab, n_keys, self.fit)
        # Too few points for a plane, but higher than any robot can climb: the front edge of a
        # wall or tall furniture (the top is above the sensors, so only its edge is seen).
        n_pts = st[_N]
        tall = ~ok & (n_pts >= self.fit.min_points_tall) & (mz > self.thresholds.climb_height_m)
        present = np.flatnonzero(ok | tall)
        if present.size == 0:
            return TerrainObservation.empty()
        n_pts, slope, step, mz, tall = (
            n_pts[present],
            slope[present],
            step[present],
            mz[present],
            tall[present],
        )
        weak = self._weak_slope(n_pts, slope, step, mz, tall)
        if weak is not None:
            keep = ~weak
            present, n_pts, slope, step, mz, tall = (
                present[keep],
                n_pts[keep],
                slope[keep],
                step[keep],
                mz[keep],
                tall[keep],
            )
            if present.size == 0:
                return TerrainObservation.empty()
        cls = classify_surface(slope, step, mz, self.thresholds)
        if tall.any():
            slope[tall] = np.nan
            step[tall] = np.nan
            cls[tall] = CellClass.NON_CLIMBABLE
        # Back from window keys to (robot, row, col).
        seg = np.searchsorted(offs, present, side="right") - 1
        w_row, w_col = np.divmod(present - offs[seg], wh[:, 0].take(seg))
        return TerrainObservation(
            robot=seg_robot[seg].astype(np.int32),
            row=(w_row + lo_ij[:, 1].take(seg)).astype(np.int32),
            col=(w_col + lo_ij[:, 0].take(seg)).astype(np.int32),
            cls=cls,
            n_points=n_pts.astype(np.int32),
            slope_deg=slope.astype(np.float32),
            step_m=step.astype(np.float32),
            height_m=mz.astype(np.float32),
        )

    def _weak_slope(
        self,
        n_pts: np.ndarray,
        slope_deg: np.ndarray,
        step_m: np.ndarray,
        height_m: np.ndarray,
        tall: np.ndarray,
    ) -> np.ndarray | None:
        """Fits that the few-points slope rule drops (``PlaneFitConfig.min_points_slope``):
        fewer points than the rule's minimum, a slope above ``climb_slope_deg`` and at most
        ``few_points_slope_deg``, a climbable step and a mean height of at most
        ``climb_step_m``; ``None`` when there is none."""
        th = self.thresholds
        few = n_pts < self.fit.min_points_slope
        if not few.any():
            return None
        weak = few & (slope_deg > th.climb_slope_deg) & (slope_deg <= self.fit.few_points_slope_deg)
        weak &= step_m <= th.climb_step_m
        weak &= (height_m <= th.climb_step_m) & ~(tall != 0)
        return weak if weak.any() else None

    def _classify_jit(
        self,
        pts: np.ndarray,
        robot: np.ndarray,
        counts: np.ndarray,
        n_robots: int | None,
    ) -> TerrainObservation | None:
        """The numba path of :meth:`classify` (bit-identical to the numpy path); ``None``
        when a point is not finite or off the grid (the numpy path handles those) or when
        ``counts`` do not describe ascending runs (the caller then sorts)."""
        m, packed, r_lo, r_hi = _classify_kernel(pts, robot, counts, *self._kernel_args)
        if m == -2:
            return None
        if r_lo < 0 or (n_robots is not None and r_hi >= n_robots):
            raise ValueError(f"scan robot indices must be in [0, {n_robots}), got [{r_lo}, {r_hi}]")
        if m < 0:
            return None
        if m == 0:
            return TerrainObservation.empty()
        slope = packed[4, :m]
        np.arctan(slope, out=slope)  # numpy's arctan, as numpy's path; the kernel the rest
        ints, floats, cls = _finish_kernel(m, packed, *self._finish_args)
        if cls.shape[0] == 0:  # (every fit dropped by the few-points slope rule)
            return TerrainObservation.empty()
        # The frozen dataclass's __init__ sets each field through object.__setattr__; the
        # instance dict filled directly is the same object at half the cost (once a step).
        obs = _new_instance(TerrainObservation)
        obs.__dict__.update(
            robot=ints[0],
            row=ints[1],
            col=ints[2],
            cls=cls,
            n_points=ints[3],
            slope_deg=floats[0],
            step_m=floats[1],
            height_m=floats[2],
        )
        return obs


def _robot_segments(
    robot: np.ndarray, counts: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Contiguous runs of one robot's points: ``(start, robot, length, order)``.

    The world emits robot after robot in ascending order with ``DepthScan.counts`` (points
    per robot), so ``order`` is ``None``; otherwise the points are stably sorted by robot
    first and ``order`` is that permutation.
    """
    if counts is not None and int(counts.sum()) == robot.shape[0]:
        length = counts[counts > 0]
        start = np.cumsum(length) - length
        ids = robot[start]
        if ids.shape[0] == 1 or bool((ids[1:] > ids[:-1]).all()):
            return start, ids, length, None
    order = None
    if robot.shape[0] > 1 and not bool((robot[1:] >= robot[:-1]).all()):
        order = np.argsort(robot, kind="stable")
        robot = robot[order]
    change = np.flatnonzero(robot[1:] != robot[:-1]) + 1
    start = np.concatenate(([0], change))
    length = np.diff(np.concatenate((start, [robot.shape[0]])))
    return start, robot[start], length, order


@functools.lru_cache(maxsize=32)
def _classifier(
    rows: int,
    cols: int,
    cell_size_m: float,
    min_points: int,
    thresholds: TerrainThresholds,
    fit: PlaneFitConfig,
) -> TerrainClassifier:
    """A shared classifier per argument set (classifiers hold no mutable state)."""
    return TerrainClassifier(
        (rows, cols), cell_size_m, min_points=min_points, thresholds=thresholds, fit=fit
    )


_BY_IDENTITY: dict[tuple, TerrainClassifier] = {}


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
    determined plane. Calls a cached :class:`TerrainClassifier` (immutable, so calls from
    several threads are safe).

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
    clf = terrain_classifier(
        shape, cell_size_m, min_points=min_points, thresholds=thresholds, fit=fit
    )
    return clf.classify(scan, n_robots=n_robots)


def terrain_classifier(
    shape: tuple[int, int],
    cell_size_m: float,
    *,
    min_points: int = 4,
    thresholds: TerrainThresholds = DEFAULT_THRESHOLDS,
    fit: PlaneFitConfig = DEFAULT_PLANE_FIT,
) -> TerrainClassifier:
    """The cached :class:`TerrainClassifier` that :func:`classify_terrain` calls with these
    arguments (for a caller that classifies many scans of one grid).

    Raises:
        ValueError: On a bad shape, cell size or ``min_points``.
    """
    rows, cols = int(shape[0]), int(shape[1])
    # By identity first: hashing the two frozen configs costs more than a small scan's fit.
    # The classifier holds both objects, so their ids stay theirs while it is cached here.
    ident = (rows, cols, cell_size_m, min_points, id(thresholds), id(fit))
    clf = _BY_IDENTITY.get(ident)
    if clf is None or clf.thresholds is not thresholds or clf.fit is not fit:
        clf = _classifier(rows, cols, float(cell_size_m), int(min_points), thresholds, fit)
        if len(_BY_IDENTITY) >= 32:  # (a generator's layouts come in some twenty shapes)
            _BY_IDENTITY.clear()
        _BY_IDENTITY[ident] = clf
    return clf
