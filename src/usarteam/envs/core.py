"""The simulation core shared by the Gymnasium and the PettingZoo env.

One :class:`RescueSim` runs the mission loop's pipeline (``usarteam.control.mission``):
``World.advance`` -> ``classify_terrain`` -> ``TeamMap.update`` / ``mark_visited``, keeps one
observation per robot (stacked arrays), scores each completed primitive with a reward
function, decides the mission's end with the nearest-frontier explorer's rule, and saves and
restores all of it as plain data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from usarteam.control.base import TeamView
from usarteam.control.frontier import FrontierConfig, NearestFrontierExplorer
from usarteam.control.mission import fold_step, new_team_map
from usarteam.control.rewards import heading_error
from usarteam.envs.render import frame_with_legend, map_picture
from usarteam.envs.rewards import RewardFn, Transition, earns_bonus, exploration_reward
from usarteam.mapping import TeamMap
from usarteam.mapping.grid import NEIGHBOURS_8, distance_map
from usarteam.perception.terrain import TerrainObservation
from usarteam.perception.victims import detect_victims
from usarteam.scene.cells import HEADING_DELTAS, CellClass
from usarteam.scene.render import victim_cells
from usarteam.scene.types import Scene
from usarteam.world import CameraFrame, StepResult, World, WorldConfig
from usarteam.world.types import Primitive

__all__ = [
    "NO_DIRECTION",
    "N_DIRECTIONS",
    "RescueSim",
    "StepOutcome",
    "observation_space",
]

N_DIRECTIONS = 8
"""Directions relative to the heading: ``k`` = ``k`` x 45 deg counter-clockwise from ahead."""
NO_DIRECTION = 8
"""The ``direction`` observation when no frontier is reachable."""
LOCAL_CHANNELS = 4
"""Channels of the ``local_map`` observation: class, visited, robots, victim candidates."""

_FWD = int(Primitive.FORWARD)
_BWD = int(Primitive.BACKWARD)
_TAG = int(Primitive.TAG)
_ROT_L = int(Primitive.ROTATE_LEFT)
_ROT_R = int(Primitive.ROTATE_RIGHT)
# Heading index of a (d_row, d_col) step, looked up as _DELTA_DIR[d_row + 1, d_col + 1].
_DIAG = (NEIGHBOURS_8[:, 0] != 0) & (NEIGHBOURS_8[:, 1] != 0)
_OPEN = int(CellClass.OPEN)
_CLIMBABLE = int(CellClass.CLIMBABLE)
_NON_CLIMBABLE = int(CellClass.NON_CLIMBABLE)
_MOVES = np.array([_FWD, _BWD])
# Heading-relative neighbour offsets per heading h: _TURNED_DR[h, k] is the row step of
# direction k (k x 45 deg counter-clockwise from ahead); the same for columns.
_TURNED = HEADING_DELTAS[(np.arange(8)[:, None] + np.arange(8)[None, :]) % 8]
_TURNED_DR = _TURNED[:, :, 0]
_TURNED_DC = _TURNED[:, :, 1]
_DELTA_DIR = np.full((3, 3), -1, dtype=np.int64)
for _h, (_dr, _dc) in enumerate(HEADING_DELTAS):
    _DELTA_DIR[_dr + 1, _dc + 1] = _h
_OBS_KEYS = (
    "neighbours",
    "robots_adjacent",
    "direction",
    "heading",
    "local_map",
    "victim_confidence",
    "action_mask",
    "busy",
)
N_ACTIONS = len(Primitive)
"""Size of the action space: the world's primitives."""
BUSY_MASK = np.zeros(N_ACTIONS, dtype=np.int8)
"""``action_mask`` of a busy agent: STANDBY only (its action is ignored until it is idle)."""
BUSY_MASK[int(Primitive.STANDBY)] = 1
BUSY_MASK.flags.writeable = False


TAG_RADIUS_CELLS = 1
"""A tag finds a victim whose body lies within this Chebyshev distance (cells) of the tagged
cell: the rule of ``usarteam.experiments.metrics.match_tags``."""


