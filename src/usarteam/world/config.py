"""Configuration of the world: robot kinematics, clock quantum, depth sensors, INS, camera."""

from __future__ import annotations

from dataclasses import dataclass, field


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not value >= 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")


@dataclass(frozen=True)
class DepthSensorConfig:
    """The four depth sensors (front, left, right, back) every robot carries.

    All four sit at the robot's cell centre, ``height_m`` above the ground under the robot.
    Each casts ``rays_per_sensor`` horizontal rays spread evenly over ``fov_deg``; every ray is
    sampled every ``sample_step_m`` from ``min_range_m`` to ``range_m`` on the heightmap.
    """

    fov_deg: float = 90.0
    """Horizontal field of view of each sensor (4 x 90 deg covers the full circle)."""
    range_m: float = 3.0
    """Maximum range of a ray (horizontal distance)."""
    min_range_m: float = 0.3
    """First sample of a ray: the robot's own footprint (0.5 m cell) is not sensed."""
    rays_per_sensor: int = 16
    """Rays per sensor. 64 rays in all put two rays through every 0.5 m cell out to ~2.5 m."""
    sample_step_m: float = 0.1
    """Distance between samples along a ray (the heightmap resolution)."""
    height_m: float = 0.3
    """Height of the sensors above the ground under the robot."""
    points_per_cell: float = 6.0
    """Target number of returned points per 0.5 m cell: near the robot the rays oversample the
    floor, so visible samples are thinned (ordered dithering) down to about this density.
    ``0`` keeps every distinct visible sample."""
    range_noise_m: float = 0.01
    """Sigma of the Gaussian noise on each point's horizontal range; the point moves along
    its beam (sensor to point), so its height error is the range error times the slope of
    the beam."""

    noise_table_size: int = 1 << 18
    """Size of the per-world table of standard normals the range noise is taken from (a
    window at a random offset per scan; i.i.d. within a scan, ~20x cheaper than fresh
    draws). Regenerated from the seed on every seeded reset. ``0`` draws fresh normals."""

    visibility_cache_poses: int = 32768
    """Poses (cell x heading) whose visible samples are cached: the scene is static, so a
    pose sees the same surface samples every time and only the noise is drawn anew (results
    are identical with or without the cache). ~1 kB per pose; cleared when full. ``0`` turns
    it off."""

    def __post_init__(self) -> None:
        _positive("DepthSensorConfig.fov_deg", self.fov_deg)
        if (
            int(self.visibility_cache_poses) != self.visibility_cache_poses
            or self.visibility_cache_poses < 0
        ):
            raise ValueError(
                f"DepthSensorConfig.visibility_cache_poses must be an int >= 0, got "
                f"{self.visibility_cache_poses!r}"
            )
        if int(self.noise_table_size) != self.noise_table_size or self.noise_table_size < 0:
            raise ValueError(
                f"DepthSensorConfig.noise_table_size must be an int >= 0, got "
                f"{self.noise_table_size!r}"
            )
        _positive("DepthSensorConfig.range_m", self.range_m)
        _non_negative("DepthSensorConfig.min_range_m", self.min_range_m)
        if self.min_range_m >= self.range_m:
            raise ValueError(
                f"DepthSensorConfig.min_range_m ({self.min_range_m}) must be below "
                f"range_m ({self.range_m})"
            )
        if int(self.rays_per_sensor) != self.rays_per_sensor or self.rays_per_sensor < 1:
            raise ValueError(
                f"DepthSensorConfig.rays_per_sensor must be a positive int, "
                f"got {self.rays_per_sensor!r}"
            )
        _positive("DepthSensorConfig.sample_step_m", self.sample_step_m)
        _positive("DepthSensorConfig.height_m", self.height_m)
        _non_negative("DepthSensorConfig.points_per_cell", self.points_per_cell)
        _non_negative("DepthSensorConfig.range_noise_m", self.range_noise_m)


