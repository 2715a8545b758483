"""A simulated teleoperator: one person drives the whole team, one robot at a time.

In teleoperation every robot is MAN and waits idle unless the operator drives it (paper
sections 4.2 and 4.4). The person sees what the console shows in that mode and nothing else:

* the **map view** (:meth:`Console.map_view`): the cells robots have visited and the tagged
  victims; no terrain classes, no frontiers of the team's map;
* the robots' poses on that map (the console's team view: ``rows``, ``cols``, ``headings``);
* the **camera frame** of the robot being driven (:meth:`Console.camera`).

From the frames the person builds a *mental map* (:class:`MentalMap`): a cell looks **seen**
when at least ``min_pixels`` of the frame's pixels show a surface in it within
``see_range_m``, and looks **blocked** when ``min_high_pixels`` of them show a surface higher
than ``blocked_height_m`` (above the camera's eye height, a surface reads as a wall or a pile
the robot cannot get over). Cells the robot bumped into (it did not move) are remembered as
blocked. Low rubble that is too steep to climb looks drivable, so misjudged terrain and
driving slips both cause collisions.

**Driving rule** (a named rule, not learned): the person drives the current robot along the
shortest path over the cells it believes drivable (seen and not blocked, or visited) to the
nearest *unexplored edge*: a drivable-looking cell next to a cell never seen. On that edge the
robot turns towards the unseen cell and the person looks again. Each command takes the person
a keystroke (K) (none to repeat the last primitive: the stick is held), plus a mental
preparation (M) when the plan changes (keystroke-level model: one M per cognitive unit); a
command is a random other primitive with the person's driving-error probability.

**Which robot next** (a named rule): the person keeps driving the current robot unless another
robot is more than ``switch_margin_cells`` path cells nearer to unexplored space; then the
person decides (M), takes that robot over, and needs the switching time before its first
command. Robots nobody has looked through yet stand at unexplored space (nothing around them
was seen), so they are chosen as soon as the current robot's surroundings are explored.

**Victims**: on every look the person's eye is drawn to skin-coloured patches of the frame
within ``recognition_range_m`` (the paper's victims show skin; wood and cardboard can look
alike). Whether a patch is a victim is :meth:`Console.looks_like_victim` (the console's
stand-in for human eyes), passed through the person's hit and false-alarm rates; a patch is
judged once per stint of driving a robot. A "victim" verdict is tagged with the robot.

**The mission looks done** when no robot can reach unexplored space the person knows of, or
when no new space was seen for the person's patience: the person then ends the mission
(:meth:`Console.end_mission`).

The operator never reads the scene, the world or the team's merged map; the tests check it
with a console that raises on anything else.
"""

from __future__ import annotations

import heapq
from collections import deque
from dataclasses import dataclass

import numpy as np

from usarteam.control.base import Command, TeamController, TeamView
from usarteam.control.console import Console
from usarteam.control.frontier import direction_to, primitive_towards
from usarteam.mapping.grid import distance_map
from usarteam.operators.population import (
    DEFAULT_POPULATION,
    OperatorTimings,
    ParticipantProfile,
    median_participant,
)
from usarteam.perception.victims import skin_mask, to_ycrcb
from usarteam.scene.cells import HEADING_DELTAS, CellClass
from usarteam.world.types import CameraFrame, Primitive

__all__ = ["MentalMap", "NoAutonomy", "TeleopConfig", "Teleoperator"]

_MOVES = (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT, Primitive.FORWARD, Primitive.BACKWARD)
_ORTHO = ((-1, 0), (1, 0), (0, -1), (0, 1))


