"""Mission metrics: coverage, victims found, false tags, collisions, time, interaction effort."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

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


@dataclass(frozen=True)
class MissionMetrics:
    """The paper's effectiveness and human-performance metrics of one mission."""

    scene: str
    robots: int
    mode: str
    seed: int | None
    coverage_pct: float
    victims_found_pct: float
    victims_total: int
    false_tags: int
    collisions: int
    collisions_environment: int
    collisions_robot: int
    exploration_time_s: float
    operator_control_time_s: float
    interaction_effort: float
    """IE = operator control time / exploration time (paper eq. 13)."""
    primitives: int
    help_requests: dict[str, int] = field(default_factory=dict)
    ended_by: str = ""
    """Why the mission ended: ``"no_frontier"``, ``"controller"``, ``"time_limit"``."""

    def to_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        """One line for the terminal."""
        return (
            f"{self.scene} | {self.robots} robots | {self.mode} "
            f"| coverage {self.coverage_pct:.1f}% "
            f"| victims {self.victims_found_pct:.0f}% of {self.victims_total} | false tags "
            f"{self.false_tags} | collisions {self.collisions} "
            f"| time {self.exploration_time_s:.1f} s "
            f"| IE {self.interaction_effort:.3f} | {self.primitives} primitives"
        )


def victims_found_pct(scene: Scene, found: Sequence[int] | set[int]) -> float:
    """Percentage of the scene's victims found (100 when the scene has none)."""
    if not scene.victims:
        return 100.0
    return 100.0 * len(found) / len(scene.victims)