@dataclass(frozen=True)
class CameraConfig:
    """The forward RGB camera (a column ray-caster over the heightmap)."""

    width_px: int = 320
    """Frame width (the paper's robots have a 320x240 camera)."""
    height_px: int = 240
    """Frame height."""
    hfov_deg: float = 65.0
    """Horizontal field of view; square pixels give ~51 deg vertically."""
    height_m: float = 0.4
    """Camera height above the ground under the robot."""
    pitch_deg: float = 10.0
    """Downward pitch (a horizon shift: the voxel-space approximation, good for small pitch)."""
    max_range_m: float = 6.0
    """Farthest surface drawn; beyond it the background colour."""
    sample_step_m: float = 0.05
    """Distance between samples along each column's ray."""
    min_range_m: float = 0.25
    """First sample of each column's ray (the bottom rows see the floor ~0.5 m ahead)."""
    shading: float = 0.35
    """Fraction by which colours darken linearly from 0 m to ``max_range_m``."""
    sky_rgb: tuple[int, int, int] = (150, 170, 200)
    """Background colour where no surface is hit (blue-grey: never skin-coloured)."""
    robot_rgb: tuple[int, int, int] = (40, 40, 45)
    """Colour of other robots, drawn as dark boxes."""
    robot_height_m: float = 0.35
    """Height of the box drawn for another robot."""

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if int(value) != value or value < 2:
                raise ValueError(f"CameraConfig.{name} must be an int >= 2, got {value!r}")
        if not 0 < self.hfov_deg < 180:
            raise ValueError(f"CameraConfig.hfov_deg must be in (0, 180), got {self.hfov_deg!r}")
        _positive("CameraConfig.height_m", self.height_m)
        if not -45 <= self.pitch_deg <= 45:
            raise ValueError(
                f"CameraConfig.pitch_deg must be in [-45, 45] (horizon-shift model), "
                f"got {self.pitch_deg!r}"
            )
        _positive("CameraConfig.max_range_m", self.max_range_m)
        _positive("CameraConfig.sample_step_m", self.sample_step_m)
        _positive("CameraConfig.min_range_m", self.min_range_m)
        if not 0 <= self.shading < 1:
            raise ValueError(f"CameraConfig.shading must be in [0, 1), got {self.shading!r}")
        _positive("CameraConfig.robot_height_m", self.robot_height_m)


@dataclass(frozen=True)
class WorldConfig:
    """Robot kinematics, the event clock and the sensors of the fast 2.5D world."""

    speed_m_s: float = 0.5
    """Driving speed on open floor (a Pioneer P3AT drives at about 0.5 m/s in rubble)."""
    climb_speed_factor: float = 0.5
    """Speed multiplier when the target cell is climbable rubble (slower)."""
    turn_time_s: float = 0.5
    """Time to rotate 45 deg in place."""
    tag_time_s: float = 1.0
    """Time to tag a victim (stop, mark the map)."""
    standby_time_s: float = 1.0
    """Time a STANDBY primitive lasts."""
    time_quantum_s: float = 0.25
    """Every duration is rounded to a whole number of quanta (at least one). The clock counts
    integer quanta, so robots that finish at the same instant finish at exactly the same tick
    and are processed (and sensed) as one vectorised batch; there are no float ties. With the
    defaults the durations are 0.5 s (turn), 1.0 s (move, tag, standby), 1.5 s (diagonal
    move, exactly 1.41 s), 2.0 s (climb), 2.75 s (diagonal climb, exactly 2.83 s). A coarser
    quantum batches more robots per instant, which is what makes the sensing pipeline fast
    (20 robots: ~1.7 robots per instant at 0.05 s, ~5 at 0.25 s, ~10 at 0.5 s)."""
    ins_xy_noise_m: float = 0.0
    """Sigma of the Gaussian error of the INS position, drawn anew at every scan of the robot
    (no drift); the scan's points and ``World.ins_pose`` use that reading. ``0``: exact."""
    ins_heading_noise_rad: float = 0.0
    """Sigma of the Gaussian error of the INS heading, drawn like the position error."""
    record_events: bool = False
    """Append one tuple per completed primitive to ``World.events`` (off: keeps steps cheap)."""
    depth: DepthSensorConfig = field(default_factory=DepthSensorConfig)
    """The four depth sensors."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    """The forward RGB camera."""

    def __post_init__(self) -> None:
        _positive("WorldConfig.speed_m_s", self.speed_m_s)
        if not 0 < self.climb_speed_factor <= 1:
            raise ValueError(
                f"WorldConfig.climb_speed_factor must be in (0, 1], got {self.climb_speed_factor!r}"
            )
        _positive("WorldConfig.turn_time_s", self.turn_time_s)
        _positive("WorldConfig.tag_time_s", self.tag_time_s)
        _positive("WorldConfig.standby_time_s", self.standby_time_s)
        _positive("WorldConfig.time_quantum_s", self.time_quantum_s)
        _non_negative("WorldConfig.ins_xy_noise_m", self.ins_xy_noise_m)
        _non_negative("WorldConfig.ins_heading_noise_rad", self.ins_heading_noise_rad)
        if not isinstance(self.depth, DepthSensorConfig):
            raise ValueError(f"WorldConfig.depth must be a DepthSensorConfig, got {self.depth!r}")
        if not isinstance(self.camera, CameraConfig):
            raise ValueError(f"WorldConfig.camera must be a CameraConfig, got {self.camera!r}")
