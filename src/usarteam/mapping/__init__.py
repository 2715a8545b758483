"""Mapping: per-robot and merged occupancy grids, frontiers and distance maps.

``TeamMap`` folds :class:`~usarteam.perception.TerrainObservation` batches into per-robot class
grids and a vote-merged team grid (per sub-scene: its region of the merged grid); ``frontiers``
and ``distance_map`` serve the explorers and planners.
"""

from usarteam.mapping.graph import GridGraph
from usarteam.mapping.grid import (
    NEIGHBOURS_8,
    distance_map,
    frontier_clusters,
    frontiers,
    next_step_towards,
    next_steps_towards,
    traversable_mask,
)
from usarteam.mapping.team_map import Tag, TeamMap, TeamMapConfig

__all__ = [
    "NEIGHBOURS_8",
    "GridGraph",
    "Tag",
    "TeamMap",
    "TeamMapConfig",
    "distance_map",
    "frontier_clusters",
    "frontiers",
    "next_step_towards",
    "next_steps_towards",
    "traversable_mask",
]