def _victim_lookup(scene: Scene) -> np.ndarray:
    """``int64 [rows, cols]``: the victim a tag of each cell finds (nearest body), or -1."""
    h, w = scene.shape
    best = np.full((h, w), np.iinfo(np.int64).max, dtype=np.int64)
    out = np.full((h, w), -1, dtype=np.int64)
    rr, cc = np.mgrid[0:h, 0:w]
    for i, v in enumerate(scene.victims):
        d = np.full((h, w), np.iinfo(np.int64).max, dtype=np.int64)
        for br, bc in victim_cells(v):
            d = np.minimum(d, np.maximum(np.abs(rr - br), np.abs(cc - bc)))
        closer = (d <= TAG_RADIUS_CELLS) & (d < best)
        out[closer] = i
        best[closer] = d[closer]
    return out


def observation_space(crop_size: int) -> spaces.Dict:
    """A fresh observation space of one robot (see the env docstrings for the fields)."""
    high = np.empty((LOCAL_CHANNELS, crop_size, crop_size), dtype=np.uint8)
    high[0] = max(CellClass)
    high[1:] = 1
    return spaces.Dict(
        {
            "neighbours": spaces.MultiDiscrete(np.full(N_DIRECTIONS, len(CellClass))),
            "robots_adjacent": spaces.MultiBinary(N_DIRECTIONS),
            "direction": spaces.Discrete(N_DIRECTIONS + 1),
            "heading": spaces.Discrete(N_DIRECTIONS),
            "local_map": spaces.Box(0, high, dtype=np.uint8),
            "victim_confidence": spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
            "action_mask": spaces.MultiBinary(N_ACTIONS),
            "busy": spaces.Discrete(2),
        }
    )


@dataclass(frozen=True)
class StepOutcome:
    """What one clock advance did, per completed robot."""

    time_s: float
    """Clock after the advance."""
    robots: np.ndarray
    """``int64 [k]`` robots that completed a primitive (ascending)."""
    primitives: np.ndarray
    """``int64 [k]`` what each completed."""
    collided: np.ndarray
    """``bool [k]``."""
    durations_s: np.ndarray
    """``float64 [k]`` how long each primitive ran."""
    rewards: np.ndarray
    """``float64 [k]`` the reward function's score of each."""
    new_cells: np.ndarray
    """``int64 [k]`` cells each one's scan newly classified."""


