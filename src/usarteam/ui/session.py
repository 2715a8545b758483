"""One mission at the operator console: paced by the wall clock, commanded by a person.

:class:`MissionSession` wraps a steppable :class:`~usarteam.control.mission.Mission`: it
advances it to the simulated time the wall clock has reached (times a speed factor), pauses and
resumes it, carries out the console commands the browser sends, and turns what the operator may
see into plain, JSON-ready data (the state, the map, the trails, camera frames). It knows
nothing of HTTP or websockets (:mod:`usarteam.ui.server` does), so a study runner or a test can
drive it directly.

Thread safety: every public method takes :attr:`MissionSession.lock`; the server's simulation
thread and the websocket handlers share one session.
"""

from __future__ import annotations

import io
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from usarteam.control.base import HelpReason, HelpRequest, SupervisedController
from usarteam.control.console import Console, ConsoleError
from usarteam.control.frontier import NearestFrontierExplorer
from usarteam.control.mission import Mission, MissionConfig, MissionOutcome
from usarteam.experiments.metrics import MissionMetrics, coverage_pct
from usarteam.experiments.trial import compute_metrics
from usarteam.scene import ScenarioError, resolve_scene
from usarteam.scene.cells import HEADING_DELTAS
from usarteam.scene.types import Scene
from usarteam.world.types import Primitive

UI_MODES = ("semi", "teleop")
"""Console modes: ``semi`` (the MAXQ controller drives, the operator serves help requests) and
``teleop`` (every robot MAN, the operator drives one at a time)."""

DRIVE_ACTIONS: dict[str, Primitive] = {
    "forward": Primitive.FORWARD,
    "backward": Primitive.BACKWARD,
    "rotate_left": Primitive.ROTATE_LEFT,
    "rotate_right": Primitive.ROTATE_RIGHT,
}
"""The motions a person drives a robot with (paper section 4.4)."""

STUDY_SCENES = {5: "study-5", 10: "study-10", 15: "study-15", 20: "study-20"}


class SessionError(ValueError):
    """A request the session cannot carry out now (the message says why)."""


@dataclass(frozen=True)
class MissionSpec:
    """What mission to run at the console."""

    scenario: str = "auto"
    """Built-in scene name or scenario YAML file (given on the command line, never by the
    browser); ``"auto"``: the paper's study scene for the team size (``study-5`` .. ``study-20``,
    the smallest one with enough start poses)."""
    robots: int = 5
    """Team size."""
    mode: Literal["semi", "teleop"] = "semi"
    """``semi`` or ``teleop`` (see :data:`UI_MODES`)."""
    seed: int = 0
    """The mission's one seed (sensor noise, controller exploration)."""
    scene_seed: int | None = None
    """Layout seed of a built-in scene (``None``: the scene's default)."""
    max_time_s: float = 7200.0
    """Simulated time after which the mission ends (``ended_by="time_limit"``)."""
    label: str = ""
    """Free text shown above the console (a study runner names the trial here)."""

    def __post_init__(self) -> None:
        if self.mode not in UI_MODES:
            raise ValueError(f"mode {self.mode!r}: expected one of {', '.join(UI_MODES)}")
        if isinstance(self.robots, bool) or not isinstance(self.robots, int) or self.robots < 1:
            raise ValueError(f"robots {self.robots!r}: expected a positive integer")
        if not (math.isfinite(self.max_time_s) and self.max_time_s > 0):
            raise ValueError(f"max_time_s {self.max_time_s!r}: expected a positive number")

    def scene_name(self) -> str:
        """The scenario this spec resolves to (``"auto"`` replaced by a study scene)."""
        if self.scenario != "auto":
            return self.scenario
        for n, name in sorted(STUDY_SCENES.items()):
            if self.robots <= n:
                return name
        return STUDY_SCENES[20]


def load_spec_scene(spec: MissionSpec) -> Scene:
    """The scene of ``spec``, checked to have a start pose for every robot.

    Raises:
        ScenarioError: Unknown scene, bad scenario file, or too few start poses.
    """
    scene = resolve_scene(spec.scene_name(), seed=spec.scene_seed)
    if spec.robots > len(scene.starts):
        raise ScenarioError(
            f"--robots {spec.robots}: scene {scene.name!r} has only {len(scene.starts)} start poses"
        )
    return scene


