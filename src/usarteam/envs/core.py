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
from usarteam.envs import _kernels as kern
from usarteam.envs.render import frame_with_legend, map_picture
from usarteam.envs.rewards import (
    ExplorationReward,
    RewardFn,
    Transition,
    earns_bonus,
    exploration_reward,
)
from usarteam.mapping import TeamMap
from usarteam.mapping.grid import DIJKSTRA_TABLES, NEIGHBOURS_8, distance_map
from usarteam.mapping.team_map import Tag
from usarteam.perception.terrain import (
    TerrainClassifier,
    TerrainObservation,
    classify_terrain,
    terrain_classifier,
)
from usarteam.perception.victims import detect_victims
from usarteam.scene.cells import HEADING_DELTAS, CellClass
from usarteam.scene.render import victim_cells
from usarteam.scene.types import Scene
from usarteam.world import CameraFrame, StepResult, World, WorldConfig, jit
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
_HEADING_STEPS = [(int(dr), int(dc)) for dr, dc in HEADING_DELTAS]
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
_NO_WEIGHTS = np.zeros(5, dtype=np.float64)
_INT32 = np.dtype(np.int32)
_UINT8 = np.dtype(np.uint8)
_FRONTIER_CONFIG = FrontierConfig()
_EXCLUDE_VISITED = bool(_FRONTIER_CONFIG.exclude_visited)


TAG_RADIUS_CELLS = 1
"""A tag finds a victim whose body lies within this Chebyshev distance (cells) of the tagged
cell: the rule of ``usarteam.experiments.metrics.match_tags``."""


def _full(shape: int | tuple[int, ...], value: float, dtype: Any = np.float64) -> np.ndarray:
    """``np.full(shape, value, dtype)`` without its argument handling (half its cost on the
    few-element arrays a sim is built with)."""
    out = np.empty(shape, dtype)
    out.fill(value)
    return out


def _windows(a: np.ndarray, c: int) -> np.ndarray:
    """``numpy.lib.stride_tricks.sliding_window_view(a, (c, c), axis=(-2, -1))``: the
    read-only ``c x c`` windows of ``a``'s last two axes, ``[..., rows - c + 1, cols - c + 1,
    c, c]`` (the same view, without that function's argument handling)."""
    *lead, rows, cols = a.shape
    s_r, s_c = a.strides[-2:]
    return np.lib.stride_tricks.as_strided(
        a,
        (*lead, rows - c + 1, cols - c + 1, c, c),
        (*a.strides[:-2], s_r, s_c, s_r, s_c),
        writeable=False,
    )


