"""A scripted operator: serves help requests first come, first served, with human timings.

It is the simplest operator that behaves like a person at the console: it notices a request
after a reaction time, switches to the robot, and then

* for a victim it is unsure of (High-level HC), looks at the camera view, confirms or rejects
  the candidate (tagging it when it is a victim) and hands the robot back;
* for a stuck robot (Low-level HC), drives it a few cells towards unexplored space along the
  map, one primitive at a time, and hands it back.

Timings default to values in the range reported for single-robot teleoperation and
supervisory control (reaction to an alert 1-3 s; Olsen & Goodrich 2003 interaction times of
a few seconds per intervention). :meth:`ScriptedOperator.from_profile` makes the same operator
a simulated participant of :mod:`usarteam.operators.population`: every delay is then drawn per
event around that person's medians, victim verdicts follow their hit and false-alarm rates,
and their driving commands slip now and then (see ``docs/operators.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usarteam.control.base import HelpReason, HelpRequest
from usarteam.control.console import Console
from usarteam.control.frontier import direction_to, primitive_towards
from usarteam.mapping.grid import next_steps_towards
from usarteam.operators.population import OperatorTimings, ParticipantProfile
from usarteam.world.types import Primitive

_MOVES = (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT, Primitive.FORWARD, Primitive.BACKWARD)


@dataclass(frozen=True)
class ScriptedOperatorConfig:
    """Timings and habits of the scripted operator."""

    reaction_time_s: float = 2.0
    """From a new alert (while idle) to taking control of the robot."""
    switch_time_s: float = 1.0
    """From taking control to the first command (finding the robot's camera and map view)."""
    inspect_time_s: float = 3.0
    """Looking at the camera view before judging a victim candidate."""
    command_time_s: float = 0.6
    """Deciding and sending each primitive while driving."""
    drive_cells: int = 4
    """Cells to drive a stuck robot towards unexplored space before handing it back."""
    max_drive_primitives: int = 16
    """Give up driving (and hand back) after this many primitives."""


class ScriptedOperator:
    """Serves requests in order; see the module docstring.

    Args:
        config: Timings and habits.
        timings: A participant's values (:meth:`from_profile`): when given, they replace the
            config's fixed reaction, switching, inspection and command times by per-event
            draws, and add recognition errors and driving slips.
    """

    def __init__(
        self,
        config: ScriptedOperatorConfig = ScriptedOperatorConfig(),
        timings: OperatorTimings | None = None,
    ) -> None:
        self.config = config
        self.timings = timings
        self._rng: np.random.Generator | None = None
        self._last_prim: Primitive | None = None
        self._next_s = float("inf")
        self._request: HelpRequest | None = None
        self._stage = "idle"
        self._moves = 0
        self._sent = 0
        self._start_cell: tuple[int, int] | None = None
        self.served: list[int] = []
        """Ids of the requests served, in order."""
        self.slips = 0
        """Driving commands that were a wrong primitive (participants only)."""

    @classmethod
    def from_profile(
        cls, profile: ParticipantProfile, config: ScriptedOperatorConfig = ScriptedOperatorConfig()
    ) -> ScriptedOperator:
        """The scripted operator as simulated participant ``profile`` (at its trial).

        Per event: reaction to a request ~ the person's reaction time, take-over to first
        command ~ their switching time, judging a victim candidate on the camera frame ~ two
        mental operators (find and judge it, decide), each driving command ~ K, plus M when it
        differs from the previous command. The verdict on a candidate is
        :meth:`Console.looks_like_victim` passed through the person's hit and false-alarm
        rates; a driving command is a random other move or turn with the person's
        driving-error probability.
        """
        return cls(config, timings=profile.timings())

    # ------------------------------------------------------------------ the person's timings

    def _delay(self, kind: str, prim: Primitive | None = None) -> float:
        cfg, t = self.config, self.timings
        if t is None or self._rng is None:
            return {
                "reaction": cfg.reaction_time_s,
                "switch": cfg.switch_time_s,
                "inspect": cfg.inspect_time_s,
                "command": cfg.command_time_s,
            }[kind]
        rng = self._rng
        if kind == "reaction":
            return t.draw(t.reaction_s, rng)
        if kind == "switch":
            return t.draw(t.switch_s, rng)
        if kind == "inspect":
            return t.draw(2.0 * t.mental_s, rng)
        same = prim is not None and prim == self._last_prim
        return t.draw(t.keystroke_s, rng) + (0.0 if same else t.draw(t.mental_s, rng))

    def _judge(self, console: Console, cell: tuple[int, int]) -> bool:
        truth = console.looks_like_victim(cell)
        if self.timings is None or self._rng is None:
            return truth
        p = self.timings.hit_rate if truth else self.timings.false_alarm_rate
        return bool(self._rng.random() < p)

    def _slip(self, prim: Primitive) -> Primitive:
        if self.timings is None or self._rng is None:
            return prim
        if self._rng.random() < self.timings.drive_error_p:
            others = [p for p in _MOVES if p != prim]
            self.slips += 1
            return others[int(self._rng.integers(len(others)))]
        return prim

    def reset(self, console: Console, rng: np.random.Generator) -> None:
        self._rng = rng
        self._last_prim = None
        self.slips = 0
        self._next_s = float("inf")
        self._request = None
        self._stage = "idle"
        self.served = []

    def next_event_s(self) -> float:
        return self._next_s

    def notify(self, console: Console) -> None:
        now = console.time_s
        if self._stage == "idle":
            if self._next_s == float("inf") and console.requests():
                self._next_s = now + self._delay("reaction")
        elif self._stage == "driving" and self._next_s == float("inf"):
            robot = self._request.robot if self._request else -1
            if robot >= 0 and console.robot_idle(robot):
                self._next_s = now + self._delay("command", self._peek(console, robot))
        elif self._stage == "finishing" and self._next_s == float("inf"):
            robot = self._request.robot if self._request else -1
            if robot >= 0 and console.robot_idle(robot):
                self._next_s = now

    def on_event(self, console: Console) -> None:
        cfg = self.config
        now = console.time_s
        self._next_s = float("inf")
        if self._stage == "idle":
            pending = console.requests()
            if not pending:
                return
            self._request = pending[0]
            console.take_control(self._request.robot)
            self.served.append(self._request.id)
            self._stage = "switching"
            self._last_prim = None
            self._next_s = now + self._delay("switch")
            return
        req = self._request
        if req is None:  # pragma: no cover - defensive: stages always carry a request
            self._stage = "idle"
            return
        if self._stage == "switching":
            if req.reason == HelpReason.VICTIM_UNCERTAIN:
                self._stage = "inspecting"
                self._next_s = now + self._delay("inspect")
            else:
                self._stage = "driving"
                self._moves = self._sent = 0
                self._start_cell = (
                    int(console.view.rows[req.robot]),
                    int(console.view.cols[req.robot]),
                )
                self._next_s = now
            return
        if self._stage == "inspecting":
            cell = req.cell if req.cell is not None else self._cell_in_front(console, req.robot)
            is_victim = self._judge(console, cell)
            console.resolve_victim(req.robot, cell, is_victim)
            if is_victim:
                console.tag(req.robot, cell)
                self._stage = "finishing"  # hand back once the TAG is done (see notify)
            else:
                self._hand_back(console)
            return
        if self._stage == "driving":
            if not console.robot_idle(req.robot):
                return  # notify() plans the next command when the primitive is done
            prim = self._drive_primitive(console, req.robot)
            if (
                prim is None
                or self._moves >= cfg.drive_cells
                or self._sent >= (cfg.max_drive_primitives)
            ):
                self._hand_back(console)
                return
            self._last_prim = prim
            console.drive(req.robot, self._slip(prim))
            self._sent += 1
            if prim in (Primitive.FORWARD, Primitive.BACKWARD):
                self._moves += 1
            return
        if self._stage == "finishing" and console.robot_idle(req.robot):
            self._hand_back(console)

    def _hand_back(self, console: Console) -> None:
        if self._request is not None and console.is_manual(self._request.robot):
            console.hand_back(self._request.robot)
        self._request = None
        self._stage = "idle"
        if console.requests():
            self._next_s = console.time_s + self._delay("reaction")

    def _peek(self, console: Console, robot: int) -> Primitive | None:
        # The next command's kind decides whether it needs a new decision (M): only for
        # participants (the fixed-time operator does not look ahead).
        if self.timings is None:
            return None
        return self._drive_primitive(console, robot)

    @staticmethod
    def _cell_in_front(console: Console, robot: int) -> tuple[int, int]:
        from usarteam.scene.cells import HEADING_DELTAS

        h = int(console.view.headings[robot])
        return (
            int(console.view.rows[robot] + HEADING_DELTAS[h][0]),
            int(console.view.cols[robot] + HEADING_DELTAS[h][1]),
        )

    def _drive_primitive(self, console: Console, robot: int) -> Primitive | None:
        """Next primitive towards the nearest unexplored space, as a person reading the map
        would drive: along the shortest known path to a frontier no robot has stood on."""
        view = console.view
        tm = view.team_map
        passable = tm.traversable()
        passable[view.rows, view.cols] = True
        goal = tm.frontiers() & ~tm.visited_any
        if not goal.any():
            return None
        dist = tm.distance_map(goal, passable=passable)
        r, c = int(view.rows[robot]), int(view.cols[robot])
        nr, nc = next_steps_towards(dist, np.array([r]), np.array([c]), passable)
        if (int(nr[0]), int(nc[0])) == (r, c):
            return None
        return primitive_towards(
            int(view.headings[robot]), direction_to(r, c, int(nr[0]), int(nc[0]))
        )
