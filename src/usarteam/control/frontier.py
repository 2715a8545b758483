"""Nearest-frontier exploration (Yamauchi 1997; multi-robot: Yamauchi 1998), a peer baseline.

Every robot drives, independently of the others, along the shortest known path to its nearest
frontier: a known traversable cell next to unknown space that no robot has stood on yet. The
team shares one merged map, so one multi-source distance map from all frontier cells serves
every robot: each descends it. The mission ends when no robot can reach a frontier.

So that it is a fair peer in victim search too, the explorer can look for victims the way an
autonomous robot without a human would: it renders a robot's camera only when the view holds
obstacle cells (where a body would lie) that no camera has covered, runs the skin detector, and
tags every candidate whose confidence reaches the detector's high band. It never asks for help:
uncertain candidates are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from usarteam.control.base import Command, TeamController, TeamView
from usarteam.control.features import CameraCoverage, camera_targets
from usarteam.mapping.grid import next_steps_towards
from usarteam.perception.terrain import TerrainObservation
from usarteam.perception.victims import VictimDetectorConfig, detect_victims
from usarteam.scene.cells import HEADING_DELTAS
from usarteam.world.types import Primitive, StepResult

_DELTA_TO_DIR = {(int(dr), int(dc)): h for h, (dr, dc) in enumerate(HEADING_DELTAS)}


def primitive_towards(heading: int, direction: int) -> Primitive:
    """The primitive that makes progress from ``heading`` towards the neighbour ``direction``.

    Straight ahead: FORWARD; straight behind: BACKWARD (no need to turn round); otherwise
    rotate the shorter way.
    """
    diff = (int(direction) - int(heading)) % 8
    if diff == 0:
        return Primitive.FORWARD
    if diff == 4:
        return Primitive.BACKWARD
    return Primitive.ROTATE_LEFT if diff < 4 else Primitive.ROTATE_RIGHT


def direction_to(row: int, col: int, next_row: int, next_col: int) -> int:
    """Heading index of the step from ``(row, col)`` to the 8-neighbour ``(next_row, next_col)``."""
    return _DELTA_TO_DIR[(next_row - row, next_col - col)]


class ConfidentVictimTagger:
    """Victim search of the autonomous baselines: tag confident candidates, ask nobody.

    After every clock advance, each robot that finished a primitive renders its camera only
    when the view holds obstacle cells (where a body would lie) that no camera has covered
    (:class:`~usarteam.control.features.CameraCoverage`), runs the skin detector, and queues
    a TAG for every candidate at or above ``detector.high_confidence`` that is not within one
    cell of a candidate already claimed. Uncertain candidates are ignored (no operator).

    Args:
        view: The team at the start of the mission (grid shape, cell size, team size).
        detector: Skin detector settings.
    """

    def __init__(self, view: TeamView, detector: VictimDetectorConfig) -> None:
        shape = view.team_map.shape
        self.detector = detector
        self._cell_m = view.cell_size_m
        self._coverage = CameraCoverage(shape, view.cell_size_m)
        self._pending: list[list[tuple[int, int]]] = [[] for _ in range(view.n_robots)]
        self._claimed = np.zeros(shape, dtype=bool)
        self.camera_frames = 0
        """Frames rendered so far."""

    def observe(self, result: StepResult, view: TeamView) -> None:
        """Look with the cameras of the robots that just finished a primitive."""
        tm = view.team_map
        interesting = camera_targets(tm.merged, tm.traversable())
        high = self.detector.high_confidence
        for robot in result.robots:
            r, c, h = int(view.rows[robot]), int(view.cols[robot]), int(view.headings[robot])
            if not self._coverage.worth_rendering(interesting, r, c, h):
                continue
            frame = view.camera(int(robot))
            self.camera_frames += 1
            self._coverage.record_frame(interesting, r, c, h, frame)
            for cand in detect_victims(
                frame, config=self.detector, cell_size_m=self._cell_m, shape=tm.shape
            ):
                row, col = int(cand.row), int(cand.col)
                near = self._claimed[max(0, row - 1) : row + 2, max(0, col - 1) : col + 2]
                if cand.confidence >= high and not near.any():
                    self._claimed[row, col] = True
                    self._pending[int(robot)].append((row, col))

    def next_tag(self, robot: int) -> Command | None:
        """The robot's next queued TAG, if any."""
        if self._pending[robot]:
            return Command(Primitive.TAG, self._pending[robot].pop(0))
        return None

    def pending(self) -> bool:
        """Whether some robot still has a TAG queued."""
        return any(self._pending)