def _victim_lookup(scene: Scene) -> np.ndarray:
    """``int64 [rows, cols]``: the victim a tag of each cell finds (nearest body), or -1.

    A cell within :data:`TAG_RADIUS_CELLS` (Chebyshev) of victims' bodies takes the nearest
    (ties: the first victim). Only the cells around the bodies are computed: every
    (victim, nearby cell) pair with its distance, sorted by cell, distance and victim."""
    h, w = scene.shape
    out = np.full((h, w), -1, dtype=np.int64)
    if not scene.victims:
        return out
    # victim_cells of each victim, [V, 2, 2]: the head on the pose cell, the feet one step
    # against the heading.
    pose = np.array([(v.row, v.col, v.heading) for v in scene.victims], dtype=np.int64)
    body = np.empty((len(pose), 2, 2), dtype=np.int64)
    body[:, 0] = pose[:, :2]
    body[:, 1] = pose[:, :2] - HEADING_DELTAS[pose[:, 2] % 8]
    rad = TAG_RADIUS_CELLS
    if jit.enabled():
        kern.victim_lookup_kernel(body, rad, out)
        return out
    span = np.arange(-rad, rad + 1)
    dr, dc = (a.ravel() for a in np.meshgrid(span, span, indexing="ij"))
    # Candidate cells around each body cell: [V, 2 * (2 rad + 1)^2].
    r = (body[:, :, None, 0] + dr).reshape(len(body), -1)
    c = (body[:, :, None, 1] + dc).reshape(len(body), -1)
    d = np.maximum(
        np.abs(r[:, :, None] - body[:, None, :, 0]), np.abs(c[:, :, None] - body[:, None, :, 1])
    ).min(axis=2)
    victim = np.broadcast_to(np.arange(len(body))[:, None], r.shape)
    ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    key, d, victim = (r * w + c)[ok], d[ok], victim[ok]
    order = np.lexsort((victim, d, key))
    key, victim = key[order], victim[order]
    first = np.r_[True, key[1:] != key[:-1]]
    out.ravel()[key[first]] = victim[first]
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
        self._build(
            scene,
            n_robots,
            world_config,
            crop_size=crop_size,
            victim_check_interval=victim_check_interval,
            reward_fn=reward_fn,
            mask_known_obstacles=mask_known_obstacles,
        )
        self.team_map = new_team_map(scene, self.n_robots)
        self.view = self._new_view()
        self._map_views()

    @classmethod
    def started(
        cls,
        scene: Scene,
        n_robots: int,
        world_config: WorldConfig,
        seed: int,
        **options: Any,
    ) -> RescueSim:
        """``RescueSim(scene, n_robots, world_config, **options)`` then ``reset(seed)``: the
        same sim, without seeding the world, placing the robots and building the team map
        twice.

        Args:
            scene: The scene.
            n_robots: Team size.
            world_config: Kinematics and sensors of the world.
            seed: The first mission's world seed (a non-negative int).
            **options: The constructor's keyword arguments.

        Raises:
            ValueError: Whatever the constructor or :meth:`reset` rejects.
        """
        sim = cls.__new__(cls)
        sim._build(scene, n_robots, world_config, world_seed=seed, **options)
        sim._start(sim.world._first_scans(), fresh=True)
        return sim

    def _build(
        self,
        scene: Scene,
        n_robots: int,
        world_config: WorldConfig,
        *,
        crop_size: int = 11,
        victim_check_interval: int = 0,
        reward_fn: RewardFn = exploration_reward,
        mask_known_obstacles: bool = False,
        world_seed: int = 0,
    ) -> None:
        """The constructor's work but the team map, its view and the map views."""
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
        shape = scene.shape  # (a property: read once)
        self._shape, self._cell_size_m = shape, scene.cell_size_m
        self.n_robots = int(n_robots)
        self.crop_size = int(crop_size)
        self.victim_check_interval = int(victim_check_interval)
        self.reward_fn = reward_fn
        self.mask_known_obstacles = bool(mask_known_obstacles)
        self.world = World(scene, self.n_robots, world_config, seed=world_seed)
        self.team_map: TeamMap
        self.view: TeamView
        """The team as a controller sees it (live: updated on every advance). With
        :attr:`last_result` and :attr:`last_terrain` it lets a
        :class:`~usarteam.control.base.TeamController` drive the env (``act`` / ``observe``)."""
        self.last_result: StepResult | None = None
        """The world's last :class:`StepResult` (the reset scan, then each advance's)."""
        self.last_terrain: TerrainObservation | None = None
        """The terrain classification of :attr:`last_result`'s scans."""
        self._pad = self.crop_size // 2
        # Which victim (index) a tag of each cell finds (:attr:`_victim_at`): built on first
        # use (an episode without a tag never needs it).
        self._victim_grid: np.ndarray | None = None
        n, c = self.n_robots, self.crop_size
        self._obs: dict[str, np.ndarray] = {
            "neighbours": np.zeros((n, N_DIRECTIONS), dtype=np.int64),
            "robots_adjacent": np.zeros((n, N_DIRECTIONS), dtype=np.int8),
            "direction": _full(n, NO_DIRECTION, np.int64),
            "heading": np.zeros(n, dtype=np.int64),
            "local_map": np.zeros((n, LOCAL_CHANNELS, c, c), dtype=np.uint8),
            "victim_confidence": np.zeros((n, 1), dtype=np.float32),
            "action_mask": _full((n, N_ACTIONS), 1, np.int8),
            "busy": np.zeros(n, dtype=np.int64),
        }
        # Cells each robot's last scan classified that the team map had not known before.
        self._new_cells = np.zeros(n, dtype=np.int64)
        # What each robot saw when it was last commanded (the reward's "before" facts).
        self._cmd = {
            "direction": _full(n, NO_DIRECTION, np.int64),
            "heading": np.zeros(n, dtype=np.int64),
            "row": np.zeros(n, dtype=np.int64),
            "col": np.zeros(n, dtype=np.int64),
            "front_blocked": np.zeros(n, dtype=bool),
            "cost": np.zeros(n, dtype=np.float64),
            "cost_to": np.zeros(n, dtype=np.float64),
            "start_s": np.zeros(n, dtype=np.float64),
        }
        # Cells on which each robot has earned its avoidance / turning bonus (paid once).
        self._bonus_used = np.zeros((n, *shape), dtype=bool)
        # Victims found by a tag so far (a second tag of one victim earns no find).
        self._found = np.zeros(len(scene.victims), dtype=bool)
        # Primitives each robot has completed (paces the camera-based victim checks).
        self._n_done = np.zeros(n, dtype=np.int64)
        self._reachable = True
        self._frontier = np.zeros(shape, dtype=bool)
        self._passable = np.zeros(shape, dtype=bool)
        self._plan_merged: np.ndarray | None = None  # the merged map the plan was made on
        self._plan_version = 0
        # The plan's copy of the merged map and the map version it was taken at (a version
        # the map still has means no call could have changed the grid since).
        self._plan_map_version = -1
        # Each robot's next cell on the plan, the plan version and the cell it was found from.
        self._next_cell = np.zeros((n, 2), dtype=np.int64)
        self._next_from = _full((n, 2), -1, np.int64)
        self._next_at = _full(n, -1, np.int64)
        self._accessible_cells = np.asarray(scene.accessible, dtype=bool).ravel().nonzero()[0]
        self._coverage = 0.0
        # (map, its version, coverage) a reset's visits left (start_kernel's count; every map
        # call raises the version).
        self._visited_coverage: tuple[TeamMap | None, int, float] = (None, -1, 0.0)
        self._raw_frontier = self._frontier
        # The plan's inputs, written in place by the kernels (their own arrays).
        self._traversable = np.zeros(shape, dtype=bool)
        self._cost = _full(shape, 1.0)
        self._dist = _full(shape, np.inf)
        # The plan padded by one cell (unreachable, impassable) for the numpy path's neighbour
        # lookups (built on its first use).
        self._dist_pad: np.ndarray | None = None
        self._pass_pad: np.ndarray | None = None
        self._pads_stale = False
        # The numpy path's padded work layers of the observations (built on its first use).
        self._layers: np.ndarray | None = None
        self._faced = np.zeros(0, dtype=bool)
        self._had_candidates = True  # first observation writes the candidate layers
        # The plan's copy of the merged map (valid after the first plan); scratch of the
        # robots' cells for the passable mask.
        self._plan_copy = np.zeros(shape, dtype=np.uint8)
        self._plan_valid = False
        self._occ_scratch = np.zeros(shape, dtype=bool)
        self._n_found = 0
        # Live read-only views (the world and the map write their state in place).
        w = self.world
        self._w_rows, self._w_cols, self._w_heads = w.rows, w.cols, w.headings
        self._w_env_collisions = w.env_collisions
        # Direct references to the command context (set_state writes them in place).
        cmd = self._cmd
        self._c_direction, self._c_heading = cmd["direction"], cmd["heading"]
        self._c_row, self._c_col = cmd["row"], cmd["col"]
        self._c_front, self._c_cost, self._c_cost_to = (
            cmd["front_blocked"],
            cmd["cost"],
            cmd["cost_to"],
        )
        self._c_start = cmd["start_s"]
        # The eight in the kernels' argument order (command context: direction .. start).
        self._ctx8 = (
            self._c_direction,
            self._c_heading,
            self._c_row,
            self._c_col,
            self._c_front,
            self._c_cost,
            self._c_cost_to,
            self._c_start,
        )
        self._outcome: dict[str, np.ndarray] | None = None  # see bind()
        # The default reward's weights, scored in the transitions kernel (same arithmetic).
        self._exploration_weights: np.ndarray | None = None
        if type(reward_fn) is ExplorationReward:
            rf = reward_fn
            self._exploration_weights = np.array(
                [rf.new_cell, rf.per_second, rf.collision, rf.victim_found, rf.false_tag],
                dtype=np.float64,
            )
        # The fused step (step_team): the default reward, no camera checks, exact INS, no
        # event log; its kernels' arguments are built on first use.
        cfg = self.world.config
        self._fusable = (
            self._exploration_weights is not None
            and self.victim_check_interval == 0
            and not (cfg.ins_xy_noise_m > 0 or cfg.ins_heading_noise_rad > 0)
            and not cfg.record_events
        )
        # The fused step's scratch arrays (made with its first arguments: _fused_scratch).
        self._step_flags: np.ndarray
        self._cmd_robots: np.ndarray
        self._cmd_prims: np.ndarray
        self._cmd_ticks: np.ndarray
        self._step_rewards: np.ndarray
        self._no_outcome: dict[str, np.ndarray]

    def _fused_scratch(self) -> None:
        """The fused step's scratch arrays, made on its first use (the env's single-robot
        step and the numpy path never need them)."""
        n = self.n_robots
        # Per completed robot: entered unvisited, tag found a new victim / one found before,
        # new tag, new victim cell, faced unvisited; and the rewards (map_step_kernel's).
        self._step_flags = np.zeros((6, n), dtype=bool)
        # The robots command_step_kernel commanded, their primitives and durations (ticks).
        self._cmd_robots = np.zeros(n, dtype=np.int64)
        self._cmd_prims = np.zeros(n, dtype=np.int64)
        self._cmd_ticks = np.zeros(n, dtype=np.int64)
        self._step_rewards = np.zeros(n, dtype=np.float64)
        self._no_outcome = {
            "reward": np.zeros(n, dtype=np.float64),
            "busy": np.zeros(n, dtype=bool),
            "primitive": np.zeros(n, dtype=np.int64),
            "collided": np.zeros(n, dtype=bool),
            "duration_s": np.zeros(n, dtype=np.float64),
            "new_cells": np.zeros(n, dtype=np.int64),
        }

    @property
    def _explorer(self) -> NearestFrontierExplorer:
        """The nearest-frontier explorer whose plan and end rule the sim keeps (its default
        config; made on first use)."""
        explorer = self.__dict__.get("_explorer_obj")
        if explorer is None:
            explorer = self._explorer_obj = NearestFrontierExplorer(_FRONTIER_CONFIG)
        return explorer

    @property
    def _victim_at(self) -> np.ndarray:
        """``int64 [rows, cols]``: which victim (index) a tag of each cell finds: the nearest
        victim whose body (head or feet cell) lies within :data:`TAG_RADIUS_CELLS` (the
        mission metrics' rule), else -1 (:func:`_victim_lookup`, built on first use)."""
        grid = self._victim_grid
        if grid is None:
            grid = self._victim_grid = _victim_lookup(self.scene)
        return grid

    def _map_views(self) -> None:
        tm = self.team_map
        self._merged_v, self._visited_v = tm.merged, tm.visited_any
        self._fused: tuple | None = None  # the fused step's arguments (new map: rebuilt)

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
        self._start(self.world.reset(seed=seed))

    def _start(self, first: StepResult, *, fresh: bool = False) -> None:
        """:meth:`reset` after the world's: a new team map, then the first scans ingested.
        ``fresh``: the sim was just built (its episode state already holds the values a
        reset writes)."""
        self.team_map = new_team_map(self.scene, self.n_robots)
        self.view = self._new_view()
        self._map_views()
        self._plan_valid = False
        self._n_found = 0
        if not fresh:
            for v in self._cmd.values():
                v[...] = 0
            self._cmd["direction"][...] = NO_DIRECTION
            self._bonus_used[...] = False
            self._n_done[...] = 0
            self._found[...] = False
            self._obs["busy"][...] = 0
            self._obs["action_mask"][...] = 1
        self._had_candidates = True
        if self.victim_check_interval == 0 and jit.enabled() and self._start_fused(first):
            return
        w = self.world
        self._ingest(first, w.env_collisions.copy())
        self.team_map.mark_visited(first.robots, w.rows[first.robots], w.cols[first.robots])
        self._check_victims(first.robots)
        self._observe(first.robots)

    def _start_fused(self, first: StepResult) -> bool:
        """:meth:`_start`'s ingest, plan, visits and observations (no camera checks) with
        :func:`~usarteam.envs._kernels.start_kernel`: the same results in one call after the
        terrain classification. ``False`` (nothing done but the classification) where the
        kernel does not apply: the caller then runs the step-by-step path."""
        tm = self.team_map
        terrain = classify_terrain(
            first.scan, self._shape, self._cell_size_m, n_robots=self.n_robots
        )
        if not (
            terrain.robot.dtype == terrain.row.dtype == terrain.col.dtype == np.int32
            and terrain.cls.dtype == np.uint8
        ):
            return False
        robots = first.robots
        obs = self._obs
        faced = np.empty(robots.size, dtype=bool)
        state, calls, known, raw_frontier, dist, reachable, known_after = kern.start_kernel(
            robots,
            first.primitives,
            first.collided,
            terrain.robot,
            terrain.row,
            terrain.col,
            terrain.cls,
            *tm.kernel_update_flags(),
            self._w_rows,
            self._w_cols,
            self._w_heads,
            self._w_env_collisions,
            *tm.kernel_grids(),
            self._merged_v,
            self._visited_v,
            tm.tagged,
            tm.candidate_conf,
            *self._plan_kernel_args(),
            *(obs[k] for k in _OBS_KEYS),
            faced,
        )
        if state == 1:  # out of range: the step-by-step path raises as the map does
            return False
        tm.kernel_updated(calls, len(terrain) > 0, [], 0)
        self.last_result, self.last_terrain = first, terrain
        self.view.time_s = first.time_s
        # _refresh_plan's bookkeeping of a first plan (state 2: the scipy distance map).
        self._plan_valid = True
        self._adopt_plan(True, True, state == 2, known, raw_frontier, dist, reachable)
        cells = self._accessible_cells
        if state == 2:  # the visits and observations in Python
            w = self.world
            tm.mark_visited(robots, w.rows[robots], w.cols[robots])
            self._observe(robots)
        else:
            tm.kernel_updated(1, False, [], 0)  # (mark_visited's call)
            self._faced = faced
            # The coverage after the visits, while this map stays at this version.
            self._visited_coverage = (
                tm,
                tm.version,
                float(known_after / cells.size) if cells.size else 0.0,
            )
        return True

    def _ingest(self, result: StepResult, env_before: np.ndarray) -> None:
        """The mission loop's map update (:func:`usarteam.control.mission.fold_step`); counts
        each robot's newly known cells (cells its scan classified that the map had not known)."""
        tm = self.team_map
        # The plan's copy is the merged map before this update while the map's version is
        # the one the copy was taken at; otherwise (no plan yet at a reset, or the reset's
        # mark_visited after its plan) the kernel reads a copy of the map.
        kernels = jit.enabled()
        if kernels:
            copy_is_before = self._plan_valid and tm.version == self._plan_map_version
            before = self._plan_copy if copy_is_before else tm.merged.copy()
        else:
            unknown_before = tm.merged == CellClass.UNKNOWN
        terrain, _ = fold_step(self.world, tm, result, env_before)
        if kernels:
            kern.new_cells_kernel(terrain.robot, terrain.row, terrain.col, before, self._new_cells)
        elif len(terrain):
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
        if not jit.enabled():
            self._observe_numpy(robots)
            return
        tm, obs = self.team_map, self._obs
        faced = np.empty(robots.size, dtype=bool)
        kern.observe_kernel(
            robots,
            self._w_rows,
            self._w_cols,
            self._w_heads,
            self._merged_v,
            self._visited_v,
            tm.candidate_conf,
            tm.tagged,
            self._dist,
            self._passable,
            _TURNED,
            NEIGHBOURS_8,
            _DELTA_DIR,
            self.mask_known_obstacles,
            obs["neighbours"],
            obs["robots_adjacent"],
            obs["direction"],
            obs["heading"],
            obs["local_map"],
            obs["victim_confidence"],
            obs["action_mask"],
            obs["busy"],
            faced,
        )
        self._faced = faced
        self._had_candidates = True  # the numpy path's layers are stale: rewrite them

    def _padded_layers(self) -> None:
        """The numpy path's padded work layers, reused every step; beyond the grid reads
        NON_CLIMBABLE (the world's walls), unvisited, no robot, no candidate."""
        pad = self._pad
        rows, cols = self.scene.shape
        self._layers = np.zeros((LOCAL_CHANNELS, rows + 2 * pad, cols + 2 * pad), np.uint8)
        self._layers[0] = CellClass.NON_CLIMBABLE
        self._conf = np.zeros((rows + 2 * pad, cols + 2 * pad), dtype=np.float32)
        inner = (slice(pad, pad + rows), slice(pad, pad + cols))
        self._inner = (*(self._layers[k][inner] for k in range(LOCAL_CHANNELS)), self._conf[inner])
        self._robot_cells: tuple[np.ndarray, np.ndarray] = (np.zeros(0, int), np.zeros(0, int))
        # Read-only windows of the padded layers: _windows[:, r, c] is the crop of (r, c).
        c = self.crop_size
        self._windows = _windows(self._layers, c)
        self._conf_windows = _windows(self._conf, c)

    def _observe_numpy(self, robots: np.ndarray) -> None:
        """:meth:`_observe`'s numpy reference (padded layers, windows, the cached plan)."""
        if self._layers is None:
            self._padded_layers()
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
        obs, w = self._obs, self.world
        r0, c0, h = int(self._w_rows[robot]), int(self._w_cols[robot]), int(self._w_heads[robot])
        self._c_direction[robot] = obs["direction"][robot]
        self._c_heading[robot] = h
        self._c_row[robot] = r0
        self._c_col[robot] = c0
        self._c_front[robot] = bool(
            obs["neighbours"][robot, 0] >= _NON_CLIMBABLE or obs["robots_adjacent"][robot, 0]
        )
        # Shaping potential: the frontier distance at command time, here and at the cell a
        # move drives to (one potential for both ends, so moves along the plan gain exactly
        # their path cost and no cycle pays).
        dist = self._dist
        self._c_cost[robot] = dist[r0, c0]
        cost_to = np.inf
        if primitive in (_FWD, _BWD):
            dr, dc = _HEADING_STEPS[h if primitive == _FWD else (h + 4) % 8]
            tr, tc = r0 + dr, c0 + dc
            rows, cols = dist.shape
            if 0 <= tr < rows and 0 <= tc < cols:
                cost_to = dist[tr, tc]
        self._c_cost_to[robot] = cost_to
        self._c_start[robot] = w.time_s
        obs["busy"][robot] = 1
        obs["action_mask"][robot] = BUSY_MASK
        w.command(robot, primitive, self._tag_target(robot) if primitive == _TAG else None)

    def command_many(self, robots: np.ndarray, primitives: np.ndarray) -> None:
        """:meth:`command` for each of ``robots`` (distinct idle ids, ascending) in one call:
        the same context, the same world commands in the same order
        (:meth:`World.command_many`; one by one where a TAG may aim at a candidate).

        Raises:
            ValueError: Whatever :meth:`World.command_many` rejects (nothing is started).
        """
        if robots.size == 0:
            return
        prims = np.asarray(primitives, dtype=np.int64)
        if not jit.enabled():
            for r, p in zip(robots.tolist(), prims.tolist(), strict=True):
                self.command(r, p)
            return
        obs = self._obs
        tagging = kern.command_kernel(
            robots,
            prims,
            self._w_rows,
            self._w_cols,
            self._w_heads,
            obs["direction"],
            obs["neighbours"],
            obs["robots_adjacent"],
            self._dist,
            self.world.time_s,
            HEADING_DELTAS,
            *self._ctx8,
            obs["busy"],
            obs["action_mask"],
            BUSY_MASK,
        )
        w = self.world
        if tagging and self.team_map.candidate_conf.any():
            # A TAG may aim at a candidate: command one by one, as command() does.
            for r, p in zip(robots.tolist(), prims.tolist(), strict=True):
                w.command(r, p, self._tag_target(r) if p == _TAG else None)
            return
        w.command_many(robots, prims)

    def bind(
        self, observations: dict[str, np.ndarray] | None, outcome: dict[str, np.ndarray] | None
    ) -> None:
        """Keep the stacked observations in ``observations`` (``{key: [n, ...]}`` arrays, e.g.
        one world's rows of a batch; the current values are copied in) and write each
        advance's per-robot outcome into ``outcome`` (``reward``, ``busy``, ``primitive``,
        ``collided``, ``duration_s``, ``new_cells``: ``[n]`` arrays; completed robots' values,
        the others busy with 0). ``None`` gives the sim private copies back / stops writing."""
        if observations is None:
            self._obs = {k: v.copy() for k, v in self._obs.items()}
        else:
            for k in _OBS_KEYS:
                if observations[k] is not self._obs[k]:
                    observations[k][...] = self._obs[k]
            self._obs = {k: observations[k] for k in _OBS_KEYS}
        self._outcome = outcome
        self._fused = None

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

    def step_team(self, actions: np.ndarray) -> float:
        """Command every idle robot with its entry of ``actions`` and advance the clock:
        :meth:`command_many` on the world's idle robots, then :meth:`advance`, with the same
        results (a batch world's step).

        With the kernels, the default reward, no camera checks, no INS noise and no event
        log, the step runs in a few kernel calls (``usarteam.envs._kernels``:
        ``command_step_kernel``, the world's advance and points, the terrain classification,
        ``map_step_kernel``) instead of about sixteen; otherwise it calls the two methods.

        Args:
            actions: ``int64 [n]`` one primitive per robot (C-contiguous; a busy robot's entry
                is ignored).

        Returns:
            The clock after the advance (s).

        Raises:
            ValueError: Whatever :meth:`command_many` rejects.
        """
        w = self.world
        if not (self._fusable and jit.enabled()):
            idle = w.idle_robots()
            self.command_many(idle, actions[idle])
            return self.advance().time_s
        fused = self._fused
        if fused is None:
            fused = self._fused = self._fused_args()
        m, state = kern.command_step_kernel(
            actions, self._dist, w.time_s, *fused[0], *w.command_kernel_args()
        )
        if m:
            robots = self._cmd_robots[:m]
            if state == 0:
                w.queue_completions(robots, self._cmd_ticks[:m])
            elif state == 1:
                # A TAG may aim at a candidate: command one by one, as command_many does.
                for r, p in zip(robots.tolist(), self._cmd_prims[:m].tolist(), strict=True):
                    w.command(r, p, self._tag_target(r) if p == _TAG else None)
            else:  # an invalid pair: raises the world's error
                w.command_many(robots.copy(), self._cmd_prims[:m].copy())
        return self._advance_fused(fused[1], fused[2], fused[3])

    def _plan_kernel_args(self) -> tuple:
        """The plan's and observations' arguments of ``start_kernel`` and
        ``map_step_kernel`` (from the plan's copy to ``mask_known_obstacles``)."""
        return (
            self._plan_copy,
            self._new_cells,
            float(self.team_map.config.climb_cost),
            self._accessible_cells,
            _EXCLUDE_VISITED,
            self._traversable,
            self._cost,
            self._frontier,
            self._passable,
            self._occ_scratch,
            *DIJKSTRA_TABLES,
            _TURNED,
            NEIGHBOURS_8,
            _DELTA_DIR,
            self.mask_known_obstacles,
        )

    def _fused_args(self) -> tuple[tuple, tuple, tuple, TerrainClassifier]:
        """The arguments of the fused step's kernels that stay put between steps (rebuilt
        after a reset, a restore, a bind or a numpy plan, which may replace arrays), and the
        grid's terrain classifier (the one :func:`classify_terrain` calls)."""
        if "_step_flags" not in self.__dict__:
            self._fused_scratch()
        obs, tm, w = self._obs, self.team_map, self.world
        out = self._outcome
        bound = out is not None
        if out is None:
            out = self._no_outcome
        obs8 = tuple(obs[k] for k in _OBS_KEYS)
        ctx8 = self._ctx8
        outs = (
            out["reward"],
            out["busy"],
            out["primitive"],
            out["collided"],
            out["duration_s"],
            out["new_cells"],
            bound,
        )
        cmd = (
            obs["direction"],
            obs["neighbours"],
            obs["robots_adjacent"],
            HEADING_DELTAS,
            *self._ctx8,
            obs["busy"],
            obs["action_mask"],
            BUSY_MASK,
            tm.candidate_conf,
            self._cmd_robots,
            self._cmd_prims,
            self._cmd_ticks,
        )
        step = (
            self._w_rows,
            self._w_cols,
            self._w_heads,
            self._w_env_collisions,
            w.tag_targets,
            self._n_done,
            *tm.kernel_grids(),
            self._merged_v,
            self._visited_v,
            tm.tagged,
            tm.candidate_conf,
            self._victim_at,
            self._found,
            *self._plan_kernel_args(),
            *obs8,
            *ctx8,
            self._bonus_used,
            self._exploration_weights,
            *outs,
            self._step_flags,
            self._step_rewards,
        )
        classifier = terrain_classifier(self._shape, self._cell_size_m)
        return cmd, step, (obs8, ctx8, outs), classifier

    def _adopt_plan(
        self,
        fresh: bool,
        replanned: bool,
        scipy: bool,
        known: int,
        raw_frontier: np.ndarray,
        dist: np.ndarray,
        reachable: bool,
    ) -> None:
        """:meth:`_refresh_plan`'s bookkeeping of a plan a fused kernel made on the map as
        it stands: a ``fresh`` frontier and known count, a ``replanned`` distance map
        (``scipy``: the kernel gave it up, computed here by ``distance_map``'s numpy path),
        the end rule."""
        self._plan_map_version = self.team_map.version
        if fresh:
            self._raw_frontier = raw_frontier
            cells = self._accessible_cells
            self._coverage = float(known / cells.size) if cells.size else 0.0
        if replanned:
            if scipy:
                dist = distance_map(self._frontier, self._passable, self._cost)
                reachable = kern.reachable_kernel(dist, self._w_rows, self._w_cols)
            self._dist = dist
            self._plan_version += 1
            self._pads_stale = True
        self._reachable = reachable

    def _advance_fused(self, static: tuple, tail: tuple, classifier: TerrainClassifier) -> float:
        """:meth:`advance` with the fused kernels (see :meth:`step_team`; ``classifier``:
        the grid's terrain classifier); the clock after."""
        w, tm = self.world, self.team_map
        env_before = self._w_env_collisions.copy()
        n_tags_before = len(w.tags)
        result = w.advance()
        if not self._plan_valid:
            return self._after_world(result, env_before, n_tags_before).time_s
        # A map call since the plan (mark_visited at a reset): the kernel compares the plan's
        # copy with the map and counts new cells on the map before this update, as
        # _after_world does then.
        stale = tm.version != self._plan_map_version
        before = self._merged_v.copy() if stale else self._plan_copy
        terrain = classifier.classify(result.scan, n_robots=self.n_robots)
        if terrain.robot.dtype != _INT32 or terrain.cls.dtype != _UINT8:
            return self._after_world(result, env_before, n_tags_before).time_s
        prims = result.primitives
        (
            state,
            calls,
            n_found,
            fresh,
            known,
            raw_frontier,
            replanned,
            dist,
            reachable,
        ) = kern.map_step_kernel(
            result.robots,
            prims,
            result.collided,
            result.time_s,
            env_before,
            terrain.robot,
            terrain.row,
            terrain.col,
            terrain.cls,
            *tm.kernel_update_flags(),
            self._raw_frontier,
            self._dist,
            before,
            stale,
            *static,
        )
        if state == 1:  # an entry out of range: the numpy path raises as the map does
            return self._after_world(result, env_before, n_tags_before).time_s
        k = prims.shape[0]
        flags = self._step_flags
        new_tags: list[Tag] = []
        n_victims = 0
        if len(w.tags) > n_tags_before:
            at = [i for i, p in enumerate(prims.tolist()) if p == _TAG]
            fresh_tag, victim_cell = flags[3].tolist(), flags[4].tolist()
            for tag, i in zip(w.tags[n_tags_before:], at, strict=True):
                if fresh_tag[i]:
                    new_tags.append(Tag(tag.row, tag.col, tag.robot))
                n_victims += victim_cell[i]
        tm.kernel_updated(calls, len(terrain) > 0, new_tags, n_victims)
        self._n_found += n_found
        self._adopt_plan(fresh, replanned, state == 2, known, raw_frontier, dist, reachable)
        if state == 2:  # (after the scipy distance map) the tail
            obs8, ctx8, outs = tail
            kern.tail_kernel(
                result.robots,
                prims,
                result.collided,
                flags[0, :k],
                result.time_s,
                self._w_rows,
                self._w_cols,
                self._w_heads,
                self._merged_v,
                self._visited_v,
                tm.candidate_conf,
                tm.tagged,
                self._dist,  # (the scipy distance map)
                self._passable,
                _TURNED,
                NEIGHBOURS_8,
                _DELTA_DIR,
                self.mask_known_obstacles,
                *obs8,
                flags[5, :k],
                *ctx8,
                self._bonus_used,
                self._new_cells,
                flags[1, :k],
                flags[2, :k],
                self._exploration_weights,
                self._step_rewards[:k],
                *outs,
            )
        self._faced = flags[5, :k]
        self._had_candidates = True  # the numpy path's layers are stale: rewrite them
        self.last_result, self.last_terrain = result, terrain
        self.view.time_s = result.time_s
        return result.time_s

    def advance(self) -> StepOutcome:
        """Advance the clock to the next completion(s); update map, observations, rewards."""
        if not jit.enabled():
            return self._advance_numpy()
        w = self.world
        env_before = self._w_env_collisions.copy()
        n_tags_before = len(w.tags)
        return self._after_world(w.advance(), env_before, n_tags_before)

    def _after_world(
        self, result: StepResult, env_before: np.ndarray, n_tags_before: int
    ) -> StepOutcome:
        """:meth:`advance` (kernels) after the world's advance: map, plan, observations,
        rewards."""
        w = self.world
        robots, prims, collided = result.robots, result.primitives, result.collided
        k = robots.size
        # Unvisited is judged on the map before this batch's visits are marked.
        entered = np.empty(k, dtype=bool)
        kern.entered_kernel(
            robots,
            prims,
            collided,
            self._w_rows,
            self._w_cols,
            self._visited_v,
            entered,
            self._n_done,
        )
        tag_new = np.zeros(k, dtype=bool)
        tag_before = np.zeros(k, dtype=bool)
        if len(w.tags) > n_tags_before:
            # The world appended this batch's tags in ascending robot order.
            at = {int(r): i for i, r in enumerate(robots.tolist())}
            for tag in w.tags[n_tags_before:]:
                victim = int(self._victim_at[tag.row, tag.col])
                new = victim >= 0 and not self._found[victim]
                i = at[tag.robot]
                tag_new[i], tag_before[i] = new, victim >= 0 and not new
                if victim >= 0:
                    if not self._found[victim]:
                        self._n_found += 1
                    self._found[victim] = True
        self._ingest(result, env_before)
        self._check_victims(robots)
        self._observe(robots)
        durations = np.empty(k, dtype=np.float64)
        along = np.empty(k, dtype=bool)
        progress = np.empty(k, dtype=np.float64)
        turn = np.empty(k, dtype=np.int64)
        used = np.empty(k, dtype=bool)
        rewards = np.empty(k, dtype=np.float64)
        weights = self._exploration_weights
        fast = weights is not None
        kern.transitions_kernel(
            robots,
            prims,
            collided,
            entered,
            self._faced,
            self._w_heads,
            result.time_s,
            *self._ctx8,
            self._bonus_used,
            self._new_cells,
            tag_new,
            tag_before,
            fast,
            weights if fast else _NO_WEIGHTS,
            durations,
            along,
            progress,
            turn,
            used,
            rewards,
        )
        if not fast:
            faced = self._faced
            for i, r in enumerate(robots.tolist()):
                rel = int(self._c_direction[r])
                p = int(prims[i])
                is_move = p in (_FWD, _BWD)
                rewards[i] = self.reward_fn(
                    Transition(
                        robot=r,
                        primitive=p,
                        duration_s=float(durations[i]),
                        heading_before=int(self._c_heading[r]),
                        heading_after=int(self._w_heads[r]),
                        desired_direction=rel,
                        collided=bool(collided[i]),
                        moved=is_move and not collided[i],
                        moved_in_desired_direction=bool(along[i]),
                        path_progress_cells=float(progress[i]),
                        turn_progress_steps=int(turn[i]),
                        entered_unvisited=bool(entered[i]),
                        front_blocked_before=bool(self._c_front[r]),
                        faced_unvisited=bool(faced[i]),
                        bonus_used=bool(used[i]),
                        tag_new_victim=bool(tag_new[i]),
                        tag_found_before=bool(tag_before[i]),
                        new_cells=int(self._new_cells[r]),
                    )
                )
        out = self._outcome
        if out is not None:
            kern.dense_kernel(
                robots,
                rewards,
                prims,
                collided,
                durations,
                self._new_cells,
                out["reward"],
                out["busy"],
                out["primitive"],
                out["collided"],
                out["duration_s"],
                out["new_cells"],
            )
        return StepOutcome(
            time_s=result.time_s,
            robots=robots,
            primitives=prims,
            collided=collided,
            durations_s=durations,
            rewards=rewards,
            new_cells=self._new_cells[robots],
        )

    def _write_outcome(self, o: StepOutcome) -> None:
        """:func:`usarteam.envs._kernels.dense_kernel`'s numpy reference."""
        out = self._outcome
        if out is None:
            return
        robots = o.robots
        for key, value, rest in (
            ("reward", o.rewards, 0.0),
            ("busy", False, True),
            ("primitive", o.primitives, -1),
            ("collided", o.collided, False),
            ("duration_s", o.durations_s, 0.0),
            ("new_cells", o.new_cells, 0),
        ):
            out[key][:] = rest
            out[key][robots] = value

    def _advance_numpy(self) -> StepOutcome:
        """:meth:`advance`'s numpy reference (a :class:`Transition` per robot, scored by
        ``reward_fn``, and ``earns_bonus``)."""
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
                if not self._found[victim]:
                    self._n_found += 1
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
        outcome = StepOutcome(
            time_s=result.time_s,
            robots=robots,
            primitives=prims,
            collided=collided,
            durations_s=durations,
            rewards=rewards,
            new_cells=self._new_cells[robots].copy(),
        )
        self._write_outcome(outcome)
        return outcome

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
        modify; :meth:`observation` gives copies). A batch binds them to its rows (:meth:`bind`)."""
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
        return self._n_found

    def coverage(self) -> float:
        """Fraction of the scene's accessible cells the team has observed (ground truth;
        :meth:`TeamMap.coverage`, kept up to date with the plan)."""
        tm = self.team_map
        if self._plan_valid and tm.version == self._plan_map_version:
            return self._coverage
        seen = self._visited_coverage
        if seen[0] is tm and seen[1] == tm.version:
            return seen[2]
        merged = tm.merged
        if not self._plan_valid or not np.array_equal(merged, self._plan_copy):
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
        self._n_found = int(self._found.sum())
        self._had_candidates = True  # rewrite the candidate layers on the next observation
        self._plan_valid = False
        self._refresh_plan()

    def _refresh_plan(self) -> None:
        """The frontier distance map: every robot's desired direction and the end rule.

        The nearest-frontier explorer's plan (its frontier mask, the known traversable cells
        plus the robots' own, the map's path costs), recomputed only when one of its inputs
        changed: the same map as a fresh computation, at a fraction of the cost (most clock
        advances change no cell's class).
        """
        w, tm = self.world, self.team_map
        merged = self._merged_v
        kernels = jit.enabled()
        if not self._plan_valid:
            self._plan_copy[...] = merged
            fresh = True
        elif tm.version == self._plan_map_version:
            fresh = False  # no call that may change the grid since the copy
        elif kernels:
            fresh = kern.sync_kernel(merged, self._plan_copy)
        else:
            fresh = not np.array_equal(merged, self._plan_copy)
            if fresh:
                self._plan_copy[...] = merged
        self._plan_valid = True
        self._plan_map_version = tm.version
        if fresh:
            self._raw_frontier = tm.frontiers()
            if kernels:
                # TeamMap.traversable / path_cost and the known fraction in one pass.
                known = kern.plan_inputs_kernel(
                    merged,
                    float(tm.config.climb_cost),
                    self._accessible_cells,
                    self._traversable,
                    self._cost,
                )
                cells = self._accessible_cells
                self._coverage = float(known / cells.size) if cells.size else 0.0
            else:
                self._traversable = tm.traversable()
                self._cost = tm.path_cost()
                self._fused = None  # (new arrays)
                self._coverage = self._known_fraction(merged)
        exclude = _EXCLUDE_VISITED
        if kernels:
            changed = kern.plan_masks_kernel(
                self._raw_frontier,
                self._visited_v,
                exclude,
                self._traversable,
                self._w_rows,
                self._w_cols,
                self._frontier,
                self._passable,
                self._occ_scratch,
            )
        else:
            frontier = self._raw_frontier.copy()
            if exclude:
                frontier &= ~tm.visited_any
            passable = self._traversable.copy()
            passable[w.rows, w.cols] = True
            changed = not np.array_equal(frontier, self._frontier) or not np.array_equal(
                passable, self._passable
            )
            self._frontier, self._passable = frontier, passable
            self._fused = None  # (new arrays)
        if fresh or changed:
            self._dist = distance_map(self._frontier, self._passable, self._cost)
            self._plan_version += 1
            self._pads_stale = True  # the numpy observations' padded copies
        if kernels:
            self._reachable = kern.reachable_kernel(self._dist, self._w_rows, self._w_cols)
        else:
            self._reachable = bool(np.isfinite(self._dist[w.rows, w.cols]).any())

    def _next_steps(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`usarteam.mapping.grid.next_steps_towards` on the current plan (the same
        cells), reading the padded copies of the distance map and passable mask."""
        if self._dist_pad is None:
            h, wd = self.scene.shape
            self._dist_pad = np.full((h + 2, wd + 2), np.inf)
            self._pass_pad = np.zeros((h + 2, wd + 2), dtype=bool)
            self._pads_stale = True
        if self._pads_stale:
            h, wd = self.scene.shape
            self._dist_pad[1 : h + 1, 1 : wd + 1] = self._dist
            self._pass_pad[1 : h + 1, 1 : wd + 1] = self._passable
            self._pads_stale = False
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