class HumanOperator:
    """A person at the console, as the mission loop sees one: no events of its own (the
    commands come straight through the :class:`Console`), but somebody serves the requests."""

    def reset(self, console: Console, rng: np.random.Generator) -> None:
        return None

    def next_event_s(self) -> float:
        return float("inf")

    def on_event(self, console: Console) -> None:
        return None

    def notify(self, console: Console) -> None:
        return None


class WallPacer:
    """Maps wall-clock time to the simulated time the mission should have reached.

    ``target = anchor_sim + (wall - anchor_wall) * speed`` while running; frozen while paused.
    When the simulation cannot keep up (the mission is more than ``max_lag_s`` behind) the
    anchor moves to where the mission is: it then runs as fast as the machine allows and the
    clock shows the effective speed, instead of running the backlog later in one burst.

    Args:
        speed: Simulated seconds per wall-clock second.
        clock: The wall clock (``time.monotonic``; tests pass a fake one).
        max_lag_s: Simulated seconds the mission may fall behind before re-anchoring.
    """

    def __init__(
        self,
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        max_lag_s: float = 1.0,
    ) -> None:
        self._clock = clock
        self.speed = check_speed(speed)
        self.paused = True
        self.max_lag_s = max_lag_s
        self._anchor_wall = clock()
        self._anchor_sim = 0.0

    def target_s(self) -> float:
        if self.paused:
            return self._anchor_sim
        return self._anchor_sim + (self._clock() - self._anchor_wall) * self.speed

    def pause(self, sim_now_s: float) -> None:
        self._anchor_sim = max(sim_now_s, 0.0)
        self._anchor_wall = self._clock()
        self.paused = True

    def resume(self, sim_now_s: float) -> None:
        self._anchor_sim = sim_now_s
        self._anchor_wall = self._clock()
        self.paused = False

    def set_speed(self, speed: float, sim_now_s: float) -> None:
        speed = check_speed(speed)
        self._anchor_sim = sim_now_s
        self._anchor_wall = self._clock()
        self.speed = speed

    def catch_up(self, sim_now_s: float) -> bool:
        """Re-anchor if the mission lags more than ``max_lag_s``; whether it did."""
        if not self.paused and self.target_s() - sim_now_s > self.max_lag_s:
            self._anchor_sim = sim_now_s
            self._anchor_wall = self._clock()
            return True
        return False


MIN_SPEED, MAX_SPEED = 0.1, 50.0


def check_speed(speed: float) -> float:
    """A valid speed factor.

    Raises:
        ValueError: Not a number in [0.1, 50].
    """
    if isinstance(speed, bool) or not isinstance(speed, int | float):
        raise ValueError(f"speed {speed!r}: expected a number")
    speed = float(speed)
    if not (math.isfinite(speed) and MIN_SPEED <= speed <= MAX_SPEED):
        raise ValueError(f"speed {speed!r}: expected a number from {MIN_SPEED} to {MAX_SPEED}")
    return speed


def _request_dict(req: HelpRequest, now_s: float) -> dict[str, Any]:
    return {
        "id": int(req.id),
        "robot": int(req.robot),
        "reason": req.reason.name.lower(),
        "level": req.level.name.lower(),
        "time_s": round(float(req.time_s), 2),
        "age_s": round(max(0.0, now_s - float(req.time_s)), 1),
        "cell": None if req.cell is None else [int(req.cell[0]), int(req.cell[1])],
        "confidence": None if req.confidence is None else round(float(req.confidence), 3),
    }