@dataclass(frozen=True)
class TeleopConfig:
    """The teleoperator's perception and strategy rules (the same for every participant)."""

    see_range_m: float = 5.0
    """Surfaces farther than this on the frame are not judged (too few pixels to tell)."""
    min_pixels: int = 20
    """Pixels a cell needs on one frame to count as seen."""
    blocked_height_m: float = 0.4
    """A cell looks impassable when its surface rises above this height (the camera's eye
    height: the surface then shows above the horizon of the frame)."""
    min_high_pixels: int = 10
    """Pixels above ``blocked_height_m`` that make a cell look impassable."""
    recognition_range_m: float = 4.0
    """Skin-coloured patches farther than this are not judged (the victim detector's range)."""
    min_skin_pixels: int = 12
    """Pixels a skin-coloured patch needs to draw the eye (the detector's ``min_area_px``)."""
    look_every_cells: int = 2
    """While driving straight the person re-reads the frame every this many cells (and after
    every turn); frames in between add little and cost a render each."""
    hold_to_repeat: bool = True
    """Repeating the last primitive within one plan costs no keystroke (the person holds the
    gamepad's stick); ``False``: every command costs a K."""
    plan_radius_cells: int = 12
    """The person looks for the nearest unexplored edge within this many cells of the robot
    first (the map around it), over the whole map only when there is none."""
    switch_margin_cells: float = 6.0
    """Switch to another robot only if it is this many path cells nearer to unexplored space
    than the current one (the cost of switching keeps people on a robot)."""

    def __post_init__(self) -> None:
        for name in ("see_range_m", "blocked_height_m", "recognition_range_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TeleopConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in (
            "min_pixels",
            "min_high_pixels",
            "min_skin_pixels",
            "look_every_cells",
            "plan_radius_cells",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"TeleopConfig.{name} must be an int >= 1, got {value!r}")
        if not self.switch_margin_cells >= 0:
            raise ValueError(
                f"TeleopConfig.switch_margin_cells must be >= 0, got {self.switch_margin_cells!r}"
            )


class NoAutonomy(TeamController):
    """The team's controller in teleoperation: there is none (paper section 4.3: the MAXQ
    deliberation layer is not present). Every robot is MAN, so the mission loop never asks it
    for a primitive; it never declares the mission finished (the operator ends it)."""

    name = "none"

    def reset(self, view: TeamView, rng: np.random.Generator) -> None:
        return None

    def act(self, robot: int, view: TeamView) -> Command:
        raise RuntimeError(
            f"robot {robot} asked the teleoperation controller for a primitive: in "
            "teleoperation every robot is MAN (MissionConfig(teleoperation=True))"
        )

    def finished(self, view: TeamView) -> bool:
        return False


