"""Plain data exchanged between the world and the layers above it."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from usarteam.scene.types import Pose


class Primitive(IntEnum):
    """Primitive actions a robot executes in the world."""

    ROTATE_LEFT = 0
    """Rotate 45 deg counter-clockwise in place."""
    ROTATE_RIGHT = 1
    """Rotate 45 deg clockwise in place."""
    FORWARD = 2
    """Move one cell along the heading."""
    BACKWARD = 3
    """Move one cell against the heading."""
    TAG = 4
    """Tag a victim at a target cell (default: the cell in front)."""
    STANDBY = 5
    """Stay in place for a short time."""


@dataclass(frozen=True)
class DepthScan:
    """The 3D points of the four depth sensors of a group of robots, in the world frame.

    The world transforms the sensor-frame points with each robot's INS pose, so every consumer
    sees world coordinates (``x_m`` east with ``col``, ``y_m`` south with ``row``, ``z_m`` up).
    """

    points_m: np.ndarray
    """``float32 [N, 3]``: ``(x_m, y_m, z_m)`` of each point."""
    robot: np.ndarray
    """``int32 [N]``: index of the robot whose sensors saw the point."""
    sensor: np.ndarray
    """``uint8 [N]``: 0 front, 1 left, 2 right, 3 back."""
    counts: np.ndarray | None = None
    """``int64 [k]``: points per scanning robot, in the order of the scanning robots (the
    world's scans group the points by robot in ascending id, so ``np.split(points_m,
    np.cumsum(counts)[:-1])`` gives each robot's points). ``None`` if not provided."""


@dataclass(frozen=True)
class PaintedSamples:
    """What a rendered frame's pixels show: the heightmap samples (and the sky) that paint at
    least one pixel. Every pixel shows exactly one of them with that sample's colour and
    world ``x, y``, so a count of pixels per map cell, or a maximum of a colour test over the
    frame, is one over these few thousand rows (weighted by ``pixels``) instead of one over
    the 76,800 pixels."""

    rgb: np.ndarray
    """``uint8 [k, 3]``: colour of each sample (``CameraFrame.rgb`` of the pixels it paints)."""
    xy_m: np.ndarray
    """``float32 [k, 2]``: world ``(x_m, y_m)`` of each sample (``CameraFrame.points_m[...,
    :2]`` of its pixels); ``nan`` for the sky."""
    pixels: np.ndarray
    """``int [k]``: pixels each sample paints (>= 1; they add up to the frame's pixels)."""
    shape_px: tuple[int, int]
    """``(height, width)`` of the frame in pixels."""
    z_m: np.ndarray | None = None
    """``float32 [k]``: height of the top of each sample (the highest surface its pixels
    show; other robots' boxes included); ``nan`` for the sky. ``None`` if not provided."""


@dataclass(frozen=True)
class CameraFrame:
    """One forward RGB camera frame (320x240), rendered only when asked."""

    rgb: np.ndarray
    """``uint8 [240, 320, 3]``."""
    depth_m: np.ndarray
    """``float32 [240, 320]``: range to the surface seen by each pixel; ``inf`` where none."""
    points_m: np.ndarray
    """``float32 [240, 320, 3]``: world ``(x_m, y_m, z_m)`` of that surface; ``nan`` where none."""
    robot: int
    pose: Pose
    time_s: float
    painted: PaintedSamples | None = field(default=None, repr=False, compare=False)
    """The samples the pixels were gathered from, if the renderer provides them (the world's
    camera does): consumers that need only per-sample facts read these and leave the
    per-pixel arrays alone (the world's frames gather those on first access)."""

    def rows(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """``(depth_m, points_m)`` of the pixel rows ``[start, stop)``: views of the arrays
        here; the world's frames, which gather their arrays on first access, compute only
        these rows if the whole arrays were not asked for yet."""
        return self.depth_m[start:stop], self.points_m[start:stop]


@dataclass(frozen=True)
class StepResult:
    """What happened when the clock advanced to the next completion."""

    time_s: float
    """Clock time after the advance (simulated seconds)."""
    robots: np.ndarray
    """``int64 [k]``: robots whose primitive completed at ``time_s`` (now idle), ascending."""
    primitives: np.ndarray
    """``int64 [k]``: the :class:`Primitive` each of them completed."""
    collided: np.ndarray
    """``bool [k]``: whether that primitive ended in a collision (robot stayed in place)."""
    scan: DepthScan
    """Depth scans taken by those robots at their new poses."""
