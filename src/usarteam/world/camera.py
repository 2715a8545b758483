"""The forward RGB camera: a column ray-caster over the heightmap (voxel-space style).

Each of the 320 screen columns casts a ray over the heightmap; its samples, from near to far,
are projected to screen rows and drawn bottom-up with a running minimum of the projected row
(the y-buffer of Comanche-style voxel renderers): a sample paints the rows between its own top
and the top of everything nearer. All columns are processed at once with numpy; the spans are
painted with one ``np.repeat``. Pitch is modelled as a horizon shift (exact for vertical
edges, a good approximation for the small pitch of a robot camera).

Per pixel the frame also gives ``depth_m`` (range from the camera) and ``points_m`` (world
``x, y, z``): the heightmap sample the column's ray hit, at the height of the pixel's line of
sight where the pixel sees the vertical face below that sample.
"""

from __future__ import annotations

import math

import numpy as np

from usarteam.scene.types import Pose
from usarteam.world.config import CameraConfig
from usarteam.world.sensors import PaddedHeights
from usarteam.world.types import CameraFrame


class CameraRenderer:
    """Precomputed column rays of the camera for one scene; renders frames on request."""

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
        fwd = (config.min_range_m + config.sample_step_m * np.arange(n_s)).astype(np.float64)
        self.forward_m = fwd.astype(np.float32)
        lateral = (np.arange(w) + 0.5 - w / 2.0) / focal  # metres right per metre forward
        self._off = np.empty((8, n_s, w), dtype=np.intp)
        self._dr = np.empty((8, n_s, w), dtype=np.int64)
        self._dc = np.empty((8, n_s, w), dtype=np.int64)
        self._dist2 = np.empty((8, n_s, w), dtype=np.float32)
        for hd in range(8):
            a = hd * np.pi / 4.0
            # (d_row, d_col) per metre forward and per metre to the right (rows grow south).
            f_r, f_c = -math.sin(a), math.cos(a)
            r_r, r_c = math.cos(a), math.sin(a)
            dr = np.rint((fwd[:, None] * (f_r + lateral[None, :] * r_r)) / px).astype(np.int64)
            dc = np.rint((fwd[:, None] * (f_c + lateral[None, :] * r_c)) / px).astype(np.int64)
            self._dr[hd], self._dc[hd] = dr, dc
            self._off[hd] = dr * heights.width_px + dc
            self._dist2[hd] = ((dr * px) ** 2 + (dc * px) ** 2).astype(np.float32)
        self._shade = (1.0 - config.shading * fwd / config.max_range_m).astype(np.float32)
        self._sample_ids_t = np.arange(n_s * w, dtype=np.int64).reshape(n_s, w).T.ravel()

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
        hp = self.heights.flat
        w, h = self.width_px, self.height_px
        ppc = self.heights.px_per_cell
        base = int(self.heights.robot_pixel(np.int64(row), np.int64(col)))
        ground = float(hp[base])
        cam_z = ground + cfg.height_m
        idx = self._off[heading] + base
        hs = hp.take(idx)
        outside = hs < -100.0
        robot_px = np.zeros(hs.shape, dtype=bool)
        if other_rows is not None and other_cols is not None and len(other_rows) > 0:
            reach = math.ceil(cfg.max_range_m / (ppc * self.heights.px_m)) + 1
            near = (np.abs(other_rows - row) <= reach) & (np.abs(other_cols - col) <= reach)
            near &= (other_rows != row) | (other_cols != col)  # not a robot at the camera
            dr, dc = self._dr[heading], self._dc[heading]
            half = ppc // 2
            for orow, ocol in zip(other_rows[near], other_cols[near], strict=True):
                # Pixel offset of the other robot's centre from this robot's centre pixel.
                odr, odc = int(orow - row) * ppc, int(ocol - col) * ppc
                box = (np.abs(dr - odr) <= half) & (np.abs(dc - odc) <= half)
                if box.any():
                    top = float(hp[self.heights.robot_pixel(np.int64(orow), np.int64(ocol))])
                    top += cfg.robot_height_m
                    hs = np.where(box, np.maximum(hs, np.float32(top)), hs)
                    robot_px |= box
        fwd = self.forward_m[:, None]
        y_top = self.horizon_px + self.focal_px * (np.float32(cam_z) - hs) / fwd
        top = np.clip(np.ceil(y_top), 0, h).astype(np.int64)
        top[outside] = h  # nothing outside the scene: it neither paints nor occludes
        run = np.minimum.accumulate(top, axis=0)
        prev = np.empty_like(run)
        prev[0] = h
        prev[1:] = run[:-1]
        span = prev - run  # rows painted by each sample: [run, prev)
        ids = np.repeat(self._sample_ids_t, span.T.ravel())
        cover = h - run[-1]
        col_of = np.repeat(np.arange(w, dtype=np.int64), cover)
        start = np.cumsum(cover) - cover
        rows_px = (h - 1) - (np.arange(ids.shape[0], dtype=np.int64) - start[col_of])
        flat_px = rows_px * w + col_of

        sample_px = idx.ravel().take(ids)
        j = ids // w
        rgb = np.empty((h * w, 3), dtype=np.uint8)
        rgb[:] = cfg.sky_rgb
        colour = self.heights.albedo_flat.take(sample_px, axis=0).astype(np.float32)
        is_robot = robot_px.ravel().take(ids)
        colour[is_robot] = cfg.robot_rgb
        colour *= self._shade.take(j)[:, None]
        rgb[flat_px] = np.clip(colour, 0, 255).astype(np.uint8)

        # Height of each pixel's line of sight at the sample's distance: on the vertical face
        # between the previous sample's surface and this sample's (z of the sample on floor).
        f_j = self.forward_m.take(j)
        z_los = (cam_z - (rows_px + 0.5 - self.horizon_px) * f_j / self.focal_px).astype(np.float32)
        h_prev = np.empty_like(hs)
        h_prev[0] = hs[0]
        h_prev[1:] = hs[:-1]
        z_top = hs.ravel().take(ids)
        z = np.minimum(z_top, np.maximum(z_los, np.minimum(h_prev.ravel().take(ids), z_top)))
        x, y = self.heights.pixel_xy_m(sample_px)
        dz = z - np.float32(cam_z)
        depth = np.full(h * w, np.inf, dtype=np.float32)
        depth[flat_px] = np.sqrt(self._dist2[heading].ravel().take(ids) + dz * dz)
        points = np.full((h * w, 3), np.nan, dtype=np.float32)
        points[flat_px, 0] = x
        points[flat_px, 1] = y
        points[flat_px, 2] = z
        return CameraFrame(
            rgb=rgb.reshape(h, w, 3),
            depth_m=depth.reshape(h, w),
            points_m=points.reshape(h, w, 3),
            robot=int(robot),
            pose=Pose(int(row), int(col), int(heading)),
            time_s=float(time_s),
        )