class MentalMap:
    """What the person knows of the scene: cells seen on camera frames, how they looked, and
    the cells the robots bumped into. Grids are ``bool [rows, cols]``."""

    def __init__(self, shape: tuple[int, int], cell_size_m: float) -> None:
        self.shape = shape
        self.cell_size_m = float(cell_size_m)
        self.seen = np.zeros(shape, dtype=bool)
        """Cells seen on some frame."""
        self.blocked = np.zeros(shape, dtype=bool)
        """Cells that looked impassable (or that a robot bumped into)."""
        self.version = 0
        """Incremented whenever the map changes (plans are cached by it)."""

    def add_frame(self, frame: CameraFrame, config: TeleopConfig) -> int:
        """Fold one camera frame in; return how many cells were seen for the first time.

        What the frame shows per cell is counted on its painted samples (every pixel shows
        one of them: :class:`~usarteam.world.types.PaintedSamples`, with the height of its
        top), so no per-pixel array is gathered.
        """
        cs = self.cell_size_m
        pose = frame.pose
        cx, cy = (pose.col + 0.5) * cs, (pose.row + 0.5) * cs
        painted = frame.painted
        if painted is not None and painted.z_m is not None:
            x, y, px, z = painted.xy_m[:, 0], painted.xy_m[:, 1], painted.pixels, painted.z_m
        else:
            pts = frame.points_m.reshape(-1, 3)
            x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
            px = np.ones(x.shape[0], dtype=np.int64)
        count = self._per_cell(x, y, px, cx, cy, config.see_range_m)
        high = z > config.blocked_height_m
        high_count = self._per_cell(x[high], y[high], px[high], cx, cy, config.see_range_m)
        seen_now = count >= config.min_pixels
        new = seen_now & ~self.seen
        looks_blocked = seen_now & (high_count >= config.min_high_pixels)
        changed = bool(new.any()) or bool((looks_blocked & ~self.blocked).any())
        self.seen |= seen_now
        self.blocked |= looks_blocked
        if changed:
            self.version += 1
        return int(new.sum())

    def _per_cell(
        self,
        x: np.ndarray,
        y: np.ndarray,
        weight: np.ndarray,
        cx: float,
        cy: float,
        range_m: float,
    ) -> np.ndarray:
        """``int [rows, cols]``: summed ``weight`` of the points within ``range_m`` of
        ``(cx, cy)``, per cell."""
        h, w = self.shape
        ok = np.isfinite(x) & ((x - cx) ** 2 + (y - cy) ** 2 <= range_m * range_m)
        rows = np.floor(y[ok] / self.cell_size_m).astype(np.int64)
        cols = np.floor(x[ok] / self.cell_size_m).astype(np.int64)
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        idx = rows[inside] * w + cols[inside]
        return np.bincount(idx, weights=weight[ok][inside], minlength=h * w).reshape(h, w)

    def mark_blocked(self, row: int, col: int) -> None:
        """A robot bumped into ``(row, col)``: the person remembers it as impassable."""
        if 0 <= row < self.shape[0] and 0 <= col < self.shape[1]:
            if not (self.blocked[row, col] and self.seen[row, col]):
                self.version += 1
            self.blocked[row, col] = True
            self.seen[row, col] = True


