"""The fast 2.5D world: robots, primitives with durations, a discrete-event clock, collisions.

Robots stand on cell centres with one of 8 headings. A primitive started with
:meth:`World.command` takes a duration in simulated seconds (from speed and the terrain of the
target cell) and takes effect when it completes: :meth:`World.advance` jumps the clock to the
earliest completion, applies every primitive that completes at that tick (ascending robot id),
and returns the depth scans of those robots, computed in one vectorised call.

The clock counts integer ticks of ``WorldConfig.time_quantum_s``; durations are rounded to
whole ticks so that robots finishing together are batched exactly. A move succeeds only into a
ground-truth OPEN or CLIMBABLE cell (anything else, or off the grid, is an environment
collision) that no other robot occupies (a robot-robot collision).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from usarteam.scene.cells import HEADING_ANGLES_RAD, HEADING_DELTAS, CellClass
from usarteam.scene.types import Pose, Scene
from usarteam.world import jit
from usarteam.world.config import WorldConfig
from usarteam.world.sensors import (
    DepthSensors,
    NoiseTable,
    PaddedHeights,
    _lookup_kernel,
)
from usarteam.world.types import CameraFrame, DepthScan, Primitive, StepResult

_new_instance = object.__new__

_N_PRIMITIVES = len(Primitive)
_ROT_L = int(Primitive.ROTATE_LEFT)
_ROT_R = int(Primitive.ROTATE_RIGHT)
_FWD = int(Primitive.FORWARD)
_BWD = int(Primitive.BACKWARD)
_TAG = int(Primitive.TAG)
_STANDBY = int(Primitive.STANDBY)

_BLOCKED = 0
_DELTAS = np.ascontiguousarray(HEADING_DELTAS, dtype=np.int64)
_OPEN = 1
_CLIMB = 2
# Motion class of each uint8 cell class (OPEN, CLIMBABLE; anything else blocks).
_MOVE_OF_CLASS = np.zeros(256, dtype=np.int64)
_MOVE_OF_CLASS[int(CellClass.OPEN)] = _OPEN
_MOVE_OF_CLASS[int(CellClass.CLIMBABLE)] = _CLIMB


# World._config_tables per (id(config), cell_size_m, px_per_cell), with the config (which
# keeps its id valid while cached).
_DERIVED: dict[tuple, tuple] = {}


class WorldError(RuntimeError):
    """A command that the world's state does not allow (e.g. commanding a busy robot)."""


class RobotBusyError(WorldError):
    """The robot is still executing a primitive."""


class NoRobotBusyError(WorldError):
    """:meth:`World.advance` was called while no robot executes a primitive."""


@dataclass(frozen=True)
class Tag:
    """A victim tag placed by a robot; the world records tags but does not judge them."""

    robot: int
    row: int
    col: int
    time_s: float


def _as_generator(seed: Any) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)):
        if seed is not None and int(seed) < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        return np.random.default_rng(seed)
    raise ValueError(
        f"seed must be an int, a numpy Generator or None, got {seed!r} ({type(seed).__name__})"
    )


