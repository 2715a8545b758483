"""Mission metrics: coverage, victims found, false tags, collisions, time, interaction effort."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from usarteam.scene.truth import (
    TAG_RADIUS_CELLS,
    TagRecord,
    coverage_pct,
    match_tags,
    victim_distance_cells,
    victims_found_pct,
)

__all__ = [
    "TAG_RADIUS_CELLS",
    "MissionMetrics",
    "TagRecord",
    "coverage_pct",
    "match_tags",
    "victim_distance_cells",
    "victims_found_pct",
]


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
