"""Mission metrics: coverage, victims found, false tags, collisions, time, interaction effort,
and the help-request queue."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Protocol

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
    "HelpQueue",
    "MissionMetrics",
    "TagRecord",
    "coverage_pct",
    "help_queue",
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
    help_served: int = 0
    """Help requests the operator took control for (see :func:`help_queue`)."""
    help_unserved: int = 0
    """Help requests never served: withdrawn by the controller (e.g. the victim was tagged by
    another robot) or still open when the mission ended."""
    help_wait_mean_s: float = 0.0
    """Mean time from a served request to the operator taking control of its robot."""
    help_wait_max_s: float = 0.0
    """Longest such wait."""
    help_queue_mean: float = 0.0
    """Time-averaged number of served requests waiting (sum of waits / exploration time)."""
    help_queue_max: int = 0
    """Most served requests waiting at one time."""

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


class _Interval(Protocol):
    start_s: float
    request_ids: tuple[int, ...]


class _Request(Protocol):
    id: int
    time_s: float


@dataclass(frozen=True)
class HelpQueue:
    """The help-request queue of one mission, from the console log (:func:`help_queue`)."""

    served: int
    """Requests served (the operator took control of their robot)."""
    unserved: int
    """Requests raised and never served."""
    wait_mean_s: float
    """Mean wait of the served requests (raised -> taken), seconds."""
    wait_max_s: float
    """Longest wait, seconds."""
    queue_mean: float
    """Time-averaged number of served requests waiting over the mission (Little's law: the
    sum of the waits divided by the mission time)."""
    queue_max: int
    """Most served requests waiting at once."""


def help_queue(
    requests: Sequence[_Request], intervals: Sequence[_Interval], end_s: float
) -> HelpQueue:
    """Queue length and waiting time of the help requests, from the console log.

    A request is served when the operator takes control of its robot: the first control
    interval whose ``request_ids`` names it (``ConsoleLog.intervals``). Its wait runs from the
    request's ``time_s`` to that interval's ``start_s``. Requests never served (withdrawn by
    the controller, or open at the end) are counted apart: the log does not say when a
    withdrawn request left the queue, so they are not in the waits nor in the queue length.

    Args:
        requests: ``ConsoleLog.requests`` (every request raised, in order).
        intervals: ``ConsoleLog.intervals``.
        end_s: Mission end time (the queue length's time base).
    """
    taken: dict[int, float] = {}
    for iv in intervals:
        for rid in iv.request_ids:
            taken.setdefault(int(rid), float(iv.start_s))
    waits: list[tuple[float, float]] = []
    unserved = 0
    for req in requests:
        t = taken.get(int(req.id))
        if t is None:
            unserved += 1
        else:
            waits.append((float(req.time_s), max(t, float(req.time_s))))
    if not waits:
        return HelpQueue(0, unserved, 0.0, 0.0, 0.0, 0)
    spans = [b - a for a, b in waits]
    # Most waiting at once: sweep the (raised, taken) spans, takes before raises at one instant.
    events = sorted([(a, 1) for a, b in waits if b > a] + [(b, -1) for a, b in waits if b > a])
    depth = peak = 0
    for _, step in events:
        depth += step
        peak = max(peak, depth)
    return HelpQueue(
        served=len(waits),
        unserved=unserved,
        wait_mean_s=round(sum(spans) / len(spans), 3),
        wait_max_s=round(max(spans), 3),
        queue_mean=round(sum(spans) / end_s, 5) if end_s > 0 else 0.0,
        queue_max=int(peak),
    )