class MissionSession:
    """One mission run by a person at the console (see the module docstring).

    Args:
        spec: What to run.
        scene: The spec's scene (:func:`load_spec_scene`).
        speed: Simulated seconds per wall-clock second.
        mission_id: Distinguishes the missions of one server (a study runs several).
        clock: The wall clock (tests pass a fake one).
        controller: Override the mode's controller (tests); default: the shipped MAXQ model
            (semi) or none in effect (teleop: every robot is MAN).
    """

    def __init__(
        self,
        spec: MissionSpec,
        scene: Scene,
        *,
        speed: float = 1.0,
        mission_id: int = 1,
        clock: Callable[[], float] = time.monotonic,
        controller: Any = None,
    ) -> None:
        self.spec = spec
        self.scene = scene
        self.mission_id = mission_id
        self.lock = threading.RLock()
        teleop = spec.mode == "teleop"
        if controller is None:
            if teleop:
                controller = NearestFrontierExplorer()  # never asked: every robot is MAN
            else:
                from usarteam.control.semi import SemiAutonomousController

                controller = SemiAutonomousController()
        self.mission = Mission(
            scene,
            spec.robots,
            controller,
            seed=np.random.default_rng(spec.seed),
            operator=HumanOperator(),
            config=MissionConfig(teleoperation=teleop, max_time_s=spec.max_time_s),
        )
        self.console = self.mission.console
        self.pacer = WallPacer(speed, clock)
        self.started = False
        """Whether the operator has started the mission (it waits, paused, until then)."""
        self._wall = clock
        self._metrics: MissionMetrics | None = None
        self._outcome: MissionOutcome | None = None
        n = spec.robots
        world = self.mission.world
        self._last_pose = np.stack([world.rows, world.cols, world.headings]).copy()
        self._active_s = np.zeros(n)
        self._map = self.console.map_view()
        self._map_key = (self.mission.team_map.version, len(world.tags))
        self.map_version = 1
        self._speed_probe = (clock(), 0.0)
        self.effective_speed = 0.0
        self.lagging = False

    # ------------------------------------------------------------------ running

    @property
    def done(self) -> bool:
        return self.mission.done

    def tick(self, budget_s: float = 0.03) -> int:
        """Run the mission up to the time the wall clock has reached, for at most
        ``budget_s`` of computing (the rest waits for the next tick).

        Returns:
            Events processed.
        """
        with self.lock:
            m = self.mission
            if m.done or self.pacer.paused:
                self._probe_speed()
                return 0
            target = self.pacer.target_s()
            deadline = time.perf_counter() + budget_s
            events = 0
            finished = True
            while m.step(until_s=target):
                events += 1
                if time.perf_counter() > deadline:
                    finished = False
                    break
            if finished and not m.done and target >= m.now_s:
                events += m.advance_to(target)
            self.lagging = self.pacer.catch_up(m.now_s)
            self._probe_speed()
            return events

    def _probe_speed(self) -> None:
        wall, sim = self._wall(), self.mission.now_s
        w0, s0 = self._speed_probe
        if wall - w0 >= 1.0:
            self.effective_speed = (sim - s0) / (wall - w0)
            self._speed_probe = (wall, sim)

    def pause(self) -> None:
        with self.lock:
            self._require_running()
            self.pacer.pause(self.mission.now_s)

    def resume(self) -> None:
        """Start or resume the mission."""
        with self.lock:
            self._require_running()
            self.started = True
            self.pacer.resume(self.mission.now_s)

    def set_speed(self, speed: float) -> None:
        with self.lock:
            self.pacer.set_speed(speed, self.mission.now_s)

    def end(self) -> None:
        """End the mission now (server shutdown, a study runner moving on)."""
        with self.lock:
            self.mission.end()

    def result(self) -> tuple[MissionOutcome, MissionMetrics]:
        """The finished mission's outcome and metrics (computed once).

        Raises:
            RuntimeError: The mission is still running.
        """
        with self.lock:
            if self._metrics is None:
                self._outcome = self.mission.outcome()
                self._metrics = compute_metrics(self._outcome, self.spec.mode, self.spec.seed)
            assert self._outcome is not None
            return self._outcome, self._metrics

    # ------------------------------------------------------------------ commands

    def _require_running(self) -> None:
        if self.mission.done:
            raise SessionError(f"the mission has ended ({self.mission.ended_by})")

    def _robot(self, robot: int) -> int:
        if not 0 <= robot < self.spec.robots:
            raise SessionError(f"no robot {robot}: this team has robots 0..{self.spec.robots - 1}")
        return robot

    def _cell(self, cell: tuple[int, int] | list[int] | None, what: str) -> tuple[int, int] | None:
        if cell is None:
            return None
        r, c = int(cell[0]), int(cell[1])
        rows, cols = self.scene.shape
        if not (0 <= r < rows and 0 <= c < cols):
            raise SessionError(f"{what} cell ({r}, {c}) is outside the {rows}x{cols} map")
        return r, c

    def serving(self) -> list[HelpRequest]:
        """The help requests the operator took the active robot over for and has not settled
        yet (a victim candidate is settled by a verdict on its cell)."""
        with self.lock:
            console = self.console
            if console.active_robot is None or not console.log.intervals:
                return []
            iv = console.log.intervals[-1]
            if iv.end_s is not None:
                return []
            ids = set(iv.request_ids)
            verdicts = [
                cell
                for t, robot, cell, _ in console.log.verdicts
                if robot == iv.robot and t >= iv.start_s
            ]

            def settled(r: HelpRequest) -> bool:
                return r.cell is not None and any(
                    max(abs(r.cell[0] - c[0]), abs(r.cell[1] - c[1])) <= 1 for c in verdicts
                )

            return [
                r
                for r in console.log.requests
                if r.id in ids and not (r.reason == HelpReason.VICTIM_UNCERTAIN and settled(r))
            ]

    def command(self, name: str, **args: Any) -> dict[str, Any]:
        """Carry out one console command (the names and arguments the browser sends).

        ``take_control(robot)``, ``drive(robot, action)`` (``action`` one of
        :data:`DRIVE_ACTIONS`), ``tag(robot, cell=None)``, ``resolve_victim(robot, is_victim,
        cell=None)`` (default cell: the victim candidate of the request being served),
        ``hand_back(robot)``, ``end_mission()``.

        Returns:
            What the reply should carry (for example the cell a verdict was about).

        Raises:
            SessionError, ConsoleError: The command cannot be carried out now; nothing changed.
        """
        with self.lock:
            self._require_running()
            console = self.console
            if name == "end_mission":
                console.end_mission()
                return {}
            robot = self._robot(int(args["robot"]))
            if name == "take_control":
                console.take_control(robot)
            elif name == "drive":
                console.drive(robot, DRIVE_ACTIONS[args["action"]])
            elif name == "tag":
                cell = self._cell(args.get("cell"), "tag")
                console.tag(robot, cell)
                return {"cell": None if cell is None else list(cell)}
            elif name == "resolve_victim":
                cell = self._cell(args.get("cell"), "victim")
                if cell is None:
                    cands = [
                        r
                        for r in self.serving()
                        if r.robot == robot
                        and r.cell is not None
                        and r.reason == HelpReason.VICTIM_UNCERTAIN
                    ]
                    if not cands:
                        raise SessionError(
                            f"robot {robot} reported no victim candidate: give the cell, or tag "
                            "the victim instead"
                        )
                    cell = (int(cands[-1].cell[0]), int(cands[-1].cell[1]))
                console.resolve_victim(robot, cell, bool(args["is_victim"]))
                return {"cell": list(cell)}
            elif name == "hand_back":
                console.hand_back(robot)
            else:  # the server only passes known names
                raise SessionError(f"unknown command {name!r}")
            return {}

    # ------------------------------------------------------------------ what the operator sees

    def _subtask(self, robot: int) -> str:
        console = self.console
        if console.is_manual(robot):
            if console.active_robot == robot:
                return "operator driving"
            return "waiting for the operator" if self.spec.mode == "teleop" else "MAN (operator)"
        ctrl = self.mission.controller
        agents = getattr(ctrl, "agents", None)
        if agents is not None and robot < len(agents):
            memory = getattr(ctrl, "memory", None)
            if memory is not None and getattr(memory[robot], "done", False):
                return "done: nothing left to search"
            stack = [s for s in agents[robot].stack if s != "Root"]
            return " > ".join(stack) if stack else "deciding"
        return ctrl.name

    def metrics_now(self) -> dict[str, Any]:
        """Live metrics: coverage of the accessible cells, victims tagged, collisions, IE."""
        with self.lock:
            m = self.mission
            world = m.world
            now = m.now_s
            control_s = self.console.log.control_time_s(now)
            return {
                "coverage_pct": round(coverage_pct(self.scene, m.team_map.merged), 1),
                "victims_tagged": len(world.tags),
                "collisions": int(world.collisions.sum()),
                "operator_control_time_s": round(control_s, 1),
                "interaction_effort": round(control_s / now, 3) if now > 0 else 0.0,
                "help_requests": len(self.console.log.requests),
            }

    def mission_info(self) -> dict[str, Any]:
        """What does not change during the mission: the scene's frame and the team."""
        scene = self.scene
        return {
            "type": "mission",
            "mission": self.mission_id,
            "label": self.spec.label,
            "scenario": scene.name,
            "mode": self.spec.mode,
            "robots": self.spec.robots,
            "seed": self.spec.seed,
            "rows": int(scene.shape[0]),
            "cols": int(scene.shape[1]),
            "cell_size_m": float(scene.cell_size_m),
            "subscenes": [
                {"index": s.index, "row0": s.row0, "col0": s.col0, "row1": s.row1, "col1": s.col1}
                for s in scene.subscenes
            ],
            "max_time_s": self.spec.max_time_s,
        }

    def map_grid(self) -> tuple[int, np.ndarray]:
        """``(version, grid)`` of the map the operator is shown (:meth:`Console.map_view`);
        the version changes only when the grid does."""
        with self.lock:
            key = (self.mission.team_map.version, len(self.mission.world.tags))
            if key != self._map_key:
                self._map_key = key
                grid = self.console.map_view()
                if not np.array_equal(grid, self._map):
                    self._map = grid
                    self.map_version += 1
            return self.map_version, self._map

    def trails(self) -> list[list[tuple[int, int]]]:
        """Each robot's visited cells in order (lists only grow during a mission)."""
        return self.mission.trails

    def state(self) -> dict[str, Any]:
        """The live state (robots, alerts, clock, metrics), JSON-ready."""
        with self.lock:
            m = self.mission
            world, console = m.world, self.console
            now = m.now_s
            pose = np.stack([world.rows, world.cols, world.headings])
            moved = np.any(pose != self._last_pose, axis=0)
            self._active_s[moved] = world.time_s
            self._last_pose = pose.copy()
            pending = console.requests()
            helping = {r.robot for r in pending}
            served = self.serving()
            robots = []
            for i in range(self.spec.robots):
                robots.append(
                    {
                        "id": i,
                        "row": int(world.rows[i]),
                        "col": int(world.cols[i]),
                        "heading": int(world.headings[i]),
                        "mode": "MAN" if console.is_manual(i) else "AUTO",
                        "subtask": self._subtask(i),
                        "help": i in helping,
                        "idle_s": round(max(0.0, now - float(self._active_s[i])), 1),
                        "queued": console.queued(i),
                        "busy": not bool(console.robot_idle(i)) and console.queued(i) == 0,
                    }
                )
            alerts = sorted(
                (_request_dict(r, now) for r in pending), key=lambda a: a["time_s"], reverse=True
            )
            ended_by = m.ended_by
            out: dict[str, Any] = {
                "type": "state",
                "mission": self.mission_id,
                "clock": {
                    "time_s": round(now, 2),
                    "paused": self.pacer.paused,
                    "started": self.started,
                    "speed": self.pacer.speed,
                    "effective_speed": round(self.effective_speed, 2),
                    "lagging": self.lagging,
                },
                "robots": robots,
                "active_robot": console.active_robot,
                "alerts": alerts,
                "serving": [_request_dict(r, now) for r in served],
                "tags": [[int(t.row), int(t.col), int(t.robot)] for t in world.tags],
                "metrics": self.metrics_now(),
                "supervised": isinstance(m.controller, SupervisedController),
                "done": bool(ended_by),
                "ended_by": ended_by,
                "map_version": self.map_version,
            }
            if ended_by:
                out["result"] = self.result()[1].to_dict()
            return out

    def camera_jpeg(self, robot: int, quality: int = 80) -> tuple[bytes, float]:
        """The robot's camera frame as JPEG bytes, and its simulated time."""
        from PIL import Image

        with self.lock:
            frame = self.console.camera(self._robot(robot))
            rgb = np.ascontiguousarray(frame.rgb)
            t = float(frame.time_s)
        buf = io.BytesIO()
        Image.fromarray(rgb).save(buf, format="JPEG", quality=quality)
        return buf.getvalue(), t

    def front_cell(self, robot: int) -> tuple[int, int]:
        """The cell in front of the robot (where ``tag`` puts a tag by default)."""
        with self.lock:
            w = self.mission.world
            d = HEADING_DELTAS[int(w.headings[robot])]
            return int(w.rows[robot] + d[0]), int(w.cols[robot] + d[1])


def next_spec(spec: MissionSpec) -> MissionSpec:
    """The same mission settings with the next seed (the console's *new mission*)."""
    return replace(spec, seed=spec.seed + 1)


__all__ = [
    "DRIVE_ACTIONS",
    "UI_MODES",
    "ConsoleError",
    "HumanOperator",
    "MissionSession",
    "MissionSpec",
    "SessionError",
    "WallPacer",
    "check_speed",
    "load_spec_scene",
    "next_spec",
]
