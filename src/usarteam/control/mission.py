"""The mission loop: world -> perception -> mapping -> controller (and operator) -> world.

:class:`Mission` is one mission as a steppable object (the operator console paces it by the
wall clock with :meth:`Mission.advance_to`); :func:`run_mission` runs one to its end on the
discrete-event clock. Everything flows through plain calls on plain data, in the order of
``docs/architecture.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from usarteam.control.base import Mode, SupervisedController, TeamController, TeamView
from usarteam.control.console import Console, ConsoleLog
from usarteam.mapping import TeamMap
from usarteam.perception.terrain import TerrainObservation, classify_terrain
from usarteam.scene.types import Scene
from usarteam.world import StepResult, World, WorldConfig
from usarteam.world.types import Primitive

_TAG = int(Primitive.TAG)  # a plain int: comparing an array with an IntEnum member is slower


@runtime_checkable
class Operator(Protocol):
    """An operator (simulated, scripted or a bridge to a human) acting through a Console.

    The mission loop treats the operator as one more source of events on the clock: it asks
    :meth:`next_event_s` and, when that time comes before the next robot completion, moves the
    clock there and calls :meth:`on_event`.
    """

    def reset(self, console: Console, rng: np.random.Generator) -> None:
        """Start of mission."""

    def next_event_s(self) -> float:
        """Time of the operator's next decision (``inf``: nothing planned)."""

    def on_event(self, console: Console) -> None:
        """Act at the planned time through ``console`` (and plan the next event)."""

    def notify(self, console: Console) -> None:
        """Called after every clock advance: see new requests / finished primitives."""


@dataclass(frozen=True)
class MissionConfig:
    """Limits and recording of one mission."""

    max_time_s: float = 7200.0
    """Simulated time after which the mission is cut off (``ended_by="time_limit"``)."""
    max_primitives: int = 2_000_000
    """Completed primitives after which the mission is cut off."""
    record_trails: bool = True
    """Keep each robot's sequence of visited cells (for the map picture)."""
    teleoperation: bool = False
    """Every robot is MAN: the operator drives the whole team."""


@dataclass
class MissionOutcome:
    """Everything a mission produced; metrics are computed from it."""

    scene: Scene
    world: World
    team_map: TeamMap
    controller: TeamController
    console: Console
    ended_by: str
    primitives: int
    trails: list[list[tuple[int, int]]] = field(default_factory=list)
    mode_changes: list[tuple[float, int, Mode]] = field(default_factory=list)
    """``(time_s, robot, new mode)`` whenever a robot switched between AUTO and MAN."""

    @property
    def time_s(self) -> float:
        return self.world.time_s

    @property
    def log(self) -> ConsoleLog:
        return self.console.log


def new_team_map(scene: Scene, n_robots: int) -> TeamMap:
    """An empty team map for ``scene`` (per-robot and merged grids)."""
    return TeamMap(scene.shape, n_robots, region=scene.region, n_regions=len(scene.subscenes) + 1)


def fold_step(
    world: World, team_map: TeamMap, result: StepResult, env_before: np.ndarray
) -> tuple[TerrainObservation, np.ndarray]:
    """Fold one clock advance into the team map: what every mission loop does after
    :meth:`World.advance` (the mission, the Gymnasium and PettingZoo envs).

    Classifies the depth scans and merges them, marks the cells robots moved onto as visited,
    marks the cells robots bumped into (collisions with the environment) as obstacles and
    records the tags placed.

    Args:
        world: The world, just advanced.
        team_map: The team's map.
        result: What :meth:`World.advance` returned.
        env_before: ``world.env_collisions`` copied before the advance.

    Returns:
        ``(terrain, moved)``: the terrain observation and the robots that changed cell.
    """
    scene = world.scene
    terrain = classify_terrain(result.scan, scene.shape, scene.cell_size_m, n_robots=world.n_robots)
    team_map.update(terrain)
    prims, robots = result.primitives, result.robots
    moved = team_map.record_moves(
        robots,
        prims,
        result.collided,
        world.rows,
        world.cols,
        world.headings,
        world.env_collisions,
        env_before,
    )
    n_tags = int(np.count_nonzero(prims == _TAG))
    for tag in world.tags[len(world.tags) - n_tags :] if n_tags else ():
        team_map.tag(tag.row, tag.col, tag.robot)
    return terrain, moved


