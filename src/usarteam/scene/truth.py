"""How a mission's map and tags compare with the scene's ground truth.

Used to score missions (experiments) and to reward training (control); controllers never call
it while they act.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from usarteam.scene.cells import CellClass
from usarteam.scene.render import victim_cells
from usarteam.scene.types import Scene

TAG_RADIUS_CELLS = 1
"""A tag counts for a victim when it lies within this Chebyshev distance of the victim's cell."""


@dataclass(frozen=True)
class TagRecord:
    """One tag placed by a robot (or by the operator through a robot)."""

    robot: int
    row: int
    col: int
    time_s: float


def coverage_pct(scene: Scene, merged: np.ndarray) -> float:
    """Percentage of the scene's accessible cells that the team's merged map has observed."""
    accessible = scene.accessible
    total = int(accessible.sum())
    if total == 0:
        return 100.0
    seen = int(((merged != CellClass.UNKNOWN) & accessible).sum())
    return 100.0 * seen / total


def victim_distance_cells(scene: Scene, row: int, col: int) -> np.ndarray:
    """Chebyshev distance (cells) from ``(row, col)`` to each victim's body (head or feet)."""
    if not scene.victims:
        return np.zeros(0, dtype=np.int64)
    out = np.empty(len(scene.victims), dtype=np.int64)
    for i, v in enumerate(scene.victims):
        cells = np.array(victim_cells(v))
        out[i] = int(np.min(np.max(np.abs(cells - np.array([row, col])), axis=1)))
    return out


def match_tags(
    scene: Scene, tags: Iterable[TagRecord], radius_cells: int = TAG_RADIUS_CELLS
) -> tuple[set[int], int]:
    """Match tags to victims.

    A tag finds the nearest victim whose body (head or feet cell) lies within
    ``radius_cells`` of the tagged cell.

    Returns:
        ``(found, false_tags)``: indices of the victims with at least one tag within
        ``radius_cells``, and the number of tags near no victim. Repeated tags of an already
        found victim are neither new finds nor false tags.
    """
    found: set[int] = set()
    false_tags = 0
    for tag in tags:
        d = victim_distance_cells(scene, tag.row, tag.col)
        near = np.flatnonzero(d <= radius_cells)
        if len(near) == 0:
            false_tags += 1
        else:
            found.add(int(near[np.argmin(d[near])]))
    return found, false_tags


def victims_found_pct(scene: Scene, found: Sequence[int] | set[int]) -> float:
    """Percentage of the scene's victims found (100 when the scene has none)."""
    if not scene.victims:
        return 100.0
    return 100.0 * len(found) / len(scene.victims)