@dataclass(frozen=True)
class FrontierConfig:
    """Settings of the nearest-frontier explorer."""

    exclude_visited: bool = True
    """Drop frontier cells a robot has stood on: its four depth sensors saw all around, so the
    unknown next to it cannot be observed from there (otherwise robots would wait forever)."""
    yield_to_robots: bool = True
    """Wait (STANDBY) rather than drive into a cell another robot stands on."""
    identify_victims: bool = True
    """Look for victims with the camera and tag confident candidates (see the module doc)."""
    detector: VictimDetectorConfig = field(default_factory=VictimDetectorConfig)
    """Skin detector; candidates at or above ``detector.high_confidence`` are tagged."""


class FrontierBaseline(TeamController):
    """What the frontier baselines share: the confident-victim tagger (``self._tagger``, made
    in ``reset``) and the frontier cells they drive to.

    Subclasses set ``config`` with ``identify_victims``, ``exclude_visited`` and ``detector``.
    """

    config: Any
    _tagger: ConfidentVictimTagger

    @property
    def camera_frames(self) -> int:
        """Camera frames rendered so far this mission."""
        return self._tagger.camera_frames if hasattr(self, "_tagger") else 0

    def observe(self, result: StepResult, terrain: TerrainObservation, view: TeamView) -> None:
        if self.config.identify_victims:
            self._tagger.observe(result, view)

    def frontier_mask(self, view: TeamView) -> np.ndarray:
        """The frontier cells the explorer drives to (without the cells a robot stood on,
        with ``exclude_visited``)."""
        tm = view.team_map
        mask = tm.frontiers()
        if self.config.exclude_visited:
            mask &= ~tm.visited_any
        return mask


class NearestFrontierExplorer(FrontierBaseline):
    """Yamauchi's nearest-frontier explorer for a team sharing one map.

    Args:
        config: Explorer settings.
    """

    name = "frontier"

    def __init__(self, config: FrontierConfig = FrontierConfig()) -> None:
        self.config = config
        self._dist: np.ndarray | None = None
        self._planned_at: float = -1.0
        self._passable: np.ndarray | None = None
        self._next: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self, view: TeamView, rng: np.random.Generator) -> None:
        self._dist = None
        self._planned_at = -1.0
        self._tagger = ConfidentVictimTagger(view, self.config.detector)

    def _plan(self, view: TeamView) -> np.ndarray:
        # The map changes only when the clock advances: one distance map per instant.
        if self._dist is None or self._planned_at != view.time_s:
            tm = view.team_map
            passable = tm.traversable()
            passable[view.rows, view.cols] = True
            self._passable = passable
            self._dist = tm.distance_map(self.frontier_mask(view), passable=passable)
            # Every robot's next cell in one vectorised call; robots that move later in the
            # same instant do not change the distance map.
            self._next = next_steps_towards(self._dist, view.rows, view.cols, passable)
            self._planned_at = view.time_s
        return self._dist

    def act(self, robot: int, view: TeamView) -> Command:
        tag = self._tagger.next_tag(robot)
        if tag is not None:
            return tag
        self._plan(view)
        r, c, h = int(view.rows[robot]), int(view.cols[robot]), int(view.headings[robot])
        nr, nc = int(self._next[0][robot]), int(self._next[1][robot])
        if (nr, nc) == (r, c):
            return Command(Primitive.STANDBY)
        nxt = (nr, nc)
        direction = direction_to(r, c, nr, nc)
        prim = primitive_towards(h, direction)
        if prim in (Primitive.FORWARD, Primitive.BACKWARD) and self.config.yield_to_robots:
            others = (view.rows == nxt[0]) & (view.cols == nxt[1])
            others[robot] = False
            if others.any():
                return Command(Primitive.STANDBY)
        return Command(prim)

    def reachable_frontier(self, view: TeamView) -> bool:
        """Whether any robot can still reach a frontier."""
        dist = self._plan(view)
        return bool(np.isfinite(dist[view.rows, view.cols]).any())

    def finished(self, view: TeamView) -> bool:
        if self._tagger.pending():
            return False
        return not self.reachable_frontier(view)