class Mission:
    """One mission as a steppable object: the loop of :func:`run_mission`, one event at a time.

    Offline, :func:`run_mission` calls :meth:`step` until nothing is left to do. In real time
    (the operator console), a server calls :meth:`advance_to` with the simulated time the wall
    clock has reached; commands a person sends through :attr:`console` between two calls are
    queued there and taken, in the order they arrived, when the mission next runs. Both ways
    give the same results for the same commands at the same simulated times.

    Args:
        scene: The scene.
        n_robots: Team size.
        controller: Drives every AUTO robot.
        seed: One seed (or Generator) for everything random in the mission: the world's
            sensor noise, the controller's exploration and the operator.
        world_config: Kinematics and sensors (default ``WorldConfig()``).
        operator: Serves help requests / teleoperates through the console (optional). A
            person at the console is an operator too: pass one whose :meth:`Operator.next_event_s`
            is ``inf`` (the commands then come straight through :attr:`console`).
        config: Limits and recording.
        on_advance: Called after each clock advance (progress bars, live views).
    """

    def __init__(
        self,
        scene: Scene,
        n_robots: int,
        controller: TeamController,
        *,
        seed: int | np.random.Generator | None,
        world_config: WorldConfig | None = None,
        operator: Operator | None = None,
        config: MissionConfig = MissionConfig(),
        on_advance: Callable[[StepResult, TeamView], None] | None = None,
    ) -> None:
        root = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        world_rng, ctrl_rng, op_rng = root.spawn(3)
        self.scene = scene
        self.n_robots = n_robots
        self.controller = controller
        self.operator = operator
        self.config = config
        self._on_advance = on_advance
        self.world = world = World(scene, n_robots, world_config, seed=world_rng)
        first = world.reset(seed=world_rng)
        self.team_map = team_map = new_team_map(scene, n_robots)
        shape, cell = scene.shape, scene.cell_size_m
        self.view = view = TeamView(
            time_s=0.0,
            rows=world.rows,
            cols=world.cols,
            headings=world.headings,
            team_map=team_map,
            camera=world.render_camera,
            cell_size_m=cell,
        )
        terrain = classify_terrain(first.scan, shape, cell, n_robots=n_robots)
        team_map.update(terrain)
        team_map.mark_visited(first.robots, world.rows[first.robots], world.cols[first.robots])
        if isinstance(controller, SupervisedController):
            controller.operator_present = operator is not None
        controller.reset(view, ctrl_rng)
        self.console = console = Console(
            controller, view, teleoperation=config.teleoperation, truth=scene
        )
        if operator is not None:
            operator.reset(console, op_rng)
        self.trails: list[list[tuple[int, int]]] = [
            [(int(world.rows[i]), int(world.cols[i]))] for i in range(n_robots)
        ]
        self._last_mode = [Mode.MAN if console.is_manual(i) else Mode.AUTO for i in range(n_robots)]
        self.mode_changes: list[tuple[float, int, Mode]] = [
            (0.0, i, m) for i, m in enumerate(self._last_mode)
        ]
        self.primitives = 0
        self.ended_by = ""
        """Why the mission ended (empty while it runs): ``"controller"`` (nothing left to
        explore), ``"operator"`` (:meth:`Console.end_mission`), ``"time_limit"``,
        ``"primitive_limit"`` or ``"stalled"`` (offline only: nobody can act any more)."""
        self._supervised = operator is not None
        self._finished = False
        self._reached_s = 0.0
        console.clock_sync = self._sync_clock

    # ------------------------------------------------------------------ state

    @property
    def time_s(self) -> float:
        """The mission clock (simulated seconds)."""
        return self.world.time_s

    @property
    def now_s(self) -> float:
        """The simulated time the mission has been advanced to (:meth:`advance_to`); at or
        after :attr:`time_s`, the time of the last event."""
        return max(self._reached_s, self.world.time_s)

    @property
    def done(self) -> bool:
        """Whether the mission has ended (see :attr:`ended_by`)."""
        return bool(self.ended_by)

    def next_event_s(self) -> float:
        """Simulated time of the next event (a robot completion or an operator decision);
        ``inf`` when nothing is planned: the mission then waits for a command."""
        if self.done:
            return float("inf")
        self._dispatch()
        t_op = self.operator.next_event_s() if self.operator is not None else float("inf")
        return min(self.world.next_completion_s(), t_op)

    # ------------------------------------------------------------------ running

    def step(self, until_s: float = float("inf")) -> bool:
        """Process the next event if it falls at or before ``until_s``.

        Starts a primitive on every idle robot first (AUTO ones from the controller, MAN ones
        from the operator's queue in the console), then either lets the operator act or
        advances the world to its next completion, whichever comes first.

        Returns:
            Whether an event was processed (``False``: the mission has ended, or the next
            event is after ``until_s``, or nothing is planned at all).
        """
        if self.done or self._check_end():
            return False
        self._dispatch()
        world, view, console, operator = self.world, self.view, self.console, self.operator
        t_world = world.next_completion_s()
        t_op = operator.next_event_s() if operator is not None else float("inf")
        if operator is not None and t_op <= t_world and np.isfinite(t_op):
            if t_op > until_s:
                return False
            if t_op > world.time_s:
                world.advance_to(t_op)
                view.time_s = world.time_s
            operator.on_event(console)
            self._track_modes()
            return True
        if not np.isfinite(t_world) or t_world > until_s:
            return False
        env_before = world.env_collisions.copy()
        result = world.advance()
        view.time_s = result.time_s
        self.primitives += int(result.robots.size)
        terrain, moved = fold_step(world, self.team_map, result, env_before)
        if self.config.record_trails:
            for r in moved:
                self.trails[int(r)].append((int(world.rows[r]), int(world.cols[r])))
        for r in result.robots:
            console.set_idle(int(r), True)
        self.controller.observe(result, terrain, view)
        if operator is not None:
            operator.notify(console)
        if self._on_advance is not None:
            self._on_advance(result, view)
        if world.time_s >= self.config.max_time_s:
            self._end("time_limit")
        elif self.primitives >= self.config.max_primitives:
            self._end("primitive_limit")
        return True

    def advance_to(self, t_s: float) -> int:
        """Run every event up to simulated time ``t_s``, then move the clock to ``t_s``.

        Commands sent through :attr:`console` before the call are taken first, in the order
        they arrived. Afterwards the mission stands at ``t_s`` (:attr:`now_s`): a command given
        through the console before the next call moves the world's clock there first (rounded
        down to the clock quantum), so it is stamped and started at ``t_s``. Without commands
        the clock only moves from event to event, so slicing a mission into calls gives the
        very results of :meth:`run`.

        Args:
            t_s: Simulated time to reach (never before :attr:`now_s`).

        Returns:
            The number of events processed.

        Raises:
            ValueError: ``t_s`` is before :attr:`now_s` or not a finite number.
        """
        t_s = float(t_s)
        if not np.isfinite(t_s):
            raise ValueError(f"advance_to needs a finite time, actual value: {t_s!r}")
        if t_s < self.now_s - 1e-9:
            raise ValueError(
                f"advance_to({t_s!r}) is before the mission clock ({self.now_s:.2f} s): "
                "time only moves forward"
            )
        events = 0
        while self.step(until_s=t_s):
            events += 1
        if not self.done:
            self._reached_s = max(self._reached_s, min(t_s, self.config.max_time_s))
            if self._reached_s >= self.config.max_time_s:
                self._sync_clock()
                self._end("time_limit")
        return events

    def run(self) -> MissionOutcome:
        """Run to the end on the event clock (offline): see :func:`run_mission`."""
        while self.step():
            pass
        if not self.done:
            # Nobody moves and the operator plans nothing: the mission cannot go on.
            self._end("stalled")
        return self.outcome()

    def end(self) -> None:
        """End the mission now (the operator's *end mission*, a server shutting down)."""
        if not self.done:
            self._sync_clock()
            self._end("operator")

    def outcome(self) -> MissionOutcome:
        """What the mission produced (closes the operator's open control interval).

        Raises:
            RuntimeError: The mission is still running.
        """
        if not self.done:
            raise RuntimeError("the mission is still running: end it or run it to the end first")
        if not self._finished:
            self._finished = True
            self.console.finish()
            self._track_modes()
        return MissionOutcome(
            scene=self.scene,
            world=self.world,
            team_map=self.team_map,
            controller=self.controller,
            console=self.console,
            ended_by=self.ended_by,
            primitives=self.primitives,
            trails=self.trails,
            mode_changes=self.mode_changes,
        )

    # ------------------------------------------------------------------ internals

    def _sync_clock(self) -> None:
        # A command from outside the event loop (a person): it happens now, at the time reached.
        world = self.world
        if self._reached_s > world.time_s and self._reached_s < world.next_completion_s():
            world.advance_to(self._reached_s)
            self.view.time_s = world.time_s

    def _end(self, why: str) -> None:
        self.ended_by = why

    def _check_end(self) -> bool:
        console = self.console
        if console.end_requested:
            self._end("operator")
            return True
        if self.controller.finished(self.view) and not any(
            console.is_manual(i) for i in range(self.n_robots)
        ):
            self._end("controller")
            return True
        return False

    def _dispatch(self) -> None:
        world, console, controller, view = self.world, self.console, self.controller, self.view
        for r in world.idle_robots():
            r = int(r)
            if console.is_manual(r):
                cmd = console.pop_command(r)
                if cmd is None:
                    console.set_idle(r, True)
                    continue
            else:
                cmd = controller.act(r, view)
            world.command(r, cmd.primitive, cmd.target)
            console.set_idle(r, False)
        if self._supervised:
            console.note_requests()
            self._track_modes()

    def _track_modes(self) -> None:
        console = self.console
        for i in range(self.n_robots):
            m = Mode.MAN if console.is_manual(i) else Mode.AUTO
            if m != self._last_mode[i]:
                self._last_mode[i] = m
                self.mode_changes.append((self.view.time_s, i, m))


def run_mission(
    scene: Scene,
    n_robots: int,
    controller: TeamController,
    *,
    seed: int | np.random.Generator | None,
    world_config: WorldConfig | None = None,
    operator: Operator | None = None,
    config: MissionConfig = MissionConfig(),
    on_advance: Callable[[StepResult, TeamView], None] | None = None,
) -> MissionOutcome:
    """Run one mission until the controller is finished or a limit is hit.

    A thin loop over :class:`Mission` (see there for the arguments): events are processed as
    fast as the event clock allows, and the mission ends ``"stalled"`` when nobody can act
    any more (no robot busy, no operator event planned).

    Returns:
        The :class:`MissionOutcome`.
    """
    return Mission(
        scene,
        n_robots,
        controller,
        seed=seed,
        world_config=world_config,
        operator=operator,
        config=config,
        on_advance=on_advance,
    ).run()