class World:
    """Robots on a :class:`~usarteam.scene.types.Scene`, advanced by a discrete-event clock.

    State (numpy arrays indexed by robot id; read-only views of the world's own arrays, so
    they stay live: a view taken once shows the current poses after every advance, reset and
    set_state; copy them to keep a snapshot): ``rows``, ``cols``, ``headings`` (``int64 [n]``),
    ``busy_until_s`` (``float64 [n]``), ``current`` (``int64 [n]``, the running
    :class:`Primitive` or ``-1`` when idle), ``collisions`` / ``robot_collisions`` /
    ``env_collisions`` (``int64 [n]``), ``time_s``; ``tags`` (list of :class:`Tag`).

    Example:
        >>> world = World(scene, 5, seed=0)
        >>> first = world.reset(seed=0)
        >>> for r in world.idle_robots():
        ...     world.command(r, Primitive.FORWARD)
        >>> step = world.advance()
    """

    def __init__(
        self,
        scene: Scene,
        n_robots: int,
        config: WorldConfig | None = None,
        *,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        """Place ``n_robots`` robots at ``scene.starts[:n_robots]`` with the clock at 0.

        The state is ready for :meth:`command` right away; :meth:`reset` additionally returns
        the initial depth scans.

        Args:
            scene: The scene to simulate.
            n_robots: Team size (at least 1, at most ``len(scene.starts)``).
            config: Kinematics, clock and sensors; ``WorldConfig()`` by default.
            seed: Seed or Generator of all the world's noise.

        Raises:
            ValueError: Too few start poses, a start pose off the grid, on a blocked cell or
                shared by two robots, or a bad seed.
        """
        if config is None:
            config = WorldConfig()
        if not isinstance(config, WorldConfig):
            raise ValueError(f"config must be a WorldConfig, got {config!r}")
        if isinstance(n_robots, bool) or int(n_robots) != n_robots or n_robots < 1:
            raise ValueError(f"n_robots must be a positive int, got {n_robots!r}")
        n_robots = int(n_robots)
        if len(scene.starts) < n_robots:
            raise ValueError(
                f"scene {scene.name!r} has {len(scene.starts)} start poses but n_robots="
                f"{n_robots}; generate the scene for at least {n_robots} robots or use fewer"
            )
        self.scene = scene
        self.config = config
        self.n_robots = n_robots
        n_rows, n_cols = scene.shape
        self._shape = (n_rows, n_cols)
        terrain = np.asarray(scene.terrain)
        if terrain.shape != (n_rows, n_cols):
            raise ValueError(f"scene.terrain has shape {terrain.shape}, expected 2-D grid")
        # Motion class per cell, padded by one blocked cell so that moves off the grid collide
        # without bounds checks.
        move = np.zeros((n_rows + 2, n_cols + 2), dtype=np.int64)  # (_BLOCKED is 0)
        if terrain.dtype == np.uint8:
            if jit.enabled() and terrain.flags.c_contiguous:  # (numpy's gather: twice)
                _move_grid_kernel(terrain, _MOVE_OF_CLASS, move)
            else:
                move[1:-1, 1:-1] = _MOVE_OF_CLASS[terrain]
        else:
            move[1:-1, 1:-1] = np.where(
                terrain == CellClass.OPEN,
                _OPEN,
                np.where(terrain == CellClass.CLIMBABLE, _CLIMB, 0),
            )
        self._move = move
        starts: tuple[Pose, ...] = tuple(scene.starts[:n_robots])
        seen: dict[tuple[int, int], int] = {}
        for i, p in enumerate(starts):
            if not (0 <= p.row < n_rows and 0 <= p.col < n_cols and 0 <= p.heading < 8):
                raise ValueError(
                    f"start pose {i} {p} is off the {n_rows}x{n_cols} grid or has a heading "
                    "outside 0..7"
                )
            if move[p.row + 1, p.col + 1] == _BLOCKED:
                raise ValueError(
                    f"start pose {i} {p} is on a cell of class "
                    f"{CellClass(int(terrain[p.row, p.col])).name}; starts must be traversable"
                )
            if (p.row, p.col) in seen:
                raise ValueError(
                    f"start poses {seen[(p.row, p.col)]} and {i} share cell ({p.row}, {p.col})"
                )
            seen[(p.row, p.col)] = i
        self._starts = starts
        q = config.time_quantum_s
        self._quantum_s = q
        cell = float(scene.cell_size_m)
        ppc = int(scene.px_per_cell)
        key = (id(config), cell, ppc)
        derived = _DERIVED.get(key)
        if derived is None or derived[0] is not config:
            if len(_DERIVED) >= 64:
                _DERIVED.clear()
            derived = _DERIVED[key] = (config, *self._config_tables(config, cell, ppc))
        (
            _,
            self._move_ticks,
            self._fixed_ticks,
            pad_px,
            self._camera_pad_px,
            self._ins_sigma,
            self._ins_noisy,
        ) = derived
        self._heights = PaddedHeights.from_scene(scene, pad_px)
        self._depth = DepthSensors(self._heights, config.depth)
        self._camera: Any = None  # built on first render
        self._seed_rng(_as_generator(seed))
        self._init_state()

    @staticmethod
    def _config_tables(config: WorldConfig, cell: float, ppc: int) -> tuple:
        """What follows from the config and the cell geometry alone (shared by the worlds of
        one config; nothing writes it): ``(move_ticks, fixed_ticks, pad_px, camera_pad_px,
        ins_sigma, ins_noisy)``."""
        q = config.time_quantum_s

        def ticks(duration_s: float) -> int:
            return max(1, round(duration_s / q))

        straight = cell / config.speed_m_s
        # move_ticks[diagonal, motion class of the target]; a blocked attempt costs the full
        # open-floor move (the robot drives until it bumps).
        move_ticks = np.array(
            [
                [
                    ticks(straight),
                    ticks(straight),
                    ticks(straight / config.climb_speed_factor),
                ],
                [
                    ticks(straight * math.sqrt(2)),
                    ticks(straight * math.sqrt(2)),
                    ticks(straight * math.sqrt(2) / config.climb_speed_factor),
                ],
            ],
            dtype=np.int64,
        )
        fixed_ticks = np.zeros(_N_PRIMITIVES, dtype=np.int64)
        fixed_ticks[_ROT_L] = ticks(config.turn_time_s)
        fixed_ticks[_ROT_R] = ticks(config.turn_time_s)
        fixed_ticks[_TAG] = ticks(config.tag_time_s)
        fixed_ticks[_STANDBY] = ticks(config.standby_time_s)
        # The depth sensors' heightmap is padded for their range only; the camera, which sees
        # farther, pads its own on first render (most worlds never render).
        pad_px = math.ceil(config.depth.range_m * ppc / cell) + 4
        reach_m = max(config.depth.range_m, config.camera.max_range_m * 1.5)
        camera_pad_px = math.ceil(reach_m * ppc / cell) + 4
        ins_sigma = np.array(
            [config.ins_xy_noise_m, config.ins_xy_noise_m, config.ins_heading_noise_rad]
        )
        ins_noisy = bool((ins_sigma > 0).any())
        return move_ticks, fixed_ticks, pad_px, camera_pad_px, ins_sigma, ins_noisy

    # ------------------------------------------------------------------ state

    def _seed_rng(self, rng: np.random.Generator) -> None:
        """Adopt ``rng``; draw the seed of the range-noise table from it and build the table."""
        self._rng = rng
        self._set_noise_seed(int(rng.integers(0, 2**63 - 1)))

    def _set_noise_seed(self, noise_seed: int) -> None:
        """Adopt the seed of the range-noise table; the table is drawn from it on first use
        (a world built and then re-seeded by ``reset(seed=...)`` draws one table, not two)."""
        self._noise_seed = noise_seed
        if not hasattr(self, "_noise_table"):
            self._noise_table: NoiseTable | None = None
            self._noise_of: int | None = None  # the seed the table was started from

    def _noise_lazy(self) -> NoiseTable | None:
        """The range-noise table of ``_noise_seed`` (2^18 normals by default), drawn as far
        as scans read it (:class:`~usarteam.world.sensors.NoiseTable`), restarted in place
        on a new seed; ``None`` without a table."""
        size = self.config.depth.noise_table_size
        if size <= 0:
            return None
        if self._noise_of != self._noise_seed:
            old = self._noise_table
            self._noise_table = NoiseTable(
                self._noise_seed, size, out=None if old is None else old.values
            )
            self._noise_of = self._noise_seed
        return self._noise_table

    def _init_state(self) -> None:
        n = self.n_robots
        if not hasattr(self, "_rows"):
            # Allocated once and then written in place, so that the read-only views handed
            # out (``rows``, ``cols``, ...) stay live across reset() and set_state().
            self._rows = np.zeros(n, dtype=np.int64)
            self._cols = np.zeros(n, dtype=np.int64)
            self._headings = np.zeros(n, dtype=np.int64)
            self._current = np.zeros(n, dtype=np.int64)
            self._until = np.zeros(n, dtype=np.int64)
            self._target = np.zeros((n, 2), dtype=np.int64)
            self._collisions = np.zeros(n, dtype=np.int64)
            self._robot_collisions = np.zeros(n, dtype=np.int64)
            self._env_collisions = np.zeros(n, dtype=np.int64)
        else:
            self._until[:] = 0
            self._target[:] = 0
            self._collisions[:] = 0
            self._robot_collisions[:] = 0
            self._env_collisions[:] = 0
        self._ins_err = np.zeros((n, 3), dtype=np.float64)
        self._rows[:] = [p.row for p in self._starts]
        self._cols[:] = [p.col for p in self._starts]
        self._headings[:] = [p.heading for p in self._starts]
        self._current[:] = -1
        self._refresh_derived()
        self._tick = 0
        self._events_heap: list[tuple[int, int]] = []
        self.tags: list[Tag] = []
        """Tags placed so far, in completion order."""
        self.events: list[tuple[float, int, int, bool, int, int, int]] = []
        """``(time_s, robot, primitive, collided, row, col, heading)`` per completed primitive
        (only with ``WorldConfig.record_events``)."""
        self.n_steps = 0
        """Primitives completed since the last reset (robot-primitive-steps)."""

    def _refresh_derived(self) -> None:
        """Rebuild what follows from the poses: occupancy grid, sensor pixels and origins."""
        n = self.n_robots
        occ = self._occ = np.empty(self._shape, dtype=np.int64)
        occ.fill(-1)
        if n <= 8:  # (a few robots: item writes cost a fraction of the fancy-index write)
            rows, cols = self._rows.tolist(), self._cols.tolist()
            for i, (r, c) in enumerate(zip(rows, cols, strict=True)):
                occ[r, c] = i
        else:
            occ[self._rows, self._cols] = np.arange(n)
        self._pix, self._origin = self._depth.origins(self._rows, self._cols)
        self._ids32 = np.arange(n, dtype=np.int32)

    def _ro(self, a: np.ndarray) -> np.ndarray:
        """A read-only view of the state array ``a``, made once and handed out again (the
        arrays are written in place, so the views stay live; properties are read often)."""
        views = self.__dict__.setdefault("_views", {})
        v = views.get(id(a))
        if v is None or v.base is not a:
            v = a.view()
            v.flags.writeable = False
            views[id(a)] = v
        return v

    @property
    def rows(self) -> np.ndarray:
        """``int64 [n]`` cell row of each robot."""
        return self._ro(self._rows)

    @property
    def cols(self) -> np.ndarray:
        """``int64 [n]`` cell col of each robot."""
        return self._ro(self._cols)

    @property
    def headings(self) -> np.ndarray:
        """``int64 [n]`` heading (0..7) of each robot."""
        return self._ro(self._headings)

    @property
    def current(self) -> np.ndarray:
        """``int64 [n]`` running :class:`Primitive` of each robot, ``-1`` when idle."""
        return self._ro(self._current)

    @property
    def tag_targets(self) -> np.ndarray:
        """``int64 [n, 2]`` the ``(row, col)`` each robot's last TAG aimed at (set when the
        TAG is commanded; :attr:`tags` records it on completion)."""
        return self._ro(self._target)

    @property
    def busy_until_s(self) -> np.ndarray:
        """``float64 [n]`` completion time of each robot's current (or last) primitive."""
        return self._until * self._quantum_s

    @property
    def collisions(self) -> np.ndarray:
        """``int64 [n]`` collisions of each robot (robot-robot plus environment)."""
        return self._ro(self._collisions)

    @property
    def robot_collisions(self) -> np.ndarray:
        """``int64 [n]`` collisions with another robot."""
        return self._ro(self._robot_collisions)

    @property
    def env_collisions(self) -> np.ndarray:
        """``int64 [n]`` collisions with non-traversable cells or the scene border."""
        return self._ro(self._env_collisions)

    @property
    def time_s(self) -> float:
        """The clock (simulated seconds)."""
        return self._tick * self._quantum_s

    @property
    def np_random(self) -> np.random.Generator:
        """The world's random generator (all sensor and INS noise)."""
        return self._rng

    @property
    def depth_sensors(self) -> DepthSensors:
        """The depth sensor tables (geometry, ``samples_per_robot``)."""
        return self._depth

    def pose(self, robot: int) -> Pose:
        """Ground-truth pose of ``robot`` on the cell grid."""
        r = self._check_robot(robot)
        return Pose(int(self._rows[r]), int(self._cols[r]), int(self._headings[r]))

    def idle_robots(self) -> np.ndarray:
        """``int64`` ids of the robots that are not executing a primitive, ascending."""
        return np.flatnonzero(self._current < 0)

    def busy_robots(self) -> np.ndarray:
        """``int64`` ids of the robots executing a primitive, ascending."""
        return np.flatnonzero(self._current >= 0)

    def reset(self, *, seed: int | np.random.Generator | None = None) -> StepResult:
        """Put every robot back at its start pose, clock 0, counters 0; scan all robots.

        Args:
            seed: If given, re-seed the world's generator (Gymnasium style); otherwise the
                generator continues.

        Returns:
            A :class:`StepResult` at time 0 with every robot, ``primitives`` all ``-1`` and
            the initial depth scans.
        """
        if seed is not None:
            self._seed_rng(_as_generator(seed))
        self._init_state()
        return self._first_scans()

    def _first_scans(self) -> StepResult:
        """The scans of :meth:`reset`'s result, of the world as it stands: a world just built
        with ``seed=s`` gives what ``reset(seed=s)`` would (the same generator state and poses).

        Returns:
            A :class:`StepResult` at the current clock's start with every robot, ``primitives``
            all ``-1`` and the depth scans of the current poses.
        """
        n = self.n_robots
        primitives = np.empty(n, dtype=np.int64)
        primitives.fill(-1)
        return StepResult(
            time_s=0.0,
            robots=np.arange(n, dtype=np.int64),
            primitives=primitives,
            collided=np.zeros(n, dtype=bool),
            scan=self._scan_rows(None),
        )

    # ------------------------------------------------------------------ commands

    def _check_robot(self, robot: Any) -> int:
        if isinstance(robot, bool) or not isinstance(robot, (int, np.integer)):
            raise ValueError(f"robot must be an int id, got {robot!r}")
        r = int(robot)
        if not 0 <= r < self.n_robots:
            raise ValueError(f"robot id {r} is out of range 0..{self.n_robots - 1}")
        return r

    @staticmethod
    def _check_primitive(primitive: Any) -> int:
        if isinstance(primitive, bool) or not isinstance(primitive, (int, np.integer)):
            raise ValueError(
                f"primitive must be a Primitive (0..{_N_PRIMITIVES - 1}), got {primitive!r}"
            )
        p = int(primitive)
        if not 0 <= p < _N_PRIMITIVES:
            raise ValueError(f"primitive must be a Primitive (0..{_N_PRIMITIVES - 1}), got {p}")
        return p

    def _move_target(self, robot: int, primitive: int) -> tuple[int, int, int, int]:
        h = int(self._headings[robot])
        dr, dc = int(HEADING_DELTAS[h, 0]), int(HEADING_DELTAS[h, 1])
        if primitive == _BWD:
            dr, dc = -dr, -dc
        return int(self._rows[robot]) + dr, int(self._cols[robot]) + dc, dr, dc

    def _duration_ticks(self, robot: int, primitive: int) -> int:
        if primitive in (_FWD, _BWD):
            tr, tc, dr, dc = self._move_target(robot, primitive)
            return int(self._move_ticks[int(dr != 0 and dc != 0), self._move[tr + 1, tc + 1]])
        return int(self._fixed_ticks[primitive])

    def duration_s(self, robot: int, primitive: Primitive | int) -> float:
        """Duration of ``primitive`` if ``robot`` started it now (rounded to the quantum).

        Moves take ``cell_size_m / speed_m_s`` (x sqrt(2) on diagonals), divided by
        ``climb_speed_factor`` into a climbable cell; a move into a blocked cell costs the
        open-floor attempt. Rotations, tags and standby take their configured times.
        """
        r = self._check_robot(robot)
        p = self._check_primitive(primitive)
        return self._duration_ticks(r, p) * self._quantum_s

    def _check_idle(self, r: int) -> None:
        if self._current[r] >= 0:
            raise RobotBusyError(
                f"robot {r} is busy with {Primitive(int(self._current[r])).name} until "
                f"{self._until[r] * self._quantum_s:.2f} s (now {self.time_s:.2f} s); command "
                "only robots from idle_robots()"
            )

    def command(
        self,
        robot: int,
        primitive: Primitive | int,
        target: tuple[int, int] | None = None,
    ) -> float:
        """Start ``primitive`` on the idle ``robot``.

        Args:
            robot: Robot id.
            primitive: The primitive to execute.
            target: ``(row, col)`` of the cell to tag; TAG only (default: the cell in front).

        Returns:
            The primitive's duration in seconds; it completes at ``time_s + duration``.

        Raises:
            ValueError: Bad robot id, primitive or target.
            RobotBusyError: The robot is still executing a primitive.
        """
        r = self._check_robot(robot)
        p = self._check_primitive(primitive)
        self._check_idle(r)
        if p == _TAG:
            if target is None:
                tr, tc, _, _ = self._move_target(r, _FWD)
            else:
                try:
                    tr, tc = (int(v) for v in target)
                except (TypeError, ValueError):
                    raise ValueError(f"TAG target must be (row, col), got {target!r}") from None
            if not (0 <= tr < self._shape[0] and 0 <= tc < self._shape[1]):
                raise ValueError(
                    f"TAG target ({tr}, {tc}) of robot {r} is off the {self._shape[0]}x"
                    f"{self._shape[1]} grid (default target: the cell in front of the robot)"
                )
            self._target[r, 0] = tr
            self._target[r, 1] = tc
        elif target is not None:
            raise ValueError(
                f"target is only for TAG, got target={target!r} with {Primitive(p).name}"
            )
        ticks = self._duration_ticks(r, p)
        self._current[r] = p
        until = self._tick + ticks
        self._until[r] = until
        heapq.heappush(self._events_heap, (until, r))
        return ticks * self._quantum_s

    def command_many(self, robots: np.ndarray, primitives: np.ndarray) -> np.ndarray:
        """Start one primitive on each of several idle robots, vectorised.

        Equivalent to :meth:`command` on each pair (TAG targets the cell in front), but all
        pairs are validated first: if any is invalid nothing is started.

        Args:
            robots: ``int [m]`` distinct idle robot ids.
            primitives: ``int [m]`` their primitives.

        Returns:
            ``float64 [m]`` durations in seconds.

        Raises:
            ValueError: Bad shapes, ids, primitives, repeated robots, or a TAG facing off the
                grid.
            RobotBusyError: One of the robots is busy.
        """
        if (
            type(robots) is np.ndarray
            and type(primitives) is np.ndarray
            and robots.dtype == primitives.dtype == np.int64
            and robots.ndim == primitives.ndim == 1
            and 0 < robots.shape[0] == primitives.shape[0]
            and jit.enabled()
        ):
            # The common call (idle_robots() and an int64 array): straight to the kernel.
            ticks = _command_kernel(robots, primitives, *self._command_args(), self._tick)
            if ticks.shape[0] == robots.shape[0]:
                heap = self._events_heap
                tick = self._tick
                for u, r in zip(ticks.tolist(), robots.tolist(), strict=True):
                    heapq.heappush(heap, (u + tick, r))
                return ticks * self._quantum_s
        robots = np.asarray(robots)
        primitives = np.asarray(primitives)
        if robots.shape != primitives.shape or robots.ndim != 1:
            raise ValueError(
                f"robots and primitives must be 1-D of one length, got shapes {robots.shape} "
                f"and {primitives.shape}"
            )
        m = robots.shape[0]
        if m == 0:
            return np.empty(0, dtype=np.float64)
        if robots.dtype.kind not in "iu" or primitives.dtype.kind not in "iu":
            raise ValueError(
                f"robots and primitives must be integer arrays, got dtypes {robots.dtype} "
                f"and {primitives.dtype}"
            )
        robots = robots.astype(np.int64, copy=False)
        prims = primitives.astype(np.int64, copy=False)
        if jit.enabled():
            ticks = _command_kernel(robots, prims, *self._command_args(), self._tick)
            if ticks.shape[0] == m:
                heap = self._events_heap
                for u, r in zip((ticks + self._tick).tolist(), robots.tolist(), strict=True):
                    heapq.heappush(heap, (u, r))
                return ticks * self._quantum_s
        bad = (robots < 0) | (robots >= self.n_robots)
        if bad.any():
            raise ValueError(
                f"robot id {int(robots[bad][0])} is out of range 0..{self.n_robots - 1}"
            )
        bad = (prims < 0) | (prims >= _N_PRIMITIVES)
        if bad.any():
            raise ValueError(
                f"primitive must be a Primitive (0..{_N_PRIMITIVES - 1}), got {int(prims[bad][0])}"
            )
        if np.unique(robots).shape[0] != m:
            raise ValueError(f"robots must be distinct, got {robots.tolist()}")
        busy = self._current[robots] >= 0
        if busy.any():
            r = int(robots[busy][0])
            self._check_idle(r)
        heads = self._headings[robots]
        delta = HEADING_DELTAS[heads]
        delta[prims == _BWD] *= -1
        tr = self._rows[robots] + delta[:, 0]
        tc = self._cols[robots] + delta[:, 1]
        ticks = self._fixed_ticks[prims]
        moving = (prims == _FWD) | (prims == _BWD)
        if moving.any():
            diag = (delta[:, 0] != 0) & (delta[:, 1] != 0)
            cls = self._move[tr + 1, tc + 1]
            ticks = np.where(moving, self._move_ticks[diag.astype(np.int64), cls], ticks)
        tagging = prims == _TAG
        if tagging.any():
            off = tagging & ((tr < 0) | (tr >= self._shape[0]) | (tc < 0) | (tc >= self._shape[1]))
            if off.any():
                i = int(np.flatnonzero(off)[0])
                raise ValueError(
                    f"TAG target ({int(tr[i])}, {int(tc[i])}) of robot {int(robots[i])} is off "
                    f"the {self._shape[0]}x{self._shape[1]} grid (the cell in front of it)"
                )
            self._target[robots[tagging], 0] = tr[tagging]
            self._target[robots[tagging], 1] = tc[tagging]
        self._current[robots] = prims
        until = ticks + self._tick
        self._until[robots] = until
        heap = self._events_heap
        for u, r in zip(until.tolist(), robots.tolist(), strict=True):
            heapq.heappush(heap, (u, r))
        return ticks * self._quantum_s

    def command_kernel_args(self) -> tuple:
        """The arguments of the compiled command step (``_command_kernel``) after the robots
        and primitives: the state arrays (written in place), the duration tables, the grid's
        size and the clock tick. A compiled caller that starts primitives with them queues
        their completions with :meth:`queue_completions`."""
        return (*self._command_args(), self._tick)

    def queue_completions(self, robots: np.ndarray, ticks: np.ndarray) -> None:
        """Queue the completions of the primitives ``_command_kernel`` started for ``robots``
        (``ticks``: their durations in clock ticks, as the kernel returned them), as
        :meth:`command_many` does."""
        heap = self._events_heap
        tick = self._tick
        for u, r in zip(ticks.tolist(), robots.tolist(), strict=True):
            heapq.heappush(heap, (u + tick, r))

    # ------------------------------------------------------------------ clock

    def next_completion_s(self) -> float:
        """Clock time of the next completion, or ``inf`` when no robot is busy."""
        if not self._events_heap:
            return float("inf")
        return self._events_heap[0][0] * self._quantum_s

    def advance_to(self, time_s: float) -> None:
        """Move the clock forward to ``time_s`` without completing any primitive.

        Used for events outside the world (an operator's decision) that fall between two
        completions. ``time_s`` is rounded down to the clock quantum.

        Raises:
            ValueError: ``time_s`` is in the past or after the next completion.
        """
        tick = int(np.floor(float(time_s) / self._quantum_s + 1e-9))
        if tick < self._tick:
            raise ValueError(
                f"advance_to({time_s!r}) is before the clock ({self.time_s:.2f} s): time only "
                "moves forward"
            )
        if self._events_heap and tick > self._events_heap[0][0]:
            raise ValueError(
                f"advance_to({time_s!r}) passes the next completion at "
                f"{self.next_completion_s():.2f} s: call advance() first"
            )
        self._tick = tick

    def advance(self) -> StepResult:
        """Jump the clock to the next completion and apply every primitive completing then.

        Completing robots are applied in ascending id: rotations turn; FORWARD / BACKWARD move
        to the neighbour cell unless it is non-traversable or off the grid, the diagonal cuts a
        corner between two non-traversable cells, or another robot stands there (positions at
        that moment, including robots that moved earlier in the batch) - then the robot stays
        and the collision is counted. TAG records a :class:`Tag`. STANDBY does nothing. The
        robots' depth scans are then taken in one vectorised call.

        Returns:
            The :class:`StepResult` of the completed robots.

        Raises:
            NoRobotBusyError: No robot is executing a primitive (command idle robots first).
        """
        heap = self._events_heap
        if not heap:
            raise NoRobotBusyError(
                f"advance() at {self.time_s:.2f} s with no robot busy: command idle robots "
                "(idle_robots()) first"
            )
        tick = heap[0][0]
        done = []
        while heap and heap[0][0] == tick:
            done.append(heapq.heappop(heap)[1])
        done.sort()
        self._tick = tick
        t_s = tick * self._quantum_s
        k = len(done)
        if jit.enabled():
            return self._advance_jit(done, t_s)
        rows, cols, heads, cur = self._rows, self._cols, self._headings, self._current
        move, occ = self._move, self._occ
        prims = np.empty(k, dtype=np.int64)
        collided = np.zeros(k, dtype=bool)
        for i, r in enumerate(done):
            p = int(cur[r])
            prims[i] = p
            cur[r] = -1
            if p == _ROT_L:
                heads[r] = (heads[r] + 1) % 8
            elif p == _ROT_R:
                heads[r] = (heads[r] + 7) % 8
            elif p in (_FWD, _BWD):
                r0, c0 = int(rows[r]), int(cols[r])
                tr, tc, dr, dc = self._move_target(r, p)
                env_blocked = move[tr + 1, tc + 1] == _BLOCKED or (
                    dr != 0
                    and dc != 0
                    and move[tr + 1, c0 + 1] == _BLOCKED
                    and move[r0 + 1, tc + 1] == _BLOCKED
                )
                if env_blocked:
                    collided[i] = True
                    self._env_collisions[r] += 1
                    self._collisions[r] += 1
                elif occ[tr, tc] >= 0:
                    collided[i] = True
                    self._robot_collisions[r] += 1
                    self._collisions[r] += 1
                else:
                    occ[r0, c0] = -1
                    occ[tr, tc] = r
                    rows[r] = tr
                    cols[r] = tc
                    pix, x, y, z = self._depth.origin_of(tr, tc)
                    self._pix[r] = pix
                    self._origin[r] = (x, y, z)
            elif p == _TAG:
                self.tags.append(Tag(r, int(self._target[r, 0]), int(self._target[r, 1]), t_s))
        robots = np.array(done, dtype=np.int64)
        if self.config.record_events:
            for i, r in enumerate(done):
                self.events.append(
                    (
                        t_s,
                        r,
                        int(prims[i]),
                        bool(collided[i]),
                        int(rows[r]),
                        int(cols[r]),
                        int(heads[r]),
                    )
                )
        self.n_steps += k
        return StepResult(
            time_s=t_s, robots=robots, primitives=prims, collided=collided, scan=self.scan(robots)
        )

    def _command_args(self) -> tuple:
        """The arguments of :func:`_command_kernel` between the pairs and the tick (the state
        arrays are allocated once and written in place)."""
        args = self.__dict__.get("_command_state")
        if args is None:
            args = self._command_state = (
                self._current,
                self._until,
                self._target,
                self._rows,
                self._cols,
                self._headings,
                self._move,
                self._move_ticks,
                self._fixed_ticks,
                _DELTAS,
                self._shape[0],
                self._shape[1],
            )
        return args

    def _kernel_state(self) -> tuple:
        """The arguments of :func:`_complete_kernel` after ``done``: the state arrays (written
        in place; rebuilt when a reset or restore replaced the derived ones) and geometry."""
        args = self.__dict__.get("_complete_args")
        if args is None or args[5] is not self._occ or args[6] is not self._pix:
            hgt, depth = self._heights, self._depth
            args = self._complete_args = (
                self._current,
                self._rows,
                self._cols,
                self._headings,
                self._move,
                self._occ,
                self._pix,
                self._origin,
                self._env_collisions,
                self._robot_collisions,
                self._collisions,
                _DELTAS,
                hgt.flat,
                hgt.px_per_cell,
                hgt.pad_px,
                hgt.width_px,
                float(depth._cell_m),
                float(depth._centre_m),
                float(depth._height_m),
            )
        return args

    def _advance_jit(self, done: list[int], t_s: float) -> StepResult:
        """:meth:`advance` after the completing robots are known, with the compiled kernels:
        the completion loop and the depth scans' visibility (cache) in one kernel call, the
        range noise's offset drawn from the generator, then the points in a second call (the
        same rules, draws and arithmetic as the step-by-step path)."""
        k = len(done)
        robots = np.array(done, dtype=np.int64)
        depth = self._depth
        prims, collided, n_tags, looked_up = _advance_kernel(
            robots, *self._kernel_state(), *depth.cache_args(k)
        )
        if n_tags:
            target = self._target
            for i, r in enumerate(done):
                if prims[i] == _TAG:
                    self.tags.append(Tag(r, int(target[r, 0]), int(target[r, 1]), t_s))
        if self.config.record_events:
            rows, cols, heads = self._rows, self._cols, self._headings
            for i, r in enumerate(done):
                self.events.append(
                    (
                        t_s,
                        r,
                        int(prims[i]),
                        bool(collided[i]),
                        int(rows[r]),
                        int(cols[r]),
                        int(heads[r]),
                    )
                )
        self.n_steps += k
        if self._ins_noisy:
            # A fresh INS reading per scanning robot (as scan() draws it); the points are
            # placed with it in numpy.
            err = self._rng.standard_normal((k, 3))
            err *= self._ins_sigma
            self._ins_err[robots] = err
            scan = depth.scan_from(
                self._pix.take(robots),
                self._origin.take(robots, axis=0),
                self._headings.take(robots),
                self._ids32.take(robots),
                self._rng,
                ins_error=err,
                noise_table=self._noise_lazy(),
                looked_up=looked_up,
            )
        else:
            scan = depth._scan_jit(
                robots,
                self._pix,
                self._origin,
                self._headings,
                self._ids32,
                self._rng,
                self._noise_lazy(),
                looked_up=looked_up,
            )
        # (The frozen dataclass's fields set in its dict directly: its __init__ sets each
        # through object.__setattr__, twice the cost, once a step.)
        out = _new_instance(StepResult)
        out.__dict__.update(
            time_s=t_s, robots=robots, primitives=prims, collided=collided, scan=scan
        )
        return out

    # ------------------------------------------------------------------ sensors

    def scan(self, robots: np.ndarray) -> DepthScan:
        """Depth scans of ``robots`` (ascending ids) at their current poses, in one call.

        Draws the range noise (and INS noise, if configured) from the world's generator.
        """
        return self._scan_rows(np.asarray(robots, dtype=np.int64))

    def _scan_rows(self, robots: np.ndarray | None) -> DepthScan:
        """:meth:`scan` of ``robots``, or of every robot in id order (``None``: the sensor
        state read in place, which the scan only reads)."""
        n = self.n_robots if robots is None else robots.shape[0]
        ins_error = None
        if self._ins_noisy:
            # A fresh INS reading per scanning robot; ins_pose() reports the same reading.
            err = self._rng.standard_normal((n, 3))
            err *= self._ins_sigma
            if robots is None:
                self._ins_err[...] = err
            else:
                self._ins_err[robots] = err
            ins_error = err
        if robots is None:
            pix, origin, heads, ids = self._pix, self._origin, self._headings, self._ids32
        else:
            pix, origin = self._pix.take(robots), self._origin.take(robots, axis=0)
            heads, ids = self._headings.take(robots), self._ids32.take(robots)
        return self._depth.scan_from(
            pix, origin, heads, ids, self._rng, ins_error=ins_error, noise_table=self._noise_lazy()
        )

    def ins_pose(self, robot: int) -> tuple[float, float, float]:
        """The INS reading of ``robot``: ``(x_m, y_m, heading_rad)``.

        ``x_m`` grows east (with col), ``y_m`` south (with row); ``heading_rad`` is
        counter-clockwise from east with north up (``HEADING_ANGLES_RAD``), so the forward
        direction in ``(x_m, y_m)`` is ``(cos a, -sin a)``. Exact unless the config sets INS
        noise: then the reading carries the Gaussian error drawn at the robot's last scan
        (each completed primitive, and reset), the same error that placed that scan's points,
        so poses and maps agree as with a real INS. Errors are independent between scans (no
        drift).
        """
        r = self._check_robot(robot)
        cell = float(self.scene.cell_size_m)
        x = (int(self._cols[r]) + 0.5) * cell + float(self._ins_err[r, 0])
        y = (int(self._rows[r]) + 0.5) * cell + float(self._ins_err[r, 1])
        a = float(HEADING_ANGLES_RAD[int(self._headings[r])]) + float(self._ins_err[r, 2])
        return x, y, a

    def _renderer(self) -> Any:
        if self._camera is None:
            from usarteam.world.camera import CameraRenderer

            heights = self._heights
            if heights.pad_px != self._camera_pad_px:
                heights = PaddedHeights.from_scene(self.scene, self._camera_pad_px)
            self._camera = CameraRenderer(heights, self.config.camera)
        return self._camera

    def render_view(self, row: int, col: int, heading: int) -> CameraFrame:
        """Render what a robot's camera would see from cell ``(row, col)`` facing ``heading``.

        For previews and operator tools; the robots' own frames come from
        :meth:`render_camera`. All robots are drawn.
        """
        n_rows, n_cols = self._shape
        if not (0 <= int(row) < n_rows and 0 <= int(col) < n_cols):
            raise ValueError(f"cell ({row}, {col}) is off the {n_rows}x{n_cols} grid")
        return self._renderer().render(
            int(row),
            int(col),
            int(heading) % 8,
            time_s=self.time_s,
            other_rows=self._rows,
            other_cols=self._cols,
        )

    def render_camera(self, robot: int) -> CameraFrame:
        """Render the forward RGB camera of ``robot`` (320x240 by default); never automatic."""
        r = self._check_robot(robot)
        self._renderer()
        others = np.flatnonzero(np.arange(self.n_robots) != r)
        return self._camera.render(
            int(self._rows[r]),
            int(self._cols[r]),
            int(self._headings[r]),
            robot=r,
            time_s=self.time_s,
            other_rows=self._rows[others],
            other_cols=self._cols[others],
        )

    # ------------------------------------------------------------------ save / restore

    def get_state(self) -> dict[str, Any]:
        """The world's mutable state as plain data (numpy arrays, ints, floats, dicts).

        Covers the robots' poses, running primitives and completion ticks, the event heap,
        collision counters, tags, recorded events, the clock and the random generator's
        ``bit_generator.state``; the scene and config are not included (restore into a world
        built on the same scene and config). No object is shared with the world: mutating the
        result does not change the world.

        Returns:
            A dict accepted by :meth:`set_state`.
        """
        heap = np.array(self._events_heap, dtype=np.int64).reshape(-1, 2)
        tags = np.array(
            [(t.robot, t.row, t.col, t.time_s) for t in self.tags], dtype=np.float64
        ).reshape(-1, 4)
        events = np.array(self.events, dtype=np.float64).reshape(-1, 7)
        return {
            "n_robots": self.n_robots,
            "rows": self._rows.copy(),
            "cols": self._cols.copy(),
            "headings": self._headings.copy(),
            "current": self._current.copy(),
            "until": self._until.copy(),
            "target": self._target.copy(),
            "collisions": self._collisions.copy(),
            "robot_collisions": self._robot_collisions.copy(),
            "env_collisions": self._env_collisions.copy(),
            "tick": int(self._tick),
            "events_heap": heap,
            "tags": tags,
            "events": events,
            "n_steps": int(self.n_steps),
            "rng_state": _copy_plain(self._rng.bit_generator.state),
            "noise_seed": int(self._noise_seed),
            "ins_err": self._ins_err.copy(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`; stepping on reproduces the original run.

        Raises:
            ValueError: The state is for another team size, or its random generator type
                differs from this world's.
        """
        n = self.n_robots
        if int(state["n_robots"]) != n:
            raise ValueError(
                f"state is for {state['n_robots']} robots but this world has {n}; build the "
                "world with the same scene and team size"
            )
        rng_state = state["rng_state"]
        kind = type(self._rng.bit_generator).__name__
        if rng_state.get("bit_generator") != kind:
            raise ValueError(
                f"state's generator is {rng_state.get('bit_generator')!r}, the world's is {kind!r}"
            )
        # In place: views handed out by the properties stay live.
        self._rows[:] = np.asarray(state["rows"], dtype=np.int64)
        self._cols[:] = np.asarray(state["cols"], dtype=np.int64)
        self._headings[:] = np.asarray(state["headings"], dtype=np.int64)
        self._current[:] = np.asarray(state["current"], dtype=np.int64)
        self._until[:] = np.asarray(state["until"], dtype=np.int64)
        self._target[:] = np.asarray(state["target"], dtype=np.int64).reshape(n, 2)
        self._collisions[:] = np.asarray(state["collisions"], dtype=np.int64)
        self._robot_collisions[:] = np.asarray(state["robot_collisions"], dtype=np.int64)
        self._env_collisions[:] = np.asarray(state["env_collisions"], dtype=np.int64)
        self._refresh_derived()
        self._tick = int(state["tick"])
        heap = [(int(t), int(r)) for t, r in np.asarray(state["events_heap"]).reshape(-1, 2)]
        heapq.heapify(heap)
        self._events_heap = heap
        self.tags = [
            Tag(int(r), int(row), int(col), float(t))
            for r, row, col, t in np.asarray(state["tags"]).reshape(-1, 4)
        ]
        self.events = [
            (float(e[0]), int(e[1]), int(e[2]), bool(e[3]), int(e[4]), int(e[5]), int(e[6]))
            for e in np.asarray(state["events"]).reshape(-1, 7)
        ]
        self.n_steps = int(state["n_steps"])
        self._rng.bit_generator.state = _copy_plain(rng_state)
        if "ins_err" in state:
            self._ins_err[:] = np.asarray(state["ins_err"], dtype=np.float64).reshape(n, 3)
        noise_seed = int(state.get("noise_seed", self._noise_seed))
        if noise_seed != self._noise_seed:
            self._set_noise_seed(noise_seed)


@jit.njit
def _move_grid_kernel(terrain: np.ndarray, move_of_class: np.ndarray, move: np.ndarray) -> None:
    """``move[1:-1, 1:-1] = move_of_class[terrain]``: the motion class of every cell of
    the ``uint8`` class grid ``terrain`` inside the padded grid ``move`` (its border left as
    it is)."""
    for i in range(terrain.shape[0]):
        for j in range(terrain.shape[1]):
            move[i + 1, j + 1] = move_of_class[terrain[i, j]]


@jit.njit
def _command_kernel(
    robots: np.ndarray,
    prims: np.ndarray,
    current: np.ndarray,
    until: np.ndarray,
    target: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    headings: np.ndarray,
    move: np.ndarray,
    move_ticks: np.ndarray,
    fixed_ticks: np.ndarray,
    deltas: np.ndarray,
    n_rows: int,
    n_cols: int,
    tick: int,
) -> np.ndarray:
    """:meth:`World.command_many` (numba) for valid input: the durations in ticks; returns an
    empty array, changing nothing, when any pair is invalid (the numpy path then raises its
    error)."""
    m = robots.shape[0]
    n = current.shape[0]
    bad = np.empty(0, np.int64)
    seen = np.zeros(n, np.bool_)
    for i in range(m):
        r = robots[i]
        if r < 0 or r >= n or prims[i] < 0 or prims[i] >= fixed_ticks.shape[0]:
            return bad
        if seen[r] or current[r] >= 0:
            return bad
        seen[r] = True
    ticks = np.empty(m, np.int64)
    tr = np.empty(m, np.int64)
    tc = np.empty(m, np.int64)
    for i in range(m):
        r = robots[i]
        p = prims[i]
        dr = deltas[headings[r], 0]
        dc = deltas[headings[r], 1]
        if p == 3:  # BACKWARD
            dr = -dr
            dc = -dc
        tr[i] = rows[r] + dr
        tc[i] = cols[r] + dc
        if p == 2 or p == 3:
            diag = 1 if (dr != 0 and dc != 0) else 0
            ticks[i] = move_ticks[diag, move[tr[i] + 1, tc[i] + 1]]
        else:
            ticks[i] = fixed_ticks[p]
        if p == 4 and (tr[i] < 0 or tr[i] >= n_rows or tc[i] < 0 or tc[i] >= n_cols):
            return bad
    for i in range(m):
        r = robots[i]
        if prims[i] == 4:
            target[r, 0] = tr[i]
            target[r, 1] = tc[i]
        current[r] = prims[i]
        until[r] = ticks[i] + tick
    return ticks


@jit.njit(inline=True)
def _complete_kernel(
    done: np.ndarray,
    current: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    headings: np.ndarray,
    move: np.ndarray,
    occ: np.ndarray,
    pix: np.ndarray,
    origin: np.ndarray,
    env_collisions: np.ndarray,
    robot_collisions: np.ndarray,
    collisions: np.ndarray,
    deltas: np.ndarray,
    heights_flat: np.ndarray,
    px_per_cell: int,
    pad_px: int,
    width_px: int,
    cell_m: float,
    centre_m: float,
    sensor_height_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The completion loop of :meth:`World.advance` (numba): the same rules, in ascending
    robot order, and the moved robots' sensor origins as ``DepthSensors.origin_of`` gives
    them. Returns ``(primitives, collided)``."""
    k = done.shape[0]
    prims = np.empty(k, np.int64)
    collided = np.zeros(k, np.bool_)
    c0p = px_per_cell // 2 + pad_px
    for i in range(k):
        r = done[i]
        p = current[r]
        prims[i] = p
        current[r] = -1
        if p == 0:
            headings[r] = (headings[r] + 1) % 8
        elif p == 1:
            headings[r] = (headings[r] + 7) % 8
        elif p == 2 or p == 3:
            r0 = rows[r]
            c0 = cols[r]
            dr = deltas[headings[r], 0]
            dc = deltas[headings[r], 1]
            if p == 3:
                dr = -dr
                dc = -dc
            tr = r0 + dr
            tc = c0 + dc
            env_blocked = move[tr + 1, tc + 1] == 0 or (
                dr != 0 and dc != 0 and move[tr + 1, c0 + 1] == 0 and move[r0 + 1, tc + 1] == 0
            )
            if env_blocked:
                collided[i] = True
                env_collisions[r] += 1
                collisions[r] += 1
            elif occ[tr, tc] >= 0:
                collided[i] = True
                robot_collisions[r] += 1
                collisions[r] += 1
            else:
                occ[r0, c0] = -1
                occ[tr, tc] = r
                rows[r] = tr
                cols[r] = tc
                pixel = (tr * px_per_cell + c0p) * width_px + tc * px_per_cell + c0p
                pix[r] = pixel
                origin[r, 0] = np.float32(tc * cell_m + centre_m)
                origin[r, 1] = np.float32(tr * cell_m + centre_m)
                origin[r, 2] = np.float32(np.float64(heights_flat[pixel]) + sensor_height_m)
    return prims, collided


@jit.njit
def _advance_kernel(
    done: np.ndarray,
    current: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    headings: np.ndarray,
    move: np.ndarray,
    occ: np.ndarray,
    pix: np.ndarray,
    origin: np.ndarray,
    env_collisions: np.ndarray,
    robot_collisions: np.ndarray,
    collisions: np.ndarray,
    deltas: np.ndarray,
    heights_flat: np.ndarray,
    px_per_cell: int,
    pad_px: int,
    width_px: int,
    cell_m: float,
    centre_m: float,
    sensor_height_m: float,
    off: np.ndarray,
    inv_dist: np.ndarray,
    keep: np.ndarray,
    heights: np.ndarray,
    edge_step_m: np.float32,
    pose_start: np.ndarray,
    pose_len: np.ndarray,
    store: np.ndarray,
    store_h: np.ndarray,
    state: np.ndarray,
    cap_poses: int,
    centre_px: int,
    ppc: int,
    width: int,
    n_cols: int,
) -> tuple:
    """:func:`_complete_kernel` then the completed robots' visible samples through the
    visibility cache (:func:`~usarteam.world.sensors._lookup_kernel`) in one call:
    ``(primitives, collided, tags placed, the lookup's result)``. The caller makes
    room in the store first (:meth:`DepthSensors.cache_args`)."""
    prims, collided = _complete_kernel(
        done,
        current,
        rows,
        cols,
        headings,
        move,
        occ,
        pix,
        origin,
        env_collisions,
        robot_collisions,
        collisions,
        deltas,
        heights_flat,
        px_per_cell,
        pad_px,
        width_px,
        cell_m,
        centre_m,
        sensor_height_m,
    )
    n_tags = 0
    for p in prims:
        if p == 4:
            n_tags += 1
    looked_up = _lookup_kernel(
        done,
        pix,
        origin,
        headings,
        off,
        inv_dist,
        keep,
        heights,
        edge_step_m,
        pose_start,
        pose_len,
        store,
        store_h,
        state,
        cap_poses,
        centre_px,
        ppc,
        width,
        n_cols,
    )
    return prims, collided, n_tags, looked_up


def _copy_plain(value: Any) -> Any:
    """Deep copy of plain data (dicts, lists, numpy arrays, scalars)."""
    if isinstance(value, dict):
        return {k: _copy_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_copy_plain(v) for v in value)
    if isinstance(value, np.ndarray):
        return value.copy()
    return value
