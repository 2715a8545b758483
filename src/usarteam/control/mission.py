"""The mission loop: world -> perception -> mapping -> controller (and operator) -> world.

One function, :func:`run_mission`, runs a whole mission on the discrete-event clock. Everything
flows through plain calls on plain data, in the order of ``docs/architecture.md``.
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
from usarteam.scene.cells import HEADING_DELTAS
from usarteam.scene.types import Scene
from usarteam.world import StepResult, World, WorldConfig
from usarteam.world.types import Primitive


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
    moved = robots[
        ((prims == Primitive.FORWARD) | (prims == Primitive.BACKWARD)) & ~result.collided
    ]
    if moved.size:
        team_map.mark_visited(moved, world.rows[moved], world.cols[moved])
    bumped_mask = world.env_collisions[robots] > env_before[robots]
    if bumped_mask.any():
        bumped = robots[bumped_mask]
        sign = np.where(prims[bumped_mask] == Primitive.FORWARD, 1, -1)
        delta = HEADING_DELTAS[world.headings[bumped]] * sign[:, None]
        team_map.mark_blocked(
            bumped, world.rows[bumped] + delta[:, 0], world.cols[bumped] + delta[:, 1]
        )
    n_tags = int(np.count_nonzero(prims == Primitive.TAG))
    for tag in world.tags[len(world.tags) - n_tags :] if n_tags else ():
        team_map.tag(tag.row, tag.col, tag.robot)
    return terrain, moved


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

    Args:
        scene: The scene.
        n_robots: Team size.
        controller: Drives every AUTO robot.
        seed: One seed (or Generator) for everything random in the mission: the world's
            sensor noise, the controller's exploration and the operator.
        world_config: Kinematics and sensors (default ``WorldConfig()``).
        operator: Serves help requests / teleoperates through the console (optional).
        config: Limits and recording.
        on_advance: Called after each clock advance (progress bars, live views).

    Returns:
        The :class:`MissionOutcome`.
    """
    root = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    world_rng, ctrl_rng, op_rng = root.spawn(3)
    world = World(scene, n_robots, world_config, seed=world_rng)
    first = world.reset(seed=world_rng)
    team_map = new_team_map(scene, n_robots)
    shape, cell = scene.shape, scene.cell_size_m

    view = TeamView(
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
    console = Console(controller, view, teleoperation=config.teleoperation, truth=scene)
    if operator is not None:
        operator.reset(console, op_rng)

    trails: list[list[tuple[int, int]]] = [
        [(int(world.rows[i]), int(world.cols[i]))] for i in range(n_robots)
    ]
    last_mode = [Mode.MAN if console.is_manual(i) else Mode.AUTO for i in range(n_robots)]
    mode_changes: list[tuple[float, int, Mode]] = [(0.0, i, m) for i, m in enumerate(last_mode)]
    primitives = 0
    ended_by = ""
    supervised = operator is not None

    def track_modes() -> None:
        for i in range(n_robots):
            m = Mode.MAN if console.is_manual(i) else Mode.AUTO
            if m != last_mode[i]:
                last_mode[i] = m
                mode_changes.append((view.time_s, i, m))

    while True:
        if controller.finished(view) and not any(console.is_manual(i) for i in range(n_robots)):
            ended_by = "controller"
            break
        # Start a primitive on every idle robot: AUTO ones from the controller, MAN ones from
        # the operator's queue (a MAN robot with nothing queued simply waits).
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
        if supervised:
            console.note_requests()
            track_modes()
        t_world = world.next_completion_s()
        t_op = operator.next_event_s() if operator is not None else float("inf")
        if t_op <= t_world and np.isfinite(t_op):
            if t_op > world.time_s:
                world.advance_to(t_op)
                view.time_s = world.time_s
            operator.on_event(console)
            track_modes()
            continue
        if not np.isfinite(t_world):
            # Nobody moves and the operator plans nothing: the mission cannot go on.
            ended_by = "stalled"
            break
        env_before = world.env_collisions.copy()
        result = world.advance()
        view.time_s = result.time_s
        primitives += int(result.robots.size)
        terrain, moved = fold_step(world, team_map, result, env_before)
        if config.record_trails:
            for r in moved:
                trails[int(r)].append((int(world.rows[r]), int(world.cols[r])))
        for r in result.robots:
            console.set_idle(int(r), True)
        controller.observe(result, terrain, view)
        if operator is not None:
            operator.notify(console)
        if on_advance is not None:
            on_advance(result, view)
        if world.time_s >= config.max_time_s:
            ended_by = "time_limit"
            break
        if primitives >= config.max_primitives:
            ended_by = "primitive_limit"
            break
    console.finish()
    track_modes()
    return MissionOutcome(
        scene=scene,
        world=world,
        team_map=team_map,
        controller=controller,
        console=console,
        ended_by=ended_by,
        primitives=primitives,
        trails=trails,
        mode_changes=mode_changes,
    )
