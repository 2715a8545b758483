"""The forward RGB camera: a column ray-caster over the heightmap (voxel-space style).

Each of the 320 screen columns casts a ray over the heightmap; its samples, from near to far,
are projected to screen rows and drawn bottom-up with a running minimum of the projected row
(the y-buffer of Comanche-style voxel renderers): a sample paints the rows between its own top
and the top of everything nearer. Pitch is modelled as a horizon shift (exact for vertical
edges, a good approximation for the small pitch of a robot camera).

Per pixel the frame also gives ``depth_m`` (range from the camera) and ``points_m`` (world
``x, y, z``): the heightmap sample the column's ray hit, at the height of the pixel's line of
sight where the pixel sees the vertical face below that sample.

Implementation (all columns at once with numpy, ~3x faster than computing every quantity
per pixel): the samples are laid out column-major, ``[column, sample]``, with one extra *sky*
slot per column that paints the rows no sample reaches. After the y-buffer pass only the
slots that paint at least one row are kept (about 4,000 of the 37,000 on average over the
poses of ``benchmarks/camera.py``); every per-sample quantity (colour, world ``x, y``,
range, face bounds) is computed on those, one ``np.repeat`` of their numbers over their spans
gives each pixel its slot, and each output is then one gather from a small table.

The per-pixel gathers are most of a frame's cost and are deferred: a frame carries its
painting slots (:class:`usarteam.world.types.PaintedSamples`: colour, world ``x, y``, pixel
count) and gathers ``rgb`` when first read, ``depth_m`` and ``points_m`` when one of them is
(``CameraFrame.rows`` computes only some rows of those two). The controller's camera reads
pixels only for frames where some pixel can be skin (about a third in training), and range and
points only for the rows that can; what a frame covers is counted on the slots.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from usarteam.scene.types import Pose
from usarteam.world import jit
from usarteam.world.config import CameraConfig
from usarteam.world.sensors import PaddedHeights
from usarteam.world.types import CameraFrame, PaintedSamples

_OUTSIDE_BELOW_M = -100.0
"""Samples below this height lie outside the scene (the padded border): they neither paint
nor occlude."""


@jit.njit
def _ybuffer_kernel(
    hs: np.ndarray,
    cam_z: np.float32,
    focal: np.float32,
    horizon: np.float32,
    forward_m: np.ndarray,
    h: int,
    slots_out: np.ndarray,
    counts_out: np.ndarray,
) -> int:
    """:meth:`CameraRenderer._ybuffer` column by column (the same float32 operations in the
    same order; the python-float ``focal`` and ``horizon`` rounded to float32 as numpy does
    for a float32 array): writes the painting slots and their row counts to ``slots_out``
    and ``counts_out`` and returns how many there are."""
    n_s, w = hs.shape
    s1 = n_s + 1
    hf = np.float32(h)
    n = 0
    for c in range(w):
        run = h
        for j in range(n_s):
            v = hs[j, c]
            if v < _OUTSIDE_BELOW_M:
                top = h
            else:
                y = horizon + focal * (cam_z - v) / forward_m[j]
                y = np.ceil(y)
                if y < 0:
                    y = np.float32(0.0)
                elif y > hf:
                    y = hf
                top = int(y)
            if top < run:
                slots_out[n] = c * s1 + j
                counts_out[n] = run - top
                n += 1
                run = top
        if run > 0:  # the sky slot paints the rows above everything: [0, run)
            slots_out[n] = c * s1 + n_s
            counts_out[n] = run
            n += 1
    return n


@jit.njit
def _slot_kernel(
    slots: np.ndarray,
    hs: np.ndarray,
    off: np.ndarray,
    albedo_base: int,
    albedo: np.ndarray,
    robot_px: np.ndarray,
    has_robots: bool,
    robot_rgb: np.ndarray,
    sky_rgb: np.ndarray,
    shade: np.ndarray,
    is_sky: np.ndarray,
    sample_of_slot: np.ndarray,
    prev_sample_of_slot: np.ndarray,
    dc_f: np.ndarray,
    dr_f: np.ndarray,
    x_shift: float,
    y_shift: float,
    px_m: float,
    dist2_f: np.ndarray,
    j_of_slot: np.ndarray,
    colour_out: np.ndarray,
    xyz_out: np.ndarray,
    z_top_out: np.ndarray,
    dist2_out: np.ndarray,
    j_out: np.ndarray,
) -> None:
    """:meth:`CameraRenderer._slot_tables` slot by slot (``hs``, ``off`` and ``robot_px``
    flattened ``[sample, column]``): the same float32 shading, clip and truncation to uint8,
    the same float64 world ``x, y`` rounded to float32, written to the ``*_out`` arrays."""
    nan = np.float32(np.nan)
    for i in range(slots.shape[0]):
        k = slots[i]
        smp = sample_of_slot[k]
        if is_sky[k]:
            for ch in range(3):
                colour_out[i, ch] = sky_rgb[ch]
        else:
            a = off[smp] + albedo_base
            sh = shade[k]
            for ch in range(3):
                if has_robots and robot_px[smp]:
                    v = robot_rgb[ch] * sh
                else:
                    v = np.float32(albedo[a, ch]) * sh
                if v < 0:
                    v = np.float32(0.0)
                elif v > 255:
                    v = np.float32(255.0)
                colour_out[i, ch] = np.uint8(int(v))
        xyz_out[i, 0] = np.float32((dc_f[k] + x_shift) * px_m)
        xyz_out[i, 1] = np.float32((dr_f[k] + y_shift) * px_m)
        if is_sky[k]:
            xyz_out[i, 2] = nan
            z_top_out[i] = nan
        else:
            zt = hs[smp]
            zp = hs[prev_sample_of_slot[k]]
            xyz_out[i, 2] = zt if zt < zp else zp  # np.minimum: heights are never nan
            z_top_out[i] = zt
        dist2_out[i] = dist2_f[k]
        j_out[i] = j_of_slot[k]


@jit.njit
def _slot_map_kernel(counts: np.ndarray, pix_out: np.ndarray) -> None:
    """:meth:`CameraRenderer._slot_map` without the repeat and transpose: the column-major
    slots (each column's spans add up to its rows) painted bottom-up into ``pix_out``."""
    h, w = pix_out.shape
    i = 0
    for c in range(w):
        k = 0  # rows painted so far in this column, from the bottom
        while k < h:
            for _ in range(counts[i]):
                pix_out[h - 1 - k, c] = i
                k += 1
            i += 1


@jit.njit
def _gather_rows_kernel(table: np.ndarray, pix: np.ndarray, out: np.ndarray) -> None:
    """``out[r, c] = table[pix[r, c]]`` (``table.take(pix, axis=0)`` for a ``[k, 3]``
    table)."""
    h, w = pix.shape
    for r in range(h):
        for c in range(w):
            p = pix[r, c]
            for ch in range(table.shape[1]):
                out[r, c, ch] = table[p, ch]


class CameraRenderer:
    """Precomputed column rays of the camera for one scene; renders frames on request.

    Work buffers are reused between frames (never the returned arrays), so one renderer must
    not render from two threads at once.
    """

    def __init__(self, heights: PaddedHeights, config: CameraConfig) -> None:
        """Build the per-heading sample tables.

        Args:
            heights: The padded heightmap and albedo (border >= ``1.5 * max_range_m``).
            config: Camera geometry and colours.
        """
        self.config = config
        self.heights = heights
        px = heights.px_m
        if heights.pad_px * px < config.max_range_m * 1.5:
            raise ValueError(
                f"padded heightmap border {heights.pad_px} px x {px} m is too narrow for a "
                f"camera range of {config.max_range_m} m"
            )
        w, h = int(config.width_px), int(config.height_px)
        self.width_px, self.height_px = w, h
        focal = (w / 2.0) / math.tan(math.radians(config.hfov_deg) / 2.0)
        self.focal_px = focal
        self.horizon_px = h / 2.0 - focal * math.tan(math.radians(config.pitch_deg))
        n_s = math.floor((config.max_range_m - config.min_range_m) / config.sample_step_m) + 1
        self.n_samples = n_s
        fwd = (config.min_range_m + config.sample_step_m * np.arange(n_s)).astype(np.float64)
        self.forward_m = fwd.astype(np.float32)
        lateral = (np.arange(w) + 0.5 - w / 2.0) / focal  # metres right per metre forward
        # Ray tables per heading, [sample, column]: pixel offsets from the robot's pixel.
        self._dr = np.empty((8, n_s, w), dtype=np.int32)
        self._dc = np.empty((8, n_s, w), dtype=np.int32)
        off = np.empty((8, n_s, w), dtype=np.int64)
        # Per-slot tables over the column-major [column, sample + sky] layout (flattened).
        s1 = n_s + 1
        self._dr_f = np.full((8, w, s1), np.nan)  # sky slot: nan -> x, y = nan
        self._dc_f = np.full((8, w, s1), np.nan)
        self._dist2 = np.full((8, w, s1), np.inf, dtype=np.float32)  # sky: inf range
        # Range of |(d_row, d_col)| (pixels) per sample distance, the columns' lateral slopes
        # and the heading's axes: they bound where other robots' boxes can show.
        self._rad_lo_px = np.empty((8, n_s))
        self._rad_hi_px = np.empty((8, n_s))
        self._lateral = lateral
        self._axes: list[tuple[float, float, float, float]] = []
        for hd in range(8):
            a = hd * np.pi / 4.0
            # (d_row, d_col) per metre forward and per metre to the right (rows grow south).
            f_r, f_c = -math.sin(a), math.cos(a)
            r_r, r_c = math.cos(a), math.sin(a)
            self._axes.append((f_r, f_c, r_r, r_c))
            dr = np.rint((fwd[:, None] * (f_r + lateral[None, :] * r_r)) / px).astype(np.int64)
            dc = np.rint((fwd[:, None] * (f_c + lateral[None, :] * r_c)) / px).astype(np.int64)
            self._dr[hd], self._dc[hd] = dr, dc
            off[hd] = dr * heights.width_px + dc
            self._dr_f[hd, :, :n_s] = dr.T
            self._dc_f[hd, :, :n_s] = dc.T
            self._dist2[hd, :, :n_s] = (((dr * px) ** 2 + (dc * px) ** 2).astype(np.float32)).T
            rad = np.hypot(dr, dc)
            self._rad_lo_px[hd], self._rad_hi_px[hd] = rad.min(axis=1), rad.max(axis=1)
        reach_px = int(max(np.abs(self._dr).max(), np.abs(self._dc).max()))
        if reach_px > heights.pad_px:
            raise ValueError(
                f"camera rays reach {reach_px} px from the robot (hfov_deg={config.hfov_deg}, "
                f"max_range_m={config.max_range_m}) beyond the padded border of "
                f"{heights.pad_px} px: a narrower field of view or a wider border is needed"
            )
        # Offsets made non-negative, so a frame gathers from a view of the heightmap that
        # starts ``_off_min`` pixels before the robot's pixel (no per-frame index addition).
        self._off_min = int(off.min())
        self._off = (off - self._off_min).astype(np.intp)
        self._dr_f = self._dr_f.reshape(8, -1)
        self._dc_f = self._dc_f.reshape(8, -1)
        self._dist2 = self._dist2.reshape(8, -1)
        slot = np.arange(w * s1, dtype=np.intp)
        col_of, j_of = np.divmod(slot, s1)
        self._is_sky = j_of == n_s
        # Sample index (into [sample, column]) of each slot; the sky slot maps to sample 0 of
        # its column (a dummy: its values are overwritten).
        j_s = np.where(self._is_sky, 0, j_of)
        self._sample_of_slot = j_s * w + col_of
        # The sample nearer on the same ray (itself for the first sample).
        self._prev_sample_of_slot = np.maximum(j_s - 1, 0) * w + col_of
        self._j_of_slot = j_s
        shade = (1.0 - config.shading * fwd / config.max_range_m).astype(np.float32)
        self._shade = shade[j_s]
        # Line-of-sight drop below the camera per screen row and sample distance (metres):
        # (row + 0.5 - horizon) * forward / focal, the same float64 arithmetic per pixel.
        row_term = np.arange(h, dtype=np.int64)[:, None] + 0.5 - self.horizon_px
        self._los_drop = (row_term * self.forward_m[None, :].astype(np.float64)) / focal
        self._row_base = (np.arange(h, dtype=np.intp) * n_s)[:, None]
        self._slot_ids = np.arange(w * s1, dtype=np.intp)
        # Reused work buffers (never returned); screen rows fit int16 for any usual frame.
        row_t = np.int16 if h < 2**15 else np.int32
        self._top_a = np.empty((n_s, w), dtype=row_t)
        self._top_b = np.empty((n_s, w), dtype=row_t)
        self._span = np.empty((s1, w), dtype=row_t)
        self._slots_buf = np.empty(w * s1, dtype=np.intp)
        self._counts_buf = np.empty(w * s1, dtype=row_t)
        self._no_robot = np.zeros(1, dtype=bool)
        self._robot_rgb = np.array(config.robot_rgb, dtype=np.float32)
        self._sky_rgb = np.array(config.sky_rgb, dtype=np.uint8)

    def render(
        self,
        row: int,
        col: int,
        heading: int,
        *,
        robot: int = -1,
        time_s: float = 0.0,
        other_rows: np.ndarray | None = None,
        other_cols: np.ndarray | None = None,
    ) -> CameraFrame:
        """Render the frame of a camera on the robot at cell ``(row, col)``, ``heading``.

        Args:
            row: Cell row of the robot.
            col: Cell col.
            heading: Heading 0..7.
            robot: Robot id stored in the frame.
            time_s: Clock time stored in the frame.
            other_rows: Cell rows of other robots, drawn as dark boxes.
            other_cols: Their cell cols.

        Returns:
            The :class:`CameraFrame`.
        """
        cfg = self.config
        hgt = self.heights
        w, h = self.width_px, self.height_px
        base = int(hgt.robot_pixel(np.int64(row), np.int64(col)))
        ground = float(hgt.flat[base])
        cam_z = ground + cfg.height_m
        view = hgt.flat[base + self._off_min :]  # offsets are relative to this view
        off = self._off[heading]
        hs = view.take(off)  # [sample, column]
        robot_px: np.ndarray | None = None
        if other_rows is not None and other_cols is not None and len(other_rows) > 0:
            robot_px = self._draw_robots(hs, row, col, heading, other_rows, other_cols)
        if jit.enabled():
            n = _ybuffer_kernel(
                hs,
                np.float32(cam_z),
                np.float32(self.focal_px),
                np.float32(self.horizon_px),
                self.forward_m,
                h,
                self._slots_buf,
                self._counts_buf,
            )
            slots = self._slots_buf[:n].copy()
            counts = self._counts_buf[:n].copy()
        else:
            slots, counts = self._ybuffer(hs, cam_z)

        # Per-slot quantities, on the painting slots only.
        if jit.enabled():
            colour_u8, xyz, z_top, dist2, j_slot = self._slot_tables_jit(
                slots, hs, off, base, heading, robot_px
            )
        else:
            colour_u8, xyz, z_top, dist2, j_slot = self._slot_tables(
                slots, hs, off, base, heading, robot_px
            )

        painted = PaintedSamples(
            rgb=colour_u8, xy_m=xyz[:, :2], pixels=counts, shape_px=(h, w), z_m=z_top
        )
        return _GatheredFrame(
            self,
            (counts, colour_u8, xyz, z_top, dist2, j_slot, cam_z),
            painted=painted,
            robot=int(robot),
            pose=Pose(int(row), int(col), int(heading)),
            time_s=float(time_s),
        )

    def _slot_tables(
        self,
        slots: np.ndarray,
        hs: np.ndarray,
        off: np.ndarray,
        base: int,
        heading: int,
        robot_px: np.ndarray | None,
    ) -> tuple[np.ndarray, ...]:
        """The per-slot tables of the painting ``slots`` with numpy (the reference of
        :func:`_slot_kernel`).

        Returns:
            ``(colour_u8, xyz, z_top, dist2, j_slot)``: per slot, its colour, world ``x, y``
            and lowest visible height, the top of its sample, its squared horizontal range
            and its sample index along the ray.
        """
        cfg = self.config
        hgt = self.heights
        sky = self._is_sky.take(slots)
        sample = self._sample_of_slot.take(slots)
        colour = hgt.albedo_flat.take(off.take(sample) + (base + self._off_min), axis=0)
        colour = colour.astype(np.float32)
        if robot_px is not None:
            colour[robot_px.take(sample)] = cfg.robot_rgb  # (sky slots are recoloured below)
        colour *= self._shade.take(slots)[:, None]
        colour_u8 = np.clip(colour, 0, 255).astype(np.uint8)
        colour_u8[sky] = cfg.sky_rgb
        # Per slot: world x, y and the lowest height the pixel can see (the top of the
        # nearer sample: the face below this sample spans [low, z_top]); one gather of these
        # three gives the frame's points, whose z is then raised to the line of sight.
        n_paint = slots.shape[0]
        xyz = np.empty((n_paint, 3), dtype=np.float32)
        c0 = hgt.pad_px - 0.5
        prow, pcol = divmod(base, hgt.width_px)
        xyz[:, 0] = (self._dc_f[heading].take(slots) + (pcol - c0)) * hgt.px_m
        xyz[:, 1] = (self._dr_f[heading].take(slots) + (prow - c0)) * hgt.px_m
        z_top = hs.take(sample)
        np.minimum(hs.take(self._prev_sample_of_slot.take(slots)), z_top, out=xyz[:, 2])
        xyz[sky, 2] = np.nan  # sky pixels get z = nan
        z_top[sky] = np.nan
        dist2 = self._dist2[heading].take(slots)
        j_slot = self._j_of_slot.take(slots)

        return colour_u8, xyz, z_top, dist2, j_slot

    def _slot_tables_jit(
        self,
        slots: np.ndarray,
        hs: np.ndarray,
        off: np.ndarray,
        base: int,
        heading: int,
        robot_px: np.ndarray | None,
    ) -> tuple[np.ndarray, ...]:
        """:meth:`_slot_tables` with :func:`_slot_kernel` (the same values, byte for byte)."""
        hgt = self.heights
        n = slots.shape[0]
        colour_u8 = np.empty((n, 3), dtype=np.uint8)
        xyz = np.empty((n, 3), dtype=np.float32)
        z_top = np.empty(n, dtype=hs.dtype)
        dist2 = np.empty(n, dtype=np.float32)
        j_slot = np.empty(n, dtype=self._j_of_slot.dtype)
        c0 = hgt.pad_px - 0.5
        prow, pcol = divmod(base, hgt.width_px)
        _slot_kernel(
            slots,
            hs.reshape(-1),
            off.reshape(-1),
            base + self._off_min,
            hgt.albedo_flat,
            self._no_robot if robot_px is None else robot_px.reshape(-1),
            robot_px is not None,
            self._robot_rgb,
            self._sky_rgb,
            self._shade,
            self._is_sky,
            self._sample_of_slot,
            self._prev_sample_of_slot,
            self._dc_f[heading],
            self._dr_f[heading],
            float(pcol - c0),
            float(prow - c0),
            float(hgt.px_m),
            self._dist2[heading],
            self._j_of_slot,
            colour_u8,
            xyz,
            z_top,
            dist2,
            j_slot,
        )
        return colour_u8, xyz, z_top, dist2, j_slot

    def _ybuffer(self, hs: np.ndarray, cam_z: float) -> tuple[np.ndarray, np.ndarray]:
        """The y-buffer pass with numpy (the reference of :func:`_ybuffer_kernel`).

        Returns:
            ``(slots, counts)``: the column-major slots (``[column, sample + sky]``,
            flattened) that paint at least one row, column by column, and how many rows each
            paints.
        """
        h, n_s = self.height_px, self.n_samples
        outside = hs < _OUTSIDE_BELOW_M
        y_top = self.horizon_px + self.focal_px * (np.float32(cam_z) - hs) / self.forward_m[:, None]
        np.ceil(y_top, out=y_top)
        np.clip(y_top, 0, h, out=y_top)
        top = self._top_a
        top[...] = y_top
        top[outside] = h  # nothing outside the scene: it neither paints nor occludes
        # Running minimum of the top rows along each ray: a log-step (Hillis-Steele) scan,
        # several times faster than np.minimum.accumulate along the short axis.
        run, nxt = top, self._top_b
        shift = 1
        while shift < n_s:
            nxt[:shift] = run[:shift]
            np.minimum(run[shift:], run[:-shift], out=nxt[shift:])
            run, nxt = nxt, run
            shift *= 2
        # Rows painted by each sample: [run, previous run); the sky slot paints [0, last run).
        span = self._span
        np.subtract(h, run[0], out=span[0])
        np.subtract(run[:-1], run[1:], out=span[1:n_s])
        span[n_s] = run[-1]
        span_t = span.T.ravel()  # column-major slots: [column, sample + sky]
        slots = np.flatnonzero(span_t != 0)  # the slots that paint, column by column
        counts = span_t.take(slots)  # pixels each painting slot paints
        return slots, counts

    def _slot_map(self, counts: np.ndarray) -> np.ndarray:
        """``intp [H, W]``: the painting slot (index into the frame's slot tables) of every
        pixel."""
        w, h = self.width_px, self.height_px
        if jit.enabled():
            pix = np.empty((h, w), dtype=np.intp)
            _slot_map_kernel(counts, pix)
            return pix
        # Pixels in column-major, bottom-up order (each column's spans add up to h rows):
        # the index of the painting slot of every pixel, then turned to [row, column].
        pix_t = np.repeat(self._slot_ids[: counts.shape[0]], counts)
        pix = np.empty((h, w), dtype=np.intp)
        np.copyto(pix, pix_t.reshape(w, h)[:, ::-1].T)
        return pix

    def _surface(
        self,
        pix: np.ndarray,
        row0: int,
        xyz: np.ndarray,
        z_top: np.ndarray,
        dist2: np.ndarray,
        j_slot: np.ndarray,
        cam_z: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(depth_m, points_m)`` of the pixel rows ``[row0, row0 + len(pix))`` (``pix``: their
        slots): per pixel, gathers from the slot tables (the same arithmetic for any rows)."""
        n_rows = pix.shape[0]
        points = xyz.take(pix, axis=0)
        # Height of each pixel's line of sight at the sample's distance: on the vertical face
        # between the previous sample's surface and this sample's (z of the sample on floor).
        z_los = (cam_z - self._los_drop[row0 : row0 + n_rows]).astype(np.float32)  # [row, sample]
        rj = j_slot.take(pix)
        rj += self._row_base[:n_rows]
        z = z_los.take(rj)
        np.maximum(z, points[..., 2], out=z)
        np.minimum(z, z_top.take(pix), out=z)
        points[..., 2] = z
        dz = z
        dz -= np.float32(cam_z)
        d2 = dist2.take(pix)
        dz *= dz
        dz += d2
        np.fmax(dz, d2, out=dz)  # sky: nan + inf -> inf (elsewhere dz^2 + d2 >= d2)
        depth = np.sqrt(dz, out=dz)
        return depth, points

    def _draw_robots(
        self,
        hs: np.ndarray,
        row: int,
        col: int,
        heading: int,
        other_rows: np.ndarray,
        other_cols: np.ndarray,
    ) -> np.ndarray | None:
        """Raise the samples in other robots' boxes to the box tops (in place in ``hs``).

        Returns:
            ``bool [sample, column]``, the samples inside a box, or ``None`` if none is.
        """
        cfg = self.config
        hgt = self.heights
        ppc = hgt.px_per_cell
        reach = math.ceil(cfg.max_range_m / (ppc * hgt.px_m)) + 1
        near = (np.abs(other_rows - row) <= reach) & (np.abs(other_cols - col) <= reach)
        near &= (other_rows != row) | (other_cols != col)  # not a robot at the camera
        half = ppc // 2
        slack = half * math.sqrt(2.0) + 1e-6
        f_r, f_c, r_r, r_c = self._axes[heading]
        robot_px: np.ndarray | None = None
        for orow, ocol in zip(other_rows[near], other_cols[near], strict=True):
            # Pixel offset of the other robot's centre from this robot's centre pixel.
            odr, odc = int(orow - row) * ppc, int(ocol - col) * ppc
            # A box pixel lies within half * sqrt(2) of the centre: only the samples whose
            # distance from the robot can fall in that band need the box test.
            dist_px = math.hypot(odr, odc)
            can = (self._rad_hi_px[heading] >= dist_px - slack) & (
                self._rad_lo_px[heading] <= dist_px + slack
            )
            js = np.flatnonzero(can)
            if js.size == 0:
                continue
            j0, j1 = int(js[0]), int(js[-1]) + 1
            c0, c1 = self._box_columns(odr, odc, half + 0.5, f_r, f_c, r_r, r_c)
            if c0 >= c1:
                continue
            dr = self._dr[heading, j0:j1, c0:c1]
            dc = self._dc[heading, j0:j1, c0:c1]
            box = (np.abs(dr - odr) <= half) & (np.abs(dc - odc) <= half)
            if box.any():
                top = float(hgt.flat[hgt.robot_pixel(np.int64(orow), np.int64(ocol))])
                top += cfg.robot_height_m
                part = hs[j0:j1, c0:c1]
                hs[j0:j1, c0:c1] = np.where(box, np.maximum(part, np.float32(top)), part)
                if robot_px is None:
                    robot_px = np.zeros(hs.shape, dtype=bool)
                robot_px[j0:j1, c0:c1] |= box
        return robot_px

    def _box_columns(
        self, odr: int, odc: int, reach_px: float, f_r: float, f_c: float, r_r: float, r_c: float
    ) -> tuple[int, int]:
        """Columns ``[c0, c1)`` whose rays can hit a pixel within ``reach_px - 0.5`` (inf-norm)
        of the pixel offset ``(odr, odc)``.

        A sample rounds to a box pixel only if its unrounded position lies in the square of
        half-side ``reach_px`` around the centre, so the column's ray passes through that
        square: its lateral slope lies between the slopes of the square's corners. All
        columns when a corner is not in front (the slopes would not bound the rays), none when
        no corner is (the square lies behind the camera, every unrounded sample in front).
        """
        slopes = []
        behind = 0
        for sr in (-reach_px, reach_px):
            for sc in (-reach_px, reach_px):
                fwd = f_r * (odr + sr) + f_c * (odc + sc)
                if fwd <= 0.0:
                    behind += 1
                    continue
                slopes.append((r_r * (odr + sr) + r_c * (odc + sc)) / fwd)
        if behind == 4:
            return 0, 0
        if behind:
            return 0, self.width_px
        eps = 1e-6
        c0 = int(np.searchsorted(self._lateral, min(slopes) - eps, side="left"))
        c1 = int(np.searchsorted(self._lateral, max(slopes) + eps, side="right"))
        return c0, c1


class _Gathered:
    """A per-pixel array of a :class:`_GatheredFrame`, gathered on first access.

    A non-data descriptor: once gathered the array sits in the instance's ``__dict__``,
    which then shadows this descriptor (plain attribute reads from there on).
    """

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: _GatheredFrame | None, owner: type | None = None) -> Any:
        if obj is None:
            return self
        obj._gather(self.name)
        return obj.__dict__[self.name]


class _GatheredFrame(CameraFrame):
    """A :class:`CameraFrame` whose per-pixel arrays are gathered from the slot tables when
    first read (``rgb`` on its own, ``depth_m`` and ``points_m`` together), and whose
    :meth:`rows` gathers only the rows asked for.

    The controller's camera needs only the painted samples of most frames (what the frame
    covers, and whether any pixel can be skin: :attr:`CameraFrame.painted`), and the victim
    detector only the rows that can hold skin; the per-pixel gathers are most of a frame's
    cost. Every value is the one an eager render computes, with the same arithmetic.
    """

    rgb = _Gathered()
    depth_m = _Gathered()
    points_m = _Gathered()

    def __init__(
        self,
        renderer: CameraRenderer,
        tables: tuple[Any, ...],
        *,
        painted: PaintedSamples,
        robot: int,
        pose: Pose,
        time_s: float,
    ) -> None:
        # Frozen dataclass fields: set through object.__setattr__ (as its own __init__ does).
        object.__setattr__(self, "robot", robot)
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "painted", painted)
        object.__setattr__(self, "_renderer", renderer)
        object.__setattr__(self, "_tables", tables)
        object.__setattr__(self, "_pix", None)

    def _slots(self) -> np.ndarray:
        pix = self.__dict__["_pix"]
        if pix is None:
            pix = self._renderer._slot_map(self._tables[0])
            self.__dict__["_pix"] = pix
        return pix

    def _gather(self, name: str) -> None:
        d = self.__dict__
        if name in d:
            return
        _, colour_u8, *surface = self._tables
        if name == "rgb":
            pix = self._slots()
            if jit.enabled():
                rgb = np.empty((*pix.shape, 3), dtype=colour_u8.dtype)
                _gather_rows_kernel(colour_u8, pix, rgb)
                d["rgb"] = rgb
            else:
                d["rgb"] = colour_u8.take(pix, axis=0)
        else:
            d["depth_m"], d["points_m"] = self._renderer._surface(self._slots(), 0, *surface)

    def rows(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        d = self.__dict__
        if "depth_m" in d:
            return d["depth_m"][start:stop], d["points_m"][start:stop]
        start, stop, _ = slice(start, stop).indices(self.painted.shape_px[0])
        _, _, *surface = self._tables
        return self._renderer._surface(self._slots()[start:stop], start, *surface)
