"""The operator's command interface: the same commands a human sends from the browser.

A simulated operator, a scripted one and the web console all drive robots only through a
:class:`Console`. One operator controls one robot at a time (paper section 4.4).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from usarteam.control.base import (
    Command,
    HelpRequest,
    Mode,
    SupervisedController,
    TeamController,
    TeamView,
)
from usarteam.scene.cells import CellClass
from usarteam.scene.render import victim_cells
from usarteam.scene.types import Scene
from usarteam.world.types import CameraFrame, Primitive


class ConsoleError(ValueError):
    """A command the console cannot carry out (the message says why)."""


@dataclass
class ControlInterval:
    """One stretch of time during which the operator controlled a robot."""

    robot: int
    start_s: float
    end_s: float | None = None
    request_ids: tuple[int, ...] = ()


@dataclass
class ConsoleLog:
    """What happened at the console, for metrics and the mission timeline."""

    intervals: list[ControlInterval] = field(default_factory=list)
    requests: list[HelpRequest] = field(default_factory=list)
    """Every help request raised, in order (served or not)."""
    verdicts: list[tuple[float, int, tuple[int, int], bool]] = field(default_factory=list)
    """``(time_s, robot, cell, is_victim)`` of every victim confirmation / rejection."""
    commands: int = 0
    """Primitives the operator sent."""
    events: list[tuple[float, str, dict]] = field(default_factory=list)
    """``(time_s, command, arguments)`` of every command the operator gave, in order: the
    same names the browser sends (``take_control``, ``drive``, ``tag``, ``resolve_victim``,
    ``hand_back``, ``end_mission``)."""

    def control_time_s(self, now_s: float) -> float:
        """Total operator control time up to ``now_s`` (open intervals count until now)."""
        return float(
            sum((iv.end_s if iv.end_s is not None else now_s) - iv.start_s for iv in self.intervals)
        )


class Console:
    """Commands an operator can give, and what the operator can see.

    Args:
        controller: The team controller (a :class:`SupervisedController` for semi-autonomous
            missions; any controller for teleoperation, where every robot is MAN).
        view: The live team view the mission loop keeps up to date.
        teleoperation: Every robot is MAN from the start and cannot be handed back.
        truth: The scene, standing in for a person's eyes on the camera view (see
            :meth:`looks_like_victim`); simulated operators only, never the controller.
    """

    def __init__(
        self,
        controller: TeamController,
        view: TeamView,
        *,
        teleoperation: bool = False,
        truth: Scene | None = None,
    ) -> None:
        self._controller = controller
        self._truth = truth
        self._view = view
        self.teleoperation = teleoperation
        n = view.n_robots
        self._queues: list[deque[Command]] = [deque() for _ in range(n)]
        self._man = np.full(n, teleoperation, dtype=bool)
        self._idle = np.ones(n, dtype=bool)
        self.active_robot: int | None = None
        """The robot the operator is controlling now (one at a time)."""
        self.log = ConsoleLog()
        self._seen_requests: set[int] = set()
        self.end_requested = False
        """The operator asked to end the mission (:meth:`end_mission`)."""
        self._listeners: list[Callable[[float, str, dict], None]] = []
        self.clock_sync: Callable[[], None] | None = None
        """Called before every command is applied. A mission paced by the wall clock sets it
        to move its clock to the time reached, so that a command is stamped with the time it
        was given (see :meth:`Mission.advance_to`)."""

    # ------------------------------------------------------------------ what the operator sees

    @property
    def time_s(self) -> float:
        return self._view.time_s

    @property
    def view(self) -> TeamView:
        return self._view

    @property
    def n_robots(self) -> int:
        return self._view.n_robots

    def modes(self) -> list[Mode]:
        """MAN or AUTO per robot (the team view)."""
        return [Mode.MAN if m else Mode.AUTO for m in self._man]

    def requests(self) -> list[HelpRequest]:
        """Open help requests, oldest first (none for a controller that cannot ask)."""
        if isinstance(self._controller, SupervisedController):
            return self._controller.pending_requests()
        return []

    def robot_idle(self, robot: int) -> bool:
        """Whether the robot has finished its primitive and has none queued."""
        self._check(robot)
        return bool(self._idle[robot]) and not self._queues[robot]

    def queued(self, robot: int) -> int:
        """How many of the operator's primitives wait in the robot's queue (not yet started):
        a console that repeats a held input sends the next one only when this is 0."""
        self._check(robot)
        return len(self._queues[robot])

    def camera(self, robot: int) -> CameraFrame:
        """The robot's camera frame (the operator's camera view)."""
        self._check(robot)
        return self._view.camera(robot)

    def map_view(self) -> np.ndarray:
        """The map the operator is shown: ``uint8 [rows, cols]`` of :class:`CellClass`.

        Semi-autonomous: the team's merged occupancy grid (terrain classes), with tagged
        cells as ``VICTIM``. Teleoperation: terrain classification is not available (paper
        section 4.2), so only the visited cells (``OPEN``) and the tagged victims (``VICTIM``)
        are shown; everything else is ``UNKNOWN``.
        """
        tm = self._view.team_map
        if self.teleoperation:
            grid = np.where(tm.visited_any, CellClass.OPEN, CellClass.UNKNOWN).astype(np.uint8)
        else:
            grid = np.array(tm.merged, dtype=np.uint8, copy=True)
        tagged = tm.tagged
        if tagged.any():
            grid[tagged] = CellClass.VICTIM
        return grid

    def add_listener(self, listener: Callable[[float, str, dict], None]) -> None:
        """Call ``listener(time_s, command, arguments)`` after every command the operator
        gives (study logs, live views)."""
        self._listeners.append(listener)

    def looks_like_victim(self, cell: tuple[int, int], radius_cells: int = 1) -> bool:
        """What a person recognises on the camera view: is there a victim at ``cell``?

        A simulated operator's stand-in for human perception (a person tells a victim from
        wood or cardboard on the video); it reads the scene's ground truth, so controllers
        must never call it.

        Raises:
            ConsoleError: The console was built without the scene.
        """
        if self._truth is None:
            raise ConsoleError("this console has no scene: human perception is not simulated")
        r, c = int(cell[0]), int(cell[1])
        return any(
            max(abs(vr - r), abs(vc - c)) <= radius_cells
            for v in self._truth.victims
            for vr, vc in victim_cells(v)
        )

    # ------------------------------------------------------------------ commands

    def take_control(self, robot: int) -> None:
        """Take a robot over (MAN). The operator controls one robot at a time.

        Raises:
            ConsoleError: Another robot is still under control, or bad robot id.
        """
        self._sync()
        self._check(robot)
        if self.active_robot is not None and self.active_robot != robot:
            if not self.teleoperation:
                raise ConsoleError(
                    f"cannot take robot {robot}: the operator still controls robot "
                    f"{self.active_robot}; hand it back first"
                )
            self._close_interval()
        if self.active_robot == robot:
            return
        pending = tuple(r.id for r in self.requests() if r.robot == robot)
        self.active_robot = robot
        self.log.intervals.append(ControlInterval(robot, self.time_s, request_ids=pending))
        if not self.teleoperation:
            self._man[robot] = True
            if isinstance(self._controller, SupervisedController):
                self._controller.take_control(robot, self._view)
        self._record("take_control", robot=int(robot))

    def drive(self, robot: int, primitive: Primitive | int) -> None:
        """Queue a primitive for the robot under control."""
        self._sync()
        self._check(robot)
        self._require_control(robot)
        try:
            prim = Primitive(int(primitive))
        except ValueError:
            raise ConsoleError(
                f"unknown primitive {primitive!r}; expected one of {[p.name for p in Primitive]}"
            ) from None
        self._queues[robot].append(Command(prim))
        self.log.commands += 1
        self._record("drive", robot=int(robot), primitive=prim.name)

    def tag(self, robot: int, cell: tuple[int, int] | None = None) -> None:
        """Tag a victim at ``cell`` (default: the cell in front of the robot)."""
        self._sync()
        self._check(robot)
        self._require_control(robot)
        target = None if cell is None else (int(cell[0]), int(cell[1]))
        self._queues[robot].append(Command(Primitive.TAG, target))
        self.log.commands += 1
        self._record("tag", robot=int(robot), cell=None if target is None else list(target))

    def resolve_victim(self, robot: int, cell: tuple[int, int], is_victim: bool) -> None:
        """Confirm or reject a victim candidate the robot reported."""
        self._sync()
        self._check(robot)
        self.log.verdicts.append((self.time_s, robot, tuple(cell), bool(is_victim)))
        if isinstance(self._controller, SupervisedController):
            self._controller.resolve_victim(robot, (int(cell[0]), int(cell[1])), bool(is_victim))
        self._record(
            "resolve_victim",
            robot=int(robot),
            cell=[int(cell[0]), int(cell[1])],
            is_victim=bool(is_victim),
        )

    def hand_back(self, robot: int) -> None:
        """Give the robot back to the controller (AUTO) with one command."""
        self._sync()
        self._check(robot)
        if self.teleoperation:
            raise ConsoleError("teleoperation mode: there is no controller to hand robots to")
        if not self._man[robot]:
            raise ConsoleError(f"robot {robot} is already AUTO")
        self._queues[robot].clear()
        self._man[robot] = False
        if self.active_robot == robot:
            self._close_interval()
        if isinstance(self._controller, SupervisedController):
            self._controller.hand_back(robot, self._view)
        self._record("hand_back", robot=int(robot))

    def end_mission(self) -> None:
        """End the mission (the operator judges it done): the mission loop stops before its
        next event, with ``ended_by="operator"``."""
        self._sync()
        if not self.end_requested:
            self.end_requested = True
            self._record("end_mission")

    # ------------------------------------------------------------------ for the mission loop

    def is_manual(self, robot: int) -> bool:
        return bool(self._man[robot])

    def pop_command(self, robot: int) -> Command | None:
        """Next queued operator primitive of a MAN robot, if any."""
        q = self._queues[robot]
        return q.popleft() if q else None

    def set_idle(self, robot: int, idle: bool) -> None:
        self._idle[robot] = idle

    def note_requests(self) -> list[HelpRequest]:
        """Record newly raised requests in the log; return them."""
        new = [r for r in self.requests() if r.id not in self._seen_requests]
        for r in new:
            self._seen_requests.add(r.id)
            self.log.requests.append(r)
        return new

    def finish(self) -> None:
        """Close the open control interval at the end of the mission."""
        if self.active_robot is not None:
            self._close_interval()

    def _sync(self) -> None:
        if self.clock_sync is not None:
            self.clock_sync()

    def _record(self, command: str, **arguments: object) -> None:
        self.log.events.append((self.time_s, command, arguments))
        for listener in self._listeners:
            listener(self.time_s, command, arguments)

    def _close_interval(self) -> None:
        if self.log.intervals and self.log.intervals[-1].end_s is None:
            self.log.intervals[-1].end_s = self.time_s
        self.active_robot = None

    def _check(self, robot: int) -> None:
        if (
            isinstance(robot, bool)
            or not isinstance(robot, int | np.integer)
            or not (0 <= int(robot) < self.n_robots)
        ):
            raise ConsoleError(f"no robot {robot!r}: this team has robots 0..{self.n_robots - 1}")

    def _require_control(self, robot: int) -> None:
        if not self._man[robot]:
            raise ConsoleError(f"robot {robot} is AUTO: take control of it first")
        if not self.teleoperation and self.active_robot != robot:
            raise ConsoleError(
                f"robot {robot} is MAN but the operator controls robot {self.active_robot}"
            )