class RescueSim:
    """World, perception, team map, observations and rewards of one team on one scene.

    Args:
        scene: The scene.
        n_robots: Team size.
        world_config: Kinematics and sensors of the world.
        crop_size: Side of the ``local_map`` crop in cells (odd, >= 3).
        victim_check_interval: Render a robot's camera and look for victims at the start and
            after every ``k``-th primitive it completes; ``0`` never renders.
        reward_fn: Scores each completed primitive (default
            :data:`~usarteam.envs.rewards.exploration_reward`).

    Raises:
        ValueError: On a bad crop size or interval (and whatever the world rejects).
    """

    def __init__(
        self,
        scene: Scene,
        n_robots: int,
        world_config: WorldConfig,
        *,
        crop_size: int = 11,
        victim_check_interval: int = 0,
        reward_fn: RewardFn = exploration_reward,
        mask_known_obstacles: bool = False,
    ) -> None:
        if isinstance(crop_size, bool) or int(crop_size) != crop_size or crop_size < 3:
            raise ValueError(f"crop_size must be an odd int >= 3, got {crop_size!r}")
        if crop_size % 2 == 0:
            raise ValueError(f"crop_size must be odd (the robot is the centre), got {crop_size}")
        if int(victim_check_interval) != victim_check_interval or victim_check_interval < 0:
            raise ValueError(
                f"victim_check_interval must be an int >= 0 (0 = never), got "
                f"{victim_check_interval!r}"
            )
        self.scene = scene
        self.n_robots = int(n_robots)
        self.crop_size = int(crop_size)
        self.victim_check_interval = int(victim_check_interval)
        self.reward_fn = reward_fn
        self.mask_known_obstacles = bool(mask_known_obstacles)
        self.world = World(scene, self.n_robots, world_config, seed=0)
        self.team_map: TeamMap = new_team_map(scene, self.n_robots)
        self.view: TeamView = self._new_view()
        """The team as a controller sees it (live: updated on every advance). With
        :attr:`last_result` and :attr:`last_terrain` it lets a
        :class:`~usarteam.control.base.TeamController` drive the env (``act`` / ``observe``)."""
        self.last_result: StepResult | None = None
        """The world's last :class:`StepResult` (the reset scan, then each advance's)."""
        self.last_terrain: TerrainObservation | None = None
        """The terrain classification of :attr:`last_result`'s scans."""
        self._explorer = NearestFrontierExplorer(FrontierConfig())
        self._pad = self.crop_size // 2
        # Which victim (index) a tag of each cell finds: the nearest victim whose body (head or
        # feet cell) lies within TAG_RADIUS_CELLS (the mission metrics' rule), else -1.
        self._victim_at = _victim_lookup(scene)
        n, c = self.n_robots, self.crop_size
        self._obs: dict[str, np.ndarray] = {
            "neighbours": np.zeros((n, N_DIRECTIONS), dtype=np.int64),
            "robots_adjacent": np.zeros((n, N_DIRECTIONS), dtype=np.int8),
            "direction": np.full(n, NO_DIRECTION, dtype=np.int64),
            "heading": np.zeros(n, dtype=np.int64),
            "local_map": np.zeros((n, LOCAL_CHANNELS, c, c), dtype=np.uint8),
            "victim_confidence": np.zeros((n, 1), dtype=np.float32),
            "action_mask": np.ones((n, N_ACTIONS), dtype=np.int8),
            "busy": np.zeros(n, dtype=np.int64),
        }
        # Cells each robot's last scan classified that the team map had not known before.
        self._new_cells = np.zeros(n, dtype=np.int64)
        # What each robot saw when it was last commanded (the reward's "before" facts).
        self._cmd = {
            "direction": np.full(n, NO_DIRECTION, dtype=np.int64),
            "heading": np.zeros(n, dtype=np.int64),
            "row": np.zeros(n, dtype=np.int64),
            "col": np.zeros(n, dtype=np.int64),
            "front_blocked": np.zeros(n, dtype=bool),
            "cost": np.zeros(n, dtype=np.float64),
            "cost_to": np.zeros(n, dtype=np.float64),
            "start_s": np.zeros(n, dtype=np.float64),
        }
        # Cells on which each robot has earned its avoidance / turning bonus (paid once).
        self._bonus_used = np.zeros((n, *scene.shape), dtype=bool)
        # Victims found by a tag so far (a second tag of one victim earns no find).
        self._found = np.zeros(len(scene.victims), dtype=bool)
        # Primitives each robot has completed (paces the camera-based victim checks).
        self._n_done = np.zeros(n, dtype=np.int64)
        self._reachable = True
        self._frontier = np.zeros(scene.shape, dtype=bool)
        self._passable = np.zeros(scene.shape, dtype=bool)
        self._plan_merged: np.ndarray | None = None  # the merged map the plan was made on
        self._plan_version = 0
        # Each robot's next cell on the plan, the plan version and the cell it was found from.
        self._next_cell = np.zeros((n, 2), dtype=np.int64)
        self._next_from = np.full((n, 2), -1, dtype=np.int64)
        self._next_at = np.full(n, -1, dtype=np.int64)
        self._accessible_cells = np.flatnonzero(np.asarray(scene.accessible, dtype=bool))
        self._coverage = 0.0
        self._raw_frontier = self._traversable = self._frontier
        self._cost = np.ones(scene.shape)
        self._dist = np.full(scene.shape, np.inf)
        # The plan padded by one cell (unreachable, impassable) for the neighbour lookups.
        self._dist_pad = np.full((scene.shape[0] + 2, scene.shape[1] + 2), np.inf)
        self._pass_pad = np.zeros((scene.shape[0] + 2, scene.shape[1] + 2), dtype=bool)
        # Padded work layers of the observations, reused every step; beyond the grid reads
        # NON_CLIMBABLE (the world's walls), unvisited, no robot, no candidate.
        pad = self._pad
        rows, cols = scene.shape
        self._layers = np.zeros((LOCAL_CHANNELS, rows + 2 * pad, cols + 2 * pad), np.uint8)
        self._layers[0] = CellClass.NON_CLIMBABLE
        self._conf = np.zeros((rows + 2 * pad, cols + 2 * pad), dtype=np.float32)
        inner = (slice(pad, pad + rows), slice(pad, pad + cols))
        self._inner = (*(self._layers[k][inner] for k in range(LOCAL_CHANNELS)), self._conf[inner])
        self._robot_cells: tuple[np.ndarray, np.ndarray] = (np.zeros(0, int), np.zeros(0, int))
        # Read-only windows of the padded layers: _windows[:, r, c] is the crop of (r, c).
        c = self.crop_size
        self._windows = np.lib.stride_tricks.sliding_window_view(self._layers, (c, c), (1, 2))
        self._conf_windows = np.lib.stride_tricks.sliding_window_view(self._conf, (c, c))
        self._faced = np.zeros(0, dtype=bool)
        self._had_candidates = True  # first observation writes the candidate layers

    # ------------------------------------------------------------------ pipeline

    def _new_view(self) -> TeamView:
        w = self.world
        return TeamView(
            time_s=w.time_s,
            rows=w.rows,
            cols=w.cols,
            headings=w.headings,
            team_map=self.team_map,
            camera=w.render_camera,
            cell_size_m=float(self.scene.cell_size_m),
        )

    def reset(self, seed: int | np.random.Generator) -> None:
        """Start a mission: robots at their start poses, clock 0, empty map, first scans."""
        first = self.world.reset(seed=seed)
        self.team_map = new_team_map(self.scene, self.n_robots)
        self.view = self._new_view()
        self._plan_merged = None
        for v in self._cmd.values():
            v[...] = 0
        self._cmd["direction"][...] = NO_DIRECTION
        self._bonus_used[...] = False
        self._n_done[...] = 0
        self._found[...] = False
        self._obs["busy"][...] = 0
        self._obs["action_mask"][...] = 1
        self._had_candidates = True
        w = self.world
        self._ingest(first, w.env_collisions.copy())
        self.team_map.mark_visited(first.robots, w.rows[first.robots], w.cols[first.robots])
        self._check_victims(first.robots)
        self._observe(first.robots)

    def _ingest(self, result: StepResult, env_before: np.ndarray) -> None:
        """The mission loop's map update (:func:`usarteam.control.mission.fold_step`); counts
        each robot's newly known cells (cells its scan classified that the map had not known)."""
        unknown_before = self.team_map.merged == CellClass.UNKNOWN
        terrain, _ = fold_step(self.world, self.team_map, result, env_before)
        if len(terrain):
            fresh = unknown_before[terrain.row, terrain.col]
            self._new_cells[...] = np.bincount(terrain.robot[fresh], minlength=self.n_robots)
        else:
            self._new_cells[...] = 0
        self.last_result, self.last_terrain = result, terrain
        self.view.time_s = result.time_s
        self._refresh_plan()

    def _check_victims(self, robots: np.ndarray) -> None:
        """Every ``victim_check_interval``-th completion of a robot: render its camera, detect
        skin-coloured blobs and mark them as victim candidates on the team map."""
        k = self.victim_check_interval
        if k == 0:
            return
        due = robots[self._n_done[robots] % k == 0]
        for r in due:
            frame = self.world.render_camera(int(r))
            for cand in detect_victims(
                frame, cell_size_m=self.scene.cell_size_m, shape=self.scene.shape
            ):
                self.team_map.mark_candidate(cand.row, cand.col, cand.confidence)

    def _observe(self, robots: np.ndarray) -> None:
        """Recompute the stacked observations of ``robots`` from the current map (and
        whether the cell in front of each is known traversable and unvisited)."""
        if robots.size == 0:
            return
        w, tm, p = self.world, self.team_map, self._pad
        layers = self._layers
        cls_in, vis_in, _, cand_in, conf_in = self._inner
        cls_in[...] = tm.merged
        vis_in[...] = tm.visited_any
        rob = layers[2]
        rob[self._robot_cells] = 0
        self._robot_cells = (w.rows + p, w.cols + p)
        rob[self._robot_cells] = 1
        has_candidates = bool(tm.candidate_conf.any())
        if has_candidates or self._had_candidates:
            untagged = np.where(tm.tagged, 0.0, tm.candidate_conf)
            conf_in[...] = untagged
            cand_in[...] = untagged > 0
        self._had_candidates = has_candidates
        rows = w.rows[robots]
        cols = w.cols[robots]
        heads = w.headings[robots]
        nr = rows[:, None] + (_TURNED_DR[heads] + p)
        nc = cols[:, None] + (_TURNED_DC[heads] + p)
        obs = self._obs
        neighbours = layers[0][nr, nc]
        obs["neighbours"][robots] = neighbours
        adjacent = rob[nr, nc]
        obs["robots_adjacent"][robots] = adjacent
        # Crops: windows of the padded layers whose corner is the robot's cell.
        obs["local_map"][robots] = self._windows[:, rows, cols].transpose(1, 0, 2, 3)
        # A robot that neither moved nor saw the plan change keeps its next cell.
        keep = (
            (self._next_at[robots] == self._plan_version)
            & (self._next_from[robots, 0] == rows)
            & (self._next_from[robots, 1] == cols)
        )
        if keep.all():
            nxt_r, nxt_c = self._next_cell[robots, 0], self._next_cell[robots, 1]
        else:
            nxt_r, nxt_c = self._next_steps(rows, cols)
            self._next_at[robots] = self._plan_version
            self._next_from[robots, 0], self._next_from[robots, 1] = rows, cols
            self._next_cell[robots, 0], self._next_cell[robots, 1] = nxt_r, nxt_c
        step = (nxt_r != rows) | (nxt_c != cols)
        absolute = _DELTA_DIR[nxt_r - rows + 1, nxt_c - cols + 1]
        obs["direction"][robots] = np.where(step, (absolute - heads) % N_DIRECTIONS, NO_DIRECTION)
        obs["heading"][robots] = heads
        if has_candidates:
            obs["victim_confidence"][robots, 0] = self._conf_windows[rows, cols].max(axis=(1, 2))
        else:
            obs["victim_confidence"][robots, 0] = 0.0
        obs["busy"][robots] = 0
        mask = obs["action_mask"]
        mask[robots] = 1
        if self.mask_known_obstacles:
            # Ahead is neighbour 0, behind neighbour 4 (heading-relative).
            blocked = (neighbours[:, (0, 4)] >= _NON_CLIMBABLE) | (adjacent[:, (0, 4)] > 0)
            mask[robots[:, None], _MOVES] = ~blocked
        front = neighbours[:, 0]
        self._faced = ((front == _OPEN) | (front == _CLIMBABLE)) & (
            layers[1][nr[:, 0], nc[:, 0]] == 0
        )

    def command(self, robot: int, primitive: int) -> None:
        """Start ``primitive`` on the idle ``robot`` and remember what it saw (for the reward)."""
        obs, cmd, w = self._obs, self._cmd, self.world
        cmd["direction"][robot] = obs["direction"][robot]
        cmd["heading"][robot] = w.headings[robot]
        cmd["row"][robot] = w.rows[robot]
        cmd["col"][robot] = w.cols[robot]
        cmd["front_blocked"][robot] = bool(
            obs["neighbours"][robot, 0] >= CellClass.NON_CLIMBABLE
            or obs["robots_adjacent"][robot, 0]
        )
        # Shaping potential: the frontier distance at command time, here and at the cell a
        # move drives to (one potential for both ends, so moves along the plan gain exactly
        # their path cost and no cycle pays).
        r0, c0 = int(w.rows[robot]), int(w.cols[robot])
        cmd["cost"][robot] = self._dist[r0, c0]
        cmd["cost_to"][robot] = np.inf
        if primitive in (_FWD, _BWD):
            h = int(w.headings[robot]) if primitive == _FWD else (int(w.headings[robot]) + 4) % 8
            tr, tc = r0 + int(HEADING_DELTAS[h, 0]), c0 + int(HEADING_DELTAS[h, 1])
            rows, cols = self.scene.shape
            if 0 <= tr < rows and 0 <= tc < cols:
                cmd["cost_to"][robot] = self._dist[tr, tc]
        cmd["start_s"][robot] = w.time_s
        obs["busy"][robot] = 1
        obs["action_mask"][robot] = BUSY_MASK
        w.command(robot, primitive, self._tag_target(robot) if primitive == _TAG else None)

    def _tag_target(self, robot: int) -> tuple[int, int] | None:
        """TAG's cell: the most confident untagged victim candidate in the robot's crop, or
        (none there) the cell in front (``None``: the world's default)."""
        tm = self.team_map
        if not tm.candidate_conf.any():
            return None
        p = self._pad
        h, wd = self.scene.shape
        r, c = int(self.world.rows[robot]), int(self.world.cols[robot])
        r0, r1, c0, c1 = max(r - p, 0), min(r + p + 1, h), max(c - p, 0), min(c + p + 1, wd)
        conf = np.where(tm.tagged[r0:r1, c0:c1], 0.0, tm.candidate_conf[r0:r1, c0:c1])
        k = int(np.argmax(conf))
        if conf.flat[k] <= 0:
            return None
        dr, dc = divmod(k, c1 - c0)
        return r0 + dr, c0 + dc

    def advance(self) -> StepOutcome:
        """Advance the clock to the next completion(s); update map, observations, rewards."""
        w = self.world
        env_before = w.env_collisions.copy()
        result = w.advance()
        robots, prims, collided = result.robots, result.primitives, result.collided
        is_move = (prims == _FWD) | (prims == _BWD)
        moved_mask = is_move & ~collided
        # Unvisited is judged on the map before this batch's visits are marked.
        fresh = ~self.team_map.visited_any[w.rows[robots], w.cols[robots]] & moved_mask
        # The world appended this batch's tags in ascending robot order: the map records them.
        n_tags = int(np.count_nonzero(prims == _TAG))
        tag_outcome: dict[int, tuple[bool, bool]] = {}
        for tag in w.tags[len(w.tags) - n_tags :] if n_tags else []:
            victim = int(self._victim_at[tag.row, tag.col])
            new = victim >= 0 and not self._found[victim]
            tag_outcome[tag.robot] = (new, victim >= 0 and not new)
            if victim >= 0:
                self._found[victim] = True
        self._ingest(result, env_before)
        self._n_done[robots] += 1
        self._check_victims(robots)
        self._observe(robots)
        cmd = self._cmd
        durations = result.time_s - cmd["start_s"][robots]
        faced = self._faced
        rewards = np.empty(robots.size, dtype=np.float64)
        for i, r in enumerate(robots):
            r = int(r)
            p = int(prims[i])
            r0, c0 = int(cmd["row"][r]), int(cmd["col"][r])
            h0, h1 = int(cmd["heading"][r]), int(w.headings[r])
            rel = int(cmd["direction"][r])
            desired = None if rel == NO_DIRECTION else (h0 + rel) % N_DIRECTIONS
            along = (
                is_move[i] and desired is not None and (h0 + (4 if p == _BWD else 0)) % 8 == desired
            )
            before, after = float(cmd["cost"][r]), float(cmd["cost_to"][r])
            progress = 0.0
            if moved_mask[i] and np.isfinite(before) and np.isfinite(after):
                progress = before - after
            turn = 0
            if desired is not None and p in (_ROT_L, _ROT_R):
                turn = heading_error(h0, desired) - heading_error(h1, desired)
            t = Transition(
                robot=r,
                primitive=p,
                duration_s=float(durations[i]),
                heading_before=h0,
                heading_after=h1,
                desired_direction=rel,
                collided=bool(collided[i]),
                moved=bool(moved_mask[i]),
                moved_in_desired_direction=bool(along),
                path_progress_cells=float(progress),
                turn_progress_steps=int(turn),
                entered_unvisited=bool(fresh[i]),
                front_blocked_before=bool(cmd["front_blocked"][r]),
                faced_unvisited=bool(faced[i]),
                bonus_used=bool(self._bonus_used[r, r0, c0]),
                tag_new_victim=tag_outcome.get(r, (False, False))[0],
                tag_found_before=tag_outcome.get(r, (False, False))[1],
                new_cells=int(self._new_cells[r]),
            )
            rewards[i] = self.reward_fn(t)
            if earns_bonus(t):
                self._bonus_used[r, r0, c0] = True
        return StepOutcome(
            time_s=result.time_s,
            robots=robots,
            primitives=prims,
            collided=collided,
            durations_s=durations,
            rewards=rewards,
            new_cells=self._new_cells[robots].copy(),
        )

    # ------------------------------------------------------------------ views

    @property
    def mission_over(self) -> bool:
        """No robot can reach a frontier (the nearest-frontier explorer's end rule)."""
        return not self._reachable

    def observation(self, robot: int) -> dict[str, Any]:
        """A fresh observation dict of ``robot`` (copies: nothing is shared between calls)."""
        obs = self._obs
        return {
            "neighbours": obs["neighbours"][robot].copy(),
            "robots_adjacent": obs["robots_adjacent"][robot].copy(),
            "direction": int(obs["direction"][robot]),
            "heading": int(obs["heading"][robot]),
            "local_map": obs["local_map"][robot].copy(),
            "victim_confidence": obs["victim_confidence"][robot].copy(),
            "action_mask": obs["action_mask"][robot].copy(),
            "busy": int(obs["busy"][robot]),
        }

    def stacked_observations(self) -> dict[str, np.ndarray]:
        """Every robot's observation stacked, ``{key: [n, ...]}``: the live buffers (do not
        modify; :meth:`observation` gives copies). The batched env copies them."""
        return self._obs

    def action_mask(self, robot: int) -> np.ndarray:
        """``int8 [6]`` the actions ``robot`` may take now (a copy; see the env docstrings)."""
        return self._obs["action_mask"][robot].copy()

    def is_busy(self, robot: int) -> bool:
        """Whether ``robot`` is executing a primitive (its next action would be ignored)."""
        return bool(self._obs["busy"][robot])

    def camera_info(self, robot: int) -> dict[str, Any]:
        """``robot``'s camera now as plain arrays (``info["camera"]``; costly: ~1 ms).

        ``{"rgb": uint8 [240, 320, 3], "depth_m": float32 [240, 320] (inf where nothing is
        hit)}``: plain numpy arrays, so that checkers can compare infos.
        """
        frame = self.world.render_camera(robot)
        return {"rgb": np.array(frame.rgb), "depth_m": np.array(frame.depth_m)}

    @property
    def victims_found(self) -> int:
        """Victims found by a tag so far (ground truth, for logging)."""
        return int(self._found.sum())

    def coverage(self) -> float:
        """Fraction of the scene's accessible cells the team has observed (ground truth;
        :meth:`TeamMap.coverage`, kept up to date with the plan)."""
        merged = self.team_map.merged
        if self._plan_merged is None or not np.array_equal(merged, self._plan_merged):
            return self._known_fraction(merged)
        return self._coverage

    def _known_fraction(self, merged: np.ndarray) -> float:
        cells = self._accessible_cells
        return (
            float(np.count_nonzero(merged.ravel().take(cells)) / cells.size) if cells.size else 0.0
        )

    def camera(self, robot: int) -> CameraFrame:
        """Render ``robot``'s camera now (costly: only on request)."""
        return self.world.render_camera(robot)

    def picture(
        self, scale_px: int = 12, *, victims: bool = False, legend: bool = True
    ) -> np.ndarray:
        """The merged map with trails, frontiers and robots (ids on them) as ``uint8 [H, W,
        3]`` (``usarteam.envs.render``); ``victims`` outlines the ground-truth victims,
        ``legend`` adds the palette panel on the right."""
        w = self.world
        truth = None
        if victims:
            truth = np.zeros(self.scene.shape, dtype=bool)
            h, wd = self.scene.shape
            for v in self.scene.victims:
                for r, c in victim_cells(v):
                    if 0 <= r < h and 0 <= c < wd:
                        truth[r, c] = True
        img = map_picture(
            self.team_map.merged,
            self.team_map.visited_any,
            self._frontier,
            w.rows,
            w.cols,
            w.headings,
            scale_px,
            victims=truth,
        )
        return frame_with_legend(img) if legend else img

    # ------------------------------------------------------------------ save / restore

    def get_state(self) -> dict[str, Any]:
        """World, map, observations and command context as plain data (copies)."""
        return {
            "world": self.world.get_state(),
            "map": self.team_map.get_state(),
            "obs": {k: v.copy() for k, v in self._obs.items()},
            "cmd": {k: v.copy() for k, v in self._cmd.items()},
            "bonus_used": self._bonus_used.copy(),
            "n_done": self._n_done.copy(),
            "found": self._found.copy(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s result; stepping on reproduces the original run."""
        self.world.set_state(state["world"])
        self.team_map.set_state(state["map"])
        w, v = self.world, self.view
        v.time_s, v.rows, v.cols, v.headings = w.time_s, w.rows, w.cols, w.headings
        self.last_result = self.last_terrain = None
        for k in _OBS_KEYS:
            self._obs[k][...] = np.asarray(state["obs"][k])
        for k, v in self._cmd.items():
            v[...] = np.asarray(state["cmd"][k])
        self._bonus_used[...] = np.asarray(state["bonus_used"])
        self._n_done[...] = np.asarray(state["n_done"])
        self._found[...] = np.asarray(state["found"])
        self._had_candidates = True  # rewrite the candidate layers on the next observation
        self._plan_merged = None
        self._refresh_plan()

    def _refresh_plan(self) -> None:
        """The frontier distance map: every robot's desired direction and the end rule.

        The nearest-frontier explorer's plan (its frontier mask, the known traversable cells
        plus the robots' own, the map's path costs), recomputed only when one of its inputs
        changed: the same map as a fresh computation, at a fraction of the cost (most clock
        advances change no cell's class).
        """
        w, tm = self.world, self.team_map
        merged = tm.merged
        fresh = self._plan_merged is None or not np.array_equal(merged, self._plan_merged)
        if fresh:
            self._plan_merged = merged.copy()
            self._raw_frontier = tm.frontiers()
            self._traversable = tm.traversable()
            self._cost = tm.path_cost()
            self._coverage = self._known_fraction(merged)
        frontier = self._raw_frontier.copy()
        if self._explorer.config.exclude_visited:
            frontier &= ~tm.visited_any
        passable = self._traversable.copy()
        passable[w.rows, w.cols] = True
        if (
            fresh
            or not np.array_equal(frontier, self._frontier)
            or not np.array_equal(passable, self._passable)
        ):
            self._dist = distance_map(frontier, passable, self._cost)
            self._plan_version += 1
            h, wd = self.scene.shape
            self._dist_pad[1 : h + 1, 1 : wd + 1] = self._dist
            self._pass_pad[1 : h + 1, 1 : wd + 1] = passable
        self._frontier, self._passable = frontier, passable
        self._reachable = bool(np.isfinite(self._dist[w.rows, w.cols]).any())

    def _next_steps(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`usarteam.mapping.grid.next_steps_towards` on the current plan (the same
        cells), reading the padded copies of the distance map and passable mask."""
        pd, pp = self._dist_pad, self._pass_pad
        r1, c1 = rows + 1, cols + 1
        nr = r1[:, None] + NEIGHBOURS_8[None, :, 0]
        nc = c1[:, None] + NEIGHBOURS_8[None, :, 1]
        cand = pd[nr, nc]
        # A diagonal may not cut the corner between two impassable cells.
        cut = ~(pp[r1[:, None], nc] | pp[nr, c1[:, None]]) & _DIAG
        cand[cut] = np.inf
        best = np.argmin(cand, axis=1)
        move = cand[np.arange(rows.size), best] < pd[r1, c1]
        return (
            np.where(move, rows + NEIGHBOURS_8[best, 0], rows),
            np.where(move, cols + NEIGHBOURS_8[best, 1], cols),
        )
