"""Perception: terrain classification from depth points, victim detection from camera frames.

``classify_terrain`` fits a least-squares plane to the depth points of each cell (paper section
4.2) and classifies it with the rule shared with the ground truth; ``detect_victims`` finds
skin-coloured blobs in a camera frame (paper section 4.1) and locates them in the map.
"""

from usarteam.perception.terrain import (
    DEFAULT_PLANE_FIT,
    CellPlanes,
    PlaneFitConfig,
    TerrainClassifier,
    TerrainObservation,
    classify_terrain,
    fit_cell_planes,
)
from usarteam.perception.victims import (
    DEFAULT_VICTIM_DETECTOR,
    VictimCandidate,
    VictimDetectorConfig,
    detect_victims,
)

__all__ = [
    "DEFAULT_PLANE_FIT",
    "DEFAULT_VICTIM_DETECTOR",
    "CellPlanes",
    "PlaneFitConfig",
    "TerrainClassifier",
    "TerrainObservation",
    "VictimCandidate",
    "VictimDetectorConfig",
    "classify_terrain",
    "detect_victims",
    "fit_cell_planes",
]