class Teleoperator:
    """A simulated person teleoperating the whole team (see the module docstring).

    Args:
        profile: The participant (at its trial, :meth:`ParticipantProfile.at_trial`);
            default: the population's median person.
        config: Perception and strategy rules.
    """

    def __init__(
        self,
        profile: ParticipantProfile | None = None,
        config: TeleopConfig = TeleopConfig(),
    ) -> None:
        self.profile = profile if profile is not None else median_participant(DEFAULT_POPULATION)
        self.timings: OperatorTimings = self.profile.timings()
        self.config = config
        self._next_s = float("inf")
        self._rng = np.random.default_rng(0)
        self._reset_state()

    # ------------------------------------------------------------------ state

    def _reset_state(self) -> None:
        self.mental: MentalMap | None = None
        self.active: int | None = None
        self._stage = "start"
        self._action: tuple | None = None
        self._sent: Primitive | None = None
        self._sent_from: tuple[int, int, int] | None = None
        self._last_prim: Primitive | None = None
        self._look_pose: dict[int, tuple[int, int, int]] = {}
        self._moved_since_look = 0
        self._judged: set[tuple[int, int]] = set()
        self._tags: deque[tuple[int, int]] = deque()
        self._last_new_s = 0.0
        self._pick_key: tuple | None = None
        self._pick_dist: np.ndarray | None = None
        self._path: list[tuple[int, int]] = []
        self._path_d: list[float] = []
        self._path_robot = -1
        self.replans = 0
        """Times the person planned a path anew."""
        self.looks = 0
        """Camera frames the person read."""
        self.slips = 0
        """Driving commands that were a wrong primitive."""
        self.switches = 0
        """Times the person took another robot over."""
        self.bumps = 0
        """Commands after which the robot did not move (collisions the person saw)."""
        self.judged_victims = 0
        """Judgements of a patch that was a victim (signal trials)."""
        self.judged_others = 0
        """Judgements of a patch that was not (noise trials)."""
        self.hits = 0
        self.false_alarms = 0
        self._last_d = float("inf")
        self._rethink = True
        self.ended_because = ""
        """``"no_unexplored_space"`` or ``"patience"`` once the person ended the mission."""

    # ------------------------------------------------------------------ Operator protocol

    def reset(self, console: Console, rng: np.random.Generator) -> None:
        """Start of mission: an empty mental map; the person first decides which robot to
        drive (one M)."""
        self._rng = rng
        self._reset_state()
        grid = console.map_view()
        self.mental = MentalMap(grid.shape, console.view.cell_size_m)
        self._last_new_s = console.time_s
        # The person reads the console and decides which robot to drive first.
        self._action = ("choose", None)
        self._next_s = console.time_s + self._draw(self.timings.mental_s)

    def next_event_s(self) -> float:
        """Time of the person's next action (``inf`` while the driven robot is busy)."""
        return self._next_s

    def notify(self, console: Console) -> None:
        """When the driven robot stops: see whether it moved, then look and decide."""
        if self._stage != "wait" or self.active is None:
            return
        robot = self.active
        if not console.robot_idle(robot):
            return
        self._after_primitive(console, robot)
        self._decide(console, robot)

    def on_event(self, console: Console) -> None:
        """Carry out the action decided before (drive, tag, take a robot over, end)."""
        action, self._action = self._action, None
        self._next_s = float("inf")
        if action is None:
            return
        kind = action[0]
        if kind == "end":
            self._stage = "done"
            console.end_mission()
            return
        if kind == "choose":
            self._choose(console, action[1])
            return
        if kind == "decide":
            self._decide(console, int(action[1]))
            return
        robot = self.active
        if robot is None:  # pragma: no cover - actions on a robot always have one
            return
        if kind == "tag":
            cell = action[1]
            console.tag(robot, cell)
            self._sent, self._last_prim = Primitive.TAG, Primitive.TAG
            self._sent_from = self._pose(console, robot)
            self._stage = "wait"
            return
        if kind == "drive":
            meant = action[1]
            prim = meant
            if self._rng.random() < self.timings.drive_error_p:
                others = [p for p in _MOVES if p != meant]
                prim = others[int(self._rng.integers(len(others)))]
                self.slips += 1
                self._rethink = True
            console.drive(robot, prim)
            self._last_prim = meant
            self._sent = prim
            self._sent_from = self._pose(console, robot)
            self._stage = "wait"

    # ------------------------------------------------------------------ decisions

    def _choose(self, console: Console, robot: int | None) -> None:
        """Take ``robot`` over (default: pick one by the rule of the module docstring)."""
        best = robot
        if best is None:
            best, _ = self._best_robot(console, self._pick_distances(console))
        if best is None:
            self._end(console, "no_unexplored_space")
            return
        if best == self.active:
            self._decide(console, best)
            return
        console.take_control(best)
        self.active = best
        self.switches += 1
        self._last_prim = None
        self._rethink = True
        self._judged.clear()
        self._stage = "switching"
        self._action = ("decide", best)
        self._next_s = console.time_s + self._draw(self.timings.switch_s)

    def _decide(self, console: Console, robot: int) -> None:
        """The robot is idle and the person looks: plan the next action and schedule it."""
        now = console.time_s
        self._stage = "deciding"
        if self._needs_look(console, robot):
            prim, _ = self._plan(console, robot)
            turning = (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT)
            if not (
                prim in turning
                and prim == self._last_prim
                and self._pose(console, robot)[:2] == self._look_pose.get(robot, (-1, -1, -1))[:2]
            ):
                # While turning on the spot towards a goal the person glances, and reads the
                # frame once the turn is done.
                self._look(console, robot)
        if now - self._last_new_s >= self.timings.patience_s:
            self._end(console, "patience")
            return
        t = self.timings
        if self._tags:
            cell = self._tags.popleft()
            self._schedule(("tag", cell), now + self._draw(t.mental_s) + self._draw(t.keystroke_s))
            return
        prim, d_here = self._plan(console, robot)
        if prim is not None and d_here <= self.config.switch_margin_cells:
            best, best_d = robot, d_here  # no robot can be nearer by the margin
        else:
            pick = self._pick_distances(console)
            exclude = robot if prim is None else None
            best, best_d = self._best_robot(console, pick, exclude=exclude)
        if best is None:
            self._end(console, "no_unexplored_space")
            return
        if best != robot and (prim is None or best_d + self.config.switch_margin_cells < d_here):
            self._schedule(("choose", best), now + self._draw(t.mental_s))
            return
        if prim is None:  # pragma: no cover - excluded above: best is another robot
            self._end(console, "no_unexplored_space")
            return
        # Keystroke-level model heuristics (Card, Moran & Newell 1980, rules 2 and 4): the
        # commands that follow one plan form a cognitive unit and need one M; the person
        # thinks again (M) when the plan changes: the way to unexplored space got longer
        # (a new goal, or what the last frame showed), or after a bump or a slip. Going on
        # with the same primitive in the same plan is holding the stick: no new keystroke.
        rethink = self._rethink or d_here > self._last_d
        delay = 0.0
        if rethink or prim != self._last_prim or not self.config.hold_to_repeat:
            delay = self._draw(t.keystroke_s)
        if rethink:
            delay += self._draw(t.mental_s)
        self._rethink = False
        self._last_d = d_here
        self._schedule(("drive", prim), now + delay)

    def _schedule(self, action: tuple, at_s: float) -> None:
        self._action = action
        self._next_s = at_s
        self._stage = "acting"

    def _end(self, console: Console, why: str) -> None:
        self.ended_because = why
        self._schedule(("end",), console.time_s + self._draw(self.timings.mental_s))

    def _after_primitive(self, console: Console, robot: int) -> None:
        """What the person sees when the robot stops: did it move?"""
        before, sent = self._sent_from, self._sent
        self._sent = None
        if before is None or sent not in (Primitive.FORWARD, Primitive.BACKWARD):
            return
        now_pose = self._pose(console, robot)
        if now_pose[:2] != before[:2]:
            self._moved_since_look += 1
            return
        self.bumps += 1
        self._rethink = True
        dr, dc = HEADING_DELTAS[before[2]]
        sign = 1 if sent == Primitive.FORWARD else -1
        tr, tc = before[0] + sign * int(dr), before[1] + sign * int(dc)
        if not self._robot_at(console, tr, tc, exclude=robot):
            assert self.mental is not None
            self.mental.mark_blocked(tr, tc)

    # ------------------------------------------------------------------ looking

    def _needs_look(self, console: Console, robot: int) -> bool:
        pose = self._pose(console, robot)
        last = self._look_pose.get(robot)
        if last is None:
            return True
        if pose == last:
            return False
        if pose[2] != last[2] or self._moved_since_look >= self.config.look_every_cells:
            return True
        # About to decide on the cell in front, which the last frame did not show.
        mm = self.mental
        assert mm is not None
        dr, dc = HEADING_DELTAS[pose[2]]
        fr, fc = pose[0] + int(dr), pose[1] + int(dc)
        return 0 <= fr < mm.shape[0] and 0 <= fc < mm.shape[1] and not mm.seen[fr, fc]

    def _look(self, console: Console, robot: int) -> None:
        """Read the robot's camera frame: the mental map and the victims in view."""
        mm = self.mental
        assert mm is not None
        frame = console.camera(robot)
        self.looks += 1
        pose = self._pose(console, robot)
        self._look_pose[robot] = pose
        self._moved_since_look = 0
        version = mm.version
        new = mm.add_frame(frame, self.config)
        # The cell in front is always seen (the bottom rows of the frame show it); with no
        # surface drawn there it is judged impassable (nothing to drive on).
        dr, dc = HEADING_DELTAS[pose[2]]
        fr, fc = pose[0] + int(dr), pose[1] + int(dc)
        if 0 <= fr < mm.shape[0] and 0 <= fc < mm.shape[1] and not mm.seen[fr, fc]:
            mm.mark_blocked(fr, fc)
            new += 1
        grid = console.map_view()
        visited = grid != CellClass.UNKNOWN
        fresh = int((visited & ~mm.seen).sum())
        if fresh:
            mm.seen |= visited
            mm.blocked &= ~visited
            mm.version += 1
        if new or fresh:
            self._last_new_s = console.time_s
        elif mm.version != version:
            pass
        self._recognise(console, robot, frame, grid)

    def _recognise(
        self, console: Console, robot: int, frame: CameraFrame, grid: np.ndarray
    ) -> None:
        cfg = self.config
        painted = frame.painted
        if painted is not None:
            rgb, xy, px = painted.rgb, painted.xy_m, painted.pixels
        else:
            rgb = frame.rgb.reshape(-1, 3)
            xy = frame.points_m[..., :2].reshape(-1, 2)
            px = np.ones(rgb.shape[0], dtype=np.int64)
        skin = skin_mask(to_ycrcb(rgb)) & np.isfinite(xy[:, 0])
        if not skin.any():
            return
        cs = self.mental.cell_size_m if self.mental is not None else 0.5
        pose = frame.pose
        cx, cy = (pose.col + 0.5) * cs, (pose.row + 0.5) * cs
        sx, sy, sp = xy[skin, 0], xy[skin, 1], px[skin]
        near = np.hypot(sx - cx, sy - cy) <= cfg.recognition_range_m
        if not near.any():
            return
        h, w = grid.shape
        rows = np.clip(np.floor(sy[near] / cs).astype(np.int64), 0, h - 1)
        cols = np.clip(np.floor(sx[near] / cs).astype(np.int64), 0, w - 1)
        counts = np.bincount(rows * w + cols, weights=sp[near], minlength=h * w)
        cand = np.flatnonzero(counts >= cfg.min_skin_pixels)
        # Strongest patches first; a patch next to one already judged is the same object.
        cand = cand[np.argsort(-counts[cand], kind="stable")]
        taken: list[tuple[int, int]] = []
        tagged = grid == CellClass.VICTIM
        t = self.timings
        for flat in cand:
            cell = (int(flat // w), int(flat % w))
            if any(max(abs(cell[0] - a), abs(cell[1] - b)) <= 1 for a, b in taken):
                continue
            taken.append(cell)
            r0, r1 = max(cell[0] - 1, 0), min(cell[0] + 2, h)
            c0, c1 = max(cell[1] - 1, 0), min(cell[1] + 2, w)
            if tagged[r0:r1, c0:c1].any() or any(
                max(abs(cell[0] - a), abs(cell[1] - b)) <= 1 for a, b in self._judged
            ):
                continue
            self._judged.add(cell)
            truth = console.looks_like_victim(cell)
            says = self._rng.random() < (t.hit_rate if truth else t.false_alarm_rate)
            if truth:
                self.judged_victims += 1
                self.hits += int(says)
            else:
                self.judged_others += 1
                self.false_alarms += int(says)
            if says:
                self._tags.append(cell)

    # ------------------------------------------------------------------ planning

    def _passable(self, console: Console) -> np.ndarray:
        mm = self.mental
        assert mm is not None
        return mm.seen & ~mm.blocked

    def _frontier(self, passable: np.ndarray) -> np.ndarray:
        mm = self.mental
        assert mm is not None
        unseen = np.pad(~mm.seen, 1, constant_values=False)
        h, w = mm.shape
        near = np.zeros((h, w), dtype=bool)
        for dr, dc in _ORTHO:
            near |= unseen[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
        return passable & near

    def _pick_distances(self, console: Console) -> np.ndarray:
        """Path cells from every cell to the nearest unexplored edge (robots ignored)."""
        assert self.mental is not None
        view = console.view
        passable = self._passable(console)
        # Robots on cells that do not look drivable (never looked through yet) count as
        # standing on drivable cells; only those cells change the map between two versions.
        off = ~passable[view.rows, view.cols]
        key = (self.mental.version, view.rows[off].tobytes(), view.cols[off].tobytes())
        if key != self._pick_key or self._pick_dist is None:
            passable[view.rows, view.cols] = True
            self._pick_dist = distance_map(self._frontier(passable), passable)
            self._pick_key = key
        return self._pick_dist

    def _best_robot(
        self, console: Console, dist: np.ndarray, *, exclude: int | None = None
    ) -> tuple[int | None, float]:
        """The robot nearest to unexplored space (the current one on a tie)."""
        view = console.view
        d = np.array(dist[view.rows, view.cols], dtype=float)
        if exclude is not None:
            d[exclude] = np.inf
        if not np.isfinite(d).any():
            return None, float("inf")
        best = int(np.argmin(d))
        if self.active is not None and self.active != exclude and d[self.active] <= d[best]:
            best = self.active
        return best, float(d[best])

    def _plan(self, console: Console, robot: int) -> tuple[Primitive | None, float]:
        """The next primitive of ``robot`` towards unexplored space, and the path length.

        The person commits to a path: it is followed while every cell left on it still looks
        drivable and free of robots and its end still borders unseen space; otherwise (or at
        its end) the person plans again, to the nearest unexplored edge.
        """
        mm = self.mental
        assert mm is not None
        r, c, h = self._pose(console, robot)
        step = self._follow(console, robot, r, c)
        if step is None:
            self._replan(console, robot, r, c)
            step = self._follow(console, robot, r, c)
            if step is None:
                return None, float("inf")
        nxt, d = step
        if nxt is not None:
            return primitive_towards(h, direction_to(r, c, nxt[0], nxt[1])), d
        # At the end of the path, on the edge of the unexplored: face an unseen neighbour.
        for k in (0, 1, 7, 2, 6, 3, 5, 4):  # the nearest heading first
            hd = (h + k) % 8
            dr, dc = HEADING_DELTAS[hd]
            tr, tc = r + int(dr), c + int(dc)
            if 0 <= tr < mm.shape[0] and 0 <= tc < mm.shape[1] and not mm.seen[tr, tc]:
                if k == 0:
                    if self._look_pose.get(robot) != (r, c, h):
                        return None, d  # look first (see _decide)
                    # Facing it and still unseen after a look: nothing to see there.
                    mm.mark_blocked(tr, tc)
                    return self._plan(console, robot)
                return primitive_towards(h, hd), d
        return None, d  # pragma: no cover - an edge cell has an unseen neighbour

    def _follow(
        self, console: Console, robot: int, r: int, c: int
    ) -> tuple[tuple[int, int] | None, float] | None:
        """``(next cell or None at the end, path length left)`` along the committed path, or
        ``None`` when there is no valid path from ``(r, c)``."""
        path = self._path if self._path_robot == robot else None
        if not path or (r, c) not in path:
            return None
        mm = self.mental
        assert mm is not None
        i = path.index((r, c))
        rest = path[i + 1 :]
        view = console.view
        occupied = {
            (int(view.rows[j]), int(view.cols[j])) for j in range(view.n_robots) if j != robot
        }
        for cell in rest:
            if not mm.seen[cell] or mm.blocked[cell] or cell in occupied:
                return None
        gr, gc = path[-1]
        if not any(
            0 <= gr + dr < mm.shape[0]
            and 0 <= gc + dc < mm.shape[1]
            and not mm.seen[gr + dr, gc + dc]
            for dr, dc in _ORTHO
        ):
            return None
        return (rest[0] if rest else None), self._path_d[i]

    def _replan(self, console: Console, robot: int, r: int, c: int) -> None:
        """Shortest path over the cells that look drivable to the nearest unexplored edge:
        first within ``plan_radius_cells`` of the robot (the part of the map a person scans
        around it), over the whole map when there is none there."""
        mm = self.mental
        assert mm is not None
        view = console.view
        passable = self._passable(console)
        others = np.arange(view.n_robots) != robot
        passable[view.rows[others], view.cols[others]] = False
        passable[r, c] = True
        frontier = self._frontier(passable)
        self.replans += 1
        self._path_robot = robot
        found = _nearest_path(passable, frontier, r, c, self.config.plan_radius_cells)
        if found is not None:
            self._path, self._path_d = found
            return
        dist = distance_map(frontier, passable)
        self._path, self._path_d = _descend(dist, passable, r, c)

    # ------------------------------------------------------------------ helpers

    def _draw(self, median_s: float) -> float:
        return self.timings.draw(median_s, self._rng)

    @staticmethod
    def _pose(console: Console, robot: int) -> tuple[int, int, int]:
        view = console.view
        return int(view.rows[robot]), int(view.cols[robot]), int(view.headings[robot])

    @staticmethod
    def _robot_at(console: Console, row: int, col: int, *, exclude: int) -> bool:
        view = console.view
        hit = (view.rows == row) & (view.cols == col)
        hit[exclude] = False
        return bool(hit.any())


_STEPS = tuple((dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0))


def _descend(
    dist: np.ndarray, passable: np.ndarray, r: int, c: int
) -> tuple[list[tuple[int, int]], list[float]]:
    """The path from ``(r, c)`` down ``dist`` to a source (no corner cutting, as in
    :func:`~usarteam.mapping.grid.distance_map`), with the distance left at each cell; an
    empty path when no source is reachable."""
    d = float(dist[r, c])
    if not np.isfinite(d):
        return [], []
    h, w = dist.shape
    path, left = [(r, c)], [d]
    while d > 0:
        best, best_d = None, d
        for dr, dc in _STEPS:
            tr, tc = r + dr, c + dc
            if not (0 <= tr < h and 0 <= tc < w) or not passable[tr, tc]:
                continue
            if dr and dc and not passable[r, tc] and not passable[tr, c]:
                continue
            v = float(dist[tr, tc])
            if v < best_d:
                best, best_d = (tr, tc), v
        if best is None:  # pragma: no cover - a finite distance always descends
            break
        r, c = best
        d = best_d
        path.append(best)
        left.append(d)
    return path, left


_SQRT2 = float(np.sqrt(2.0))


def _nearest_path(
    passable: np.ndarray, goal: np.ndarray, r: int, c: int, radius: int
) -> tuple[list[tuple[int, int]], list[float]] | None:
    """Dijkstra from ``(r, c)`` to the nearest ``goal`` cell within ``radius`` cells (moves
    and corner rule of :func:`~usarteam.mapping.grid.distance_map`): the path and the
    distance left at each of its cells, or ``None`` when no goal is that near. Cheaper than
    a whole-map distance map when the goal is close, as it mostly is."""
    h, w = passable.shape
    if goal[r, c]:
        return [(r, c)], [0.0]
    best = {(r, c): 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap: list[tuple[float, int, int]] = [(0.0, r, c)]
    while heap:
        d, a, b = heapq.heappop(heap)
        if d > best.get((a, b), float("inf")):
            continue
        if goal[a, b]:
            path = [(a, b)]
            while path[-1] != (r, c):
                path.append(parent[path[-1]])
            path.reverse()
            return path, [d - best[cell] for cell in path]
        for dr, dc in _STEPS:
            ta, tb = a + dr, b + dc
            if abs(ta - r) > radius or abs(tb - c) > radius:
                continue
            if not (0 <= ta < h and 0 <= tb < w) or not passable[ta, tb]:
                continue
            if dr and dc and not passable[a, tb] and not passable[ta, b]:
                continue
            nd = d + (_SQRT2 if dr and dc else 1.0)
            if nd < best.get((ta, tb), float("inf")):
                best[(ta, tb)] = nd
                parent[(ta, tb)] = (a, b)
                heapq.heappush(heap, (nd, ta, tb))
    return None
