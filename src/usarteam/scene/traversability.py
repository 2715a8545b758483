"""Traversability of a cell from its surface: the rule shared by ground truth and perception.

Ground truth (:func:`ground_truth_terrain`) fits a plane to the true heightmap samples of each
0.5 m cell; perception fits the same plane to noisy depth points. Both then call
:func:`classify_surface` with the same thresholds, so that terrain agreement measures sensing
and not two different rules.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usarteam.scene.cells import CellClass


@dataclass(frozen=True)
class TerrainThresholds:
    """Thresholds of the open / climbable / non-climbable rule (a P3AT-like robot)."""

    open_slope_deg: float = 8.0
    """Steepest plane that still counts as open floor."""
    open_step_m: float = 0.04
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
    slope_deg, step_m, height_m = np.broadcast_arrays(slope_deg, step_m, height_m)
    out = np.full(slope_deg.shape, CellClass.CLIMBABLE, dtype=np.uint8)
    is_open = (slope_deg <= t.open_slope_deg) & (step_m <= t.open_step_m) & (
        height_m <= t.open_step_m
    )
    non_climb = (slope_deg > t.climb_slope_deg) | (step_m > t.climb_step_m) | (
        height_m > t.climb_height_m
    )
    out[is_open] = CellClass.OPEN
    out[non_climb] = CellClass.NON_CLIMBABLE
    return out
