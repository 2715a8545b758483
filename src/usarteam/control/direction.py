"""Direction-based frontier exploration with reactive local navigation (no learning), a baseline.

The paper's Table 3 compares MAXQ with "an existing autonomous non-learning technique for
direction-based exploration" (its reference [26]): robots pick a global exploration direction
from the frontiers of the map and avoid obstacles from the classes of their 8 neighbour cells,
without planning paths over the whole map. This module implements that family as one explicit,
hand-written rule (nothing here is learned). Per robot, at every decision:

1. **Victims.** A queued TAG goes first (the camera rule of the other autonomous baselines,
   :class:`~usarteam.control.frontier.ConfidentVictimTagger`).
2. **Frontiers.** ``F`` = the team map's frontier cells (known traversable cells 8-adjacent to
   UNKNOWN) that no robot has stood on (as the nearest-frontier explorer).
3. **Direction utilities.** Each frontier cell ``f`` adds ``1 / (1 + d)`` to the sector of
   the 8 headings its straight-line bearing from the robot falls in (45 deg sectors centred
   on the headings), ``d`` being its straight-line distance in cells. No path is computed:
   walls between the robot and ``f`` are not seen by this step.
4. **Global direction.** The robot keeps its current direction ``D`` while its utility is at
   least ``keep_ratio`` x the best sector's; otherwise ``D`` = the best sector. Directions are
   tried in that order (``D`` first, then the others by decreasing utility, utility > 0 only).
5. **Reactive 8-neighbour step.** For a direction, the candidate cells are the 8 neighbours
   within +-90 deg of it that the team map shows OPEN or CLIMBABLE, that no robot stands on,
   and (diagonals) that do not cut the corner between two non-traversable cells. The robot
   takes the candidate with, in this order: the fewest earlier visits of its own to that cell,
   the smallest angle to the direction, open before climbable, the fewest 45 deg turns from
   its heading. It turns towards it (or drives FORWARD / BACKWARD if it is ahead / behind).
   A direction without a candidate is skipped for the next one (obstacle avoidance); a
   direction whose only candidates are held by other robots makes it wait (STANDBY) instead.
6. **Trapped.** A robot that has no direction with a candidate, or that for
   ``trap_patience`` decisions in a row has neither stood on a cell new to it nor added a cell
   to its own map, is *trapped* (in a corner, a dead end, behind rubble: the reactive rule has
   no way out). It waits (STANDBY) until the set of frontier cells changes (other robots
   mapped something), then tries again with a fresh patience.

The mission ends when ``F`` is empty, or when every robot is trapped and ``F`` has not changed
since the last of them got trapped (nobody can make progress any more).

It sees only the :class:`~usarteam.control.base.TeamView` (INS poses, the team map, camera
frames on request), never the scene's ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usarteam.control.base import Command, TeamView
from usarteam.control.frontier import ConfidentVictimTagger, FrontierBaseline, primitive_towards
from usarteam.perception.terrain import TerrainObservation
from usarteam.perception.victims import VictimDetectorConfig
from usarteam.scene.cells import HEADING_DELTAS, CellClass
from usarteam.world.types import Primitive, StepResult

_SQRT2 = float(np.sqrt(2.0))


@dataclass(frozen=True)
class DirectionConfig:
    """Settings of the direction-based reactive explorer (see the module doc for the rule)."""

    keep_ratio: float = 0.5
    """Keep the current direction while its utility is at least this share of the best
    sector's (hysteresis against dithering between two near-equal sectors)."""
    max_deviation_deg: float = 90.0
    """Widest angle between a step and the direction it serves (45, 90 or 135 deg)."""
    trap_patience: int = 40
    """Decisions without a new own cell or a new cell in the robot's own map after which the
    robot counts as trapped."""
    exclude_visited: bool = True
    """Drop frontier cells a robot has stood on (as the nearest-frontier explorer)."""
    identify_victims: bool = True
    """Look for victims with the camera and tag confident candidates."""
    detector: VictimDetectorConfig = field(default_factory=VictimDetectorConfig)
    """Skin detector; candidates at or above ``detector.high_confidence`` are tagged."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.keep_ratio <= 1.0:
            raise ValueError(f"keep_ratio must be in [0, 1], got {self.keep_ratio!r}")
        if self.max_deviation_deg not in (45.0, 90.0, 135.0):
            raise ValueError(
                f"max_deviation_deg must be 45, 90 or 135, got {self.max_deviation_deg!r}"
            )
        if self.trap_patience < 1:
            raise ValueError(f"trap_patience must be >= 1, got {self.trap_patience!r}")


def sector_utilities(frontier: np.ndarray, row: int, col: int) -> np.ndarray:
    """Step 3 of the rule: ``float [8]`` utility of each heading's 45 deg sector.

    Args:
        frontier: ``bool [H, W]`` frontier cells.
        row: Robot row.
        col: Robot col.
    """
    fr, fc = np.nonzero(frontier)
    util = np.zeros(8)
    if fr.size == 0:
        return util
    dr = (fr - row).astype(np.float64)
    dc = (fc - col).astype(np.float64)
    dist = np.hypot(dr, dc)
    ok = dist > 0
    # Heading h points to angle h * 45 deg, x = east = +col, y = north = -row.
    sector = np.rint(np.arctan2(-dr[ok], dc[ok]) / (np.pi / 4.0)).astype(np.int64) % 8
    np.add.at(util, sector, 1.0 / (1.0 + dist[ok]))
    return util


class DirectionExplorer(FrontierBaseline):
    """Direction-based frontier explorer with reactive 8-neighbour obstacle avoidance.

    A hand-written rule, stated in the module doc: no learning, no path planning.

    Args:
        config: Explorer settings.
    """

    name = "direction"

    def __init__(self, config: DirectionConfig = DirectionConfig()) -> None:
        self.config = config
        self._max_dev = round(config.max_deviation_deg / 45.0)

    # -------------------------------------------------------------- mission

    def reset(self, view: TeamView, rng: np.random.Generator) -> None:
        n = view.n_robots
        shape = view.team_map.shape
        self._tagger = ConfidentVictimTagger(view, self.config.detector)
        self._visits = np.zeros((n, *shape), dtype=np.int32)
        self._visits[np.arange(n), view.rows, view.cols] = 1
        self._direction = np.full(n, -1, dtype=np.int64)
        self._idle = np.zeros(n, dtype=np.int64)
        self._known = np.array([self._own_known(view, i) for i in range(n)])
        self._last = [(int(r), int(c)) for r, c in zip(view.rows, view.cols, strict=True)]
        self._trapped = np.zeros(n, dtype=bool)
        self._trapped_key = [b""] * n
        self._frontier_at = -1.0
        self._frontier = np.zeros(shape, dtype=bool)
        self._frontier_key = b""
        self.trap_events = 0
        """How many times a robot got trapped this mission."""

    @property
    def trapped(self) -> np.ndarray:
        """``bool [n]``: robots currently trapped (waiting for the frontier set to change)."""
        return self._trapped.copy()

    def observe(self, result: StepResult, terrain: TerrainObservation, view: TeamView) -> None:
        for robot in np.asarray(result.robots, dtype=np.int64).tolist():
            r, c = int(view.rows[robot]), int(view.cols[robot])
            progress = False
            if (r, c) != self._last[robot]:
                progress = self._visits[robot, r, c] == 0
                self._visits[robot, r, c] += 1
                self._last[robot] = (r, c)
            known = self._own_known(view, robot)
            if known > self._known[robot]:
                progress = True
                self._known[robot] = known
            self._idle[robot] = 0 if progress else self._idle[robot] + 1
        if self.config.identify_victims:
            self._tagger.observe(result, view)

    # -------------------------------------------------------------- helpers

    @staticmethod
    def _own_known(view: TeamView, robot: int) -> int:
        return int(np.count_nonzero(view.team_map.robot_cls[robot]))

    def frontier_mask(self, view: TeamView) -> np.ndarray:
        """Step 2: the frontier cells (cached per clock instant)."""
        if self._frontier_at != view.time_s:
            tm = view.team_map
            mask = tm.frontiers()
            if self.config.exclude_visited:
                mask &= ~tm.visited_any
            self._frontier = mask
            self._frontier_key = np.packbits(mask).tobytes()
            self._frontier_at = view.time_s
        return self._frontier

    def _candidates(self, robot: int, view: TeamView) -> list[tuple[int, bool, bool]]:
        """Per neighbour direction 0..7: ``(direction, traversable, free of robots)``."""
        merged = view.team_map.merged
        h, w = merged.shape
        r, c = int(view.rows[robot]), int(view.cols[robot])

        def trav(rr: int, cc: int) -> bool:
            if not (0 <= rr < h and 0 <= cc < w):
                return False
            v = int(merged[rr, cc])
            return v == CellClass.OPEN or v == CellClass.CLIMBABLE

        occupied = {(int(a), int(b)) for a, b in zip(view.rows, view.cols, strict=True)}
        out = []
        for d, (dr, dc) in enumerate(HEADING_DELTAS):
            rr, cc = r + int(dr), c + int(dc)
            ok = trav(rr, cc)
            if ok and dr != 0 and dc != 0:
                ok = trav(r, cc) or trav(rr, c)  # the world's corner rule
            out.append((d, ok, (rr, cc) not in occupied))
        return out

    def _step_for(
        self, robot: int, view: TeamView, direction: int, cands: list[tuple[int, bool, bool]]
    ) -> tuple[int | None, bool]:
        """Step 5 for one direction: ``(neighbour direction or None, blocked only by robots)``."""
        merged = view.team_map.merged
        r, c, heading = int(view.rows[robot]), int(view.cols[robot]), int(view.headings[robot])
        best: tuple | None = None
        best_d: int | None = None
        robots_only = False
        for d, trav, free in cands:
            dev = min((d - direction) % 8, (direction - d) % 8)
            if dev > self._max_dev or not trav:
                continue
            if not free:
                robots_only = True
                continue
            rr, cc = r + int(HEADING_DELTAS[d][0]), c + int(HEADING_DELTAS[d][1])
            turn = min((d - heading) % 8, (heading - d) % 8)
            turn = 0 if turn == 4 else turn  # straight behind: BACKWARD, no turning
            key = (
                int(self._visits[robot, rr, cc]),
                dev,
                int(merged[rr, cc] == CellClass.CLIMBABLE),
                turn,
                d,
            )
            if best is None or key < best:
                best, best_d = key, d
        return best_d, best_d is None and robots_only

    # -------------------------------------------------------------- decisions

    def act(self, robot: int, view: TeamView) -> Command:
        tag = self._tagger.next_tag(robot)
        if tag is not None:
            return tag
        frontier = self.frontier_mask(view)
        if self._trapped[robot]:
            if self._frontier_key == self._trapped_key[robot]:
                return Command(Primitive.STANDBY)
            self._trapped[robot] = False  # the map changed: try again
            self._idle[robot] = 0
        r, c = int(view.rows[robot]), int(view.cols[robot])
        if self._idle[robot] >= self.config.trap_patience:
            return self._trap(robot)
        util = sector_utilities(frontier, r, c)
        if not (util > 0).any():
            return self._trap(robot)
        best = float(util.max())
        cur = int(self._direction[robot])
        order = [int(d) for d in np.argsort(-util, kind="stable") if util[d] > 0]
        if cur >= 0 and util[cur] > 0 and util[cur] >= self.config.keep_ratio * best:
            order.remove(cur)
            order.insert(0, cur)
        cands = self._candidates(robot, view)
        for direction in order:
            step, wait = self._step_for(robot, view, direction, cands)
            if wait:
                self._direction[robot] = direction
                return Command(Primitive.STANDBY)
            if step is not None:
                self._direction[robot] = direction
                return Command(primitive_towards(int(view.headings[robot]), step))
        return self._trap(robot)

    def _trap(self, robot: int) -> Command:
        self._trapped[robot] = True
        self._trapped_key[robot] = self._frontier_key
        self._idle[robot] = 0
        self.trap_events += 1
        return Command(Primitive.STANDBY)

    def finished(self, view: TeamView) -> bool:
        if self._tagger.pending():
            return False
        frontier = self.frontier_mask(view)
        if not frontier.any():
            return True
        key = self._frontier_key
        return all(
            bool(self._trapped[i]) and self._trapped_key[i] == key
            for i in range(len(self._trapped))
        )
