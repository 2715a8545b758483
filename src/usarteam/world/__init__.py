"""The fast 2.5D world: robots, primitives, the event clock, collisions and sensors.

``World(scene, n_robots, WorldConfig(), seed=...)`` is the entry point; see
:mod:`usarteam.world.world`. Depth sensing lives in :mod:`usarteam.world.sensors`, the camera
renderer in :mod:`usarteam.world.camera`.
"""

from usarteam.world.config import CameraConfig, DepthSensorConfig, WorldConfig
from usarteam.world.sensors import SENSOR_NAMES, DepthSensors, PaddedHeights
from usarteam.world.types import CameraFrame, DepthScan, Primitive, StepResult
from usarteam.world.world import NoRobotBusyError, RobotBusyError, Tag, World, WorldError

__all__ = [
    "SENSOR_NAMES",
    "CameraConfig",
    "CameraFrame",
    "DepthScan",
    "DepthSensorConfig",
    "DepthSensors",
    "NoRobotBusyError",
    "PaddedHeights",
    "Primitive",
    "RobotBusyError",
    "StepResult",
    "Tag",
    "World",
    "WorldConfig",
    "WorldError",
]
