"""What every team controller implements, and what it is allowed to see.

A controller sees the world only through observations: the robots' INS poses, the team map
built from their depth scans, camera frames it asks for, and the outcome of each primitive.
It never sees the scene's ground truth.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from usarteam.mapping import TeamMap
from usarteam.perception.terrain import TerrainObservation
from usarteam.world.types import CameraFrame, Primitive, StepResult


@dataclass(frozen=True)
class Command:
    """A primitive for one robot, with a target cell for TAG."""

    primitive: Primitive
    target: tuple[int, int] | None = None


@dataclass
class TeamView:
    """The team as a controller may see it (no ground truth)."""

    time_s: float
    rows: np.ndarray
    """``int64 [n]``: each robot's cell row, from its INS pose."""
    cols: np.ndarray
    headings: np.ndarray
    team_map: TeamMap
    camera: Callable[[int], CameraFrame]
    """Renders robot ``i``'s camera frame on request (costly: ask only when useful)."""
    cell_size_m: float = 0.5
    """Side of a map cell (to turn camera points into cells)."""

    @property
    def n_robots(self) -> int:
        return len(self.rows)


class TeamController(ABC):
    """Base class of team controllers (nearest-frontier, MAXQ semi-autonomous, ...).

    The mission loop calls :meth:`reset` once, then repeatedly :meth:`act` for every idle
    robot the controller drives and :meth:`observe` after every clock advance, until
    :meth:`finished` is true.
    """

    name: str = "controller"

    @abstractmethod
    def reset(self, view: TeamView, rng: np.random.Generator) -> None:
        """Start a new mission with the team at its start poses."""

    @abstractmethod
    def act(self, robot: int, view: TeamView) -> Command:
        """Choose the next primitive of an idle robot."""

    def observe(self, result: StepResult, terrain: TerrainObservation, view: TeamView) -> None:
        """Learn from / react to what the last advance produced (default: nothing)."""
        return None

    @abstractmethod
    def finished(self, view: TeamView) -> bool:
        """Whether the mission is over from this controller's point of view."""


class HelpLevel(IntEnum):
    """Which part of the hierarchy the operator takes over (paper: Low / High level HC)."""

    LOW = 0
    """Low-level HC: the operator takes over NG (drives rotate / forward / backward)."""
    HIGH = 1
    """High-level HC: the operator takes over NUR and VI (where to explore, is it a victim)."""


class HelpReason(IntEnum):
    """Why a robot asks for help."""

    STUCK = 0
    """The robot cannot make progress on its own (see the controller's docs for the rule)."""
    VICTIM_UNCERTAIN = 1
    """A victim candidate's confidence is in the uncertain band."""


@dataclass(frozen=True)
class HelpRequest:
    """One request for the operator, queued first come, first served."""

    id: int
    robot: int
    level: HelpLevel
    reason: HelpReason
    time_s: float
    cell: tuple[int, int] | None = None
    """The victim candidate's cell (VICTIM_UNCERTAIN) or the robot's cell (STUCK)."""
    confidence: float | None = None
    """The victim candidate's confidence, for VICTIM_UNCERTAIN."""


class Mode(IntEnum):
    """Who drives a robot: the controller (AUTO) or the operator (MAN)."""

    AUTO = 0
    MAN = 1


class SupervisedController(TeamController):
    """A team controller that a human can supervise: help requests, takeover, hand-back.

    While a robot is MAN the mission loop no longer calls :meth:`act` for it: its primitives
    come from the operator; :meth:`observe` still sees their outcomes (and learns from them).
    """

    operator_present: bool = False
    """Whether anybody serves the requests (the mission loop sets it before ``reset``): only
    then may a controller keep an unserved request queued for later."""

    @abstractmethod
    def pending_requests(self) -> list[HelpRequest]:
        """Open help requests, oldest first."""

    @abstractmethod
    def mode(self, robot: int) -> Mode:
        """AUTO or MAN."""

    @abstractmethod
    def take_control(self, robot: int, view: TeamView) -> None:
        """The operator takes the robot over (its open requests are being served)."""

    @abstractmethod
    def resolve_victim(self, robot: int, cell: tuple[int, int], is_victim: bool) -> None:
        """The operator's verdict on a victim candidate at ``cell``."""

    @abstractmethod
    def hand_back(self, robot: int, view: TeamView) -> None:
        """The operator hands the robot back to the controller (one command)."""
