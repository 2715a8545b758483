"""The MAXQ semi-autonomous team controller (paper sections 3 and 4.3-4.5).

Every robot runs its own copy of the task hierarchy of :mod:`usarteam.control.hierarchy` as a
:class:`usarteam.maxq.MaxQAgent` (a resumable stack), and the robots cooperate through a
:class:`usarteam.maxq.Team` grouped by the sub-scene each one searches: the others' current
subtasks are part of the state (``A_o``), the reward for leaving an explored sub-scene is
shared ``r / k`` (eq. 8), and the decision to leave is the sub-team's (eq. 12: the sum of the
members' Q values for NUR versus ESS).

Help requests (see ``docs/control.md``):

- **STUCK** (Low-level HC, the operator drives NG): the robot failed to reach two exploration
  targets in a row (no progress along the path for ``stall_primitives`` primitives, or more
  than ``3 x path + 6`` primitives), or collided ``collisions_for_stuck`` times within its last
  ``collision_window`` primitives, or it cannot reach any frontier while its sub-scene (or the
  scene) still has some (trapped).
- **VICTIM_UNCERTAIN** (High-level HC, the operator decides NUR/VI): a victim candidate's
  confidence is in the detector's uncertain band.

A request is queued first come, first served (:meth:`pending_requests`); the robot waits
(STANDBY) until the operator takes over or ``help_timeout_s`` passes. On timeout a STUCK robot
gives its target up (and the cells around it) and carries on. An uncertain candidate's request
stays in the queue (*deferred*) while its robot carries on: the operator judges it from the
camera frame when free, taking the robot over wherever it is, and tags it from there; if
nobody has within ``defer_uncertain_s``, the candidate is tagged if its confidence is in the
upper half of the band, else discarded. A tag near a candidate (the operator's or a robot's)
settles it.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from usarteam.control.base import (
    Command,
    HelpLevel,
    HelpReason,
    HelpRequest,
    Mode,
    SupervisedController,
    TeamView,
)
from usarteam.control.features import (
    CameraCoverage,
    FeatureConfig,
    TeamFeatures,
    camera_targets,
    dist_class,
)
from usarteam.control.hierarchy import (
    NAME_OF_WORLD,
    TURN_LEFT,
    TURN_RIGHT,
    WORLD_ACTION,
    HierarchyConfig,
    RobotState,
    build_hierarchy,
)
from usarteam.control.rewards import DEFAULT_REWARDS, RewardTable, heading_error, ng_reward
from usarteam.maxq import (
    AgentConfig,
    Constant,
    EpsilonGreedy,
    Greedy,
    Hierarchy,
    MaxQAgent,
    MaxQError,
    MaxQTables,
    Team,
)
from usarteam.perception.terrain import TerrainObservation
from usarteam.scene.cells import HEADING_DELTAS, CellClass
from usarteam.world.types import Primitive, StepResult

__all__ = [
    "SemiAutonomousController",
    "SemiConfig",
    "VictimCandidateRecord",
    "open_unknown_cells",
]

# How far past the last path cost the next one is looked for first (see _update_target).
_DIST_MARGIN = 24.0
# Floor of the search rate estimate (cells per robot-second) of ``join_gains``: the first
# instants have seen almost nothing yet.
_MIN_RATE = 0.05

# Victim candidate bands.
BAND_HIGH, BAND_UNCERTAIN = 1, 0


@dataclass(frozen=True)
class SemiConfig:
    """Settings of the semi-autonomous controller."""

    hierarchy: HierarchyConfig = field(default_factory=HierarchyConfig)
    """Shape of the hierarchy (must match the model's)."""
    features: FeatureConfig = field(default_factory=FeatureConfig)
    """Feature extraction."""
    rewards: RewardTable = DEFAULT_REWARDS
    """The reward table."""
    learning_rate: float = 0.2
    """alpha of the online MAXQ-Q updates (with ``sample_average``, its upper bound)."""
    sample_average: bool = True
    """Online updates are sample averages (step ``min(alpha, 1 / n)`` over an entry's ``n``
    updates, training's included; see ``AgentConfig.sample_average``): missions fine-tune the
    shipped tables without one unlucky outcome (a bump where the map showed free floor)
    flipping a well-known greedy choice, which no greedy robot would then try again for the
    rest of the mission. Training runs with ``False`` (a constant alpha)."""
    gamma_per_s: float = 0.98
    """Discount per simulated second (rewards sooner are worth more: exploration time)."""
    epsilon: float = 0.0
    """Exploration probability of every choice (0: greedy, as in missions)."""
    learn_online: bool = True
    """Keep learning during missions (and from the operator's primitives)."""
    shared_tables: bool = True
    """One table set for the whole team (each robot still has its own stack and A_o); else
    every robot starts from a copy of the model and learns on its own."""
    joint_exit: bool = True
    """The sub-team decides ESS versus NUR by the sum of its members' Q values (eq. 12)."""
    help_timeout_s: float = 10.0
    """A request nobody serves within this time is withdrawn and the robot carries on."""
    defer_uncertain_s: float = 300.0
    """How long an unserved uncertain candidate's request stays in the queue after its robot
    carried on (the operator works through it when free); then the confidence decides. ``0``,
    or nobody at the console (``operator_present`` false): decide at once."""
    avoid_s: float = 60.0
    """How long a robot leaves a target it gave up on (and the cells around it) alone."""
    free_first: bool = True
    """While a sub-scene no other robot is bound to has a reachable frontier, Root is offered
    only such free sub-scenes (nearest first); occupied ones once none is free. Otherwise
    robots join a near, occupied room rather than start a far, free one, and the largest
    rooms wait for everyone (5 robots: a 249-cell room nobody entered until 140 s)."""
    join_gain_fraction: float | None = 0.5
    """Of the sub-scenes ``free_first`` offers (the free ones, else the occupied ones), Root
    is offered those where the robot saves at least this fraction of the best saving of the
    search (see :meth:`SemiAutonomousController.join_gains`), nearest first; ``None``: the
    nearest ones, whatever is left there. Without it a robot joined the nearest room,
    however little was left there, while one robot alone searched the largest (one 5-robot
    layout: three robots shared a room with 9 frontier cells left for 50 s while the last
    room, with two, took 20 s more); among free rooms, the larger ones start first (as
    longest-first scheduling does for the makespan)."""
    stall_primitives: int = 10
    """Primitives without progress along the path after which NG gives its target up."""
    collisions_for_stuck: int = 3
    """Collisions within ``collision_window`` primitives that make a robot ask for help."""
    collision_window: int = 8
    """Window of the collision rule, in primitives."""
    failures_for_stuck: int = 2
    """Consecutive failed targets that make a robot ask for help."""
    camera: bool = True
    """Look for victims with the camera (rendered only when it can show something new)."""
    camera_looks: int = 2
    """Close looks (frames) after which a cell counts as seen (see ``CameraCoverage``)."""
    tag_range_cells: float = 8.0
    """Farthest candidate (in cells) a robot tags from where it stands."""
    high_confidence: float | None = None
    """Confidence from which a candidate is tagged without asking; ``None``: the detector's."""
    low_confidence: float | None = None
    """Confidence below which a candidate is ignored; ``None``: the detector's."""

    def __post_init__(self) -> None:
        frac = self.join_gain_fraction
        if frac is not None and not 0.0 <= frac <= 1.0:
            raise ValueError(
                f"SemiConfig.join_gain_fraction must be in [0, 1] or None, actual value: {frac!r}"
            )


@dataclass
class VictimCandidateRecord:
    """A victim candidate the team knows of."""

    row: int
    col: int
    confidence: float
    band: int
    """BAND_HIGH (tag) or BAND_UNCERTAIN (ask the operator)."""
    robot: int
    """The robot that saw it (and handles it)."""
    region: int
    resolved: bool = False
    asked: bool = False
    deferred_until_s: float | None = None
    """Set when its request timed out and waits in the queue for the operator."""


class _Memory:
    """What the controller remembers about one robot between decisions."""

    def __init__(self, robot: int) -> None:
        self.robot = robot
        self.assigned: int | None = None
        self.exited = False
        self.standby = False
        self.clear_target()
        self.fail_streak = 0
        self.collisions: deque[bool] = deque(maxlen=8)
        self.help: HelpRequest | None = None
        self.help_kind: HelpReason | None = None
        self.served = False
        self.trapped_flagged = False
        self.man = False
        self.agent_busy = False
        self.suspend_pending = False
        self.pending: tuple[float, float] | None = None
        self.man_snap: tuple[Any, dict[str, Any]] | None = None
        self.entry_blocked = True
        """The front was blocked when the robot arrived on its cell (bonuses need it)."""
        self.ctx: dict[str, Any] | None = None
        self.ever_assigned: set[int] = set()
        self.moves = 0
        """Successful moves (FORWARD / BACKWARD without collision), own or the operator's."""
        self.last_turn = 0
        """Last rotation since the robot last moved (``TURN_LEFT`` / ``TURN_RIGHT``, 0: none),
        and the D_E it was made for: NG does not undo it (see the hierarchy's NG)."""
        self.turn_desired = -1
        self.moves_in_sss = 0
        """World primitives since the sub-scene was bound (premature ESS / Standby need one:
        no zero-time cycles)."""
        self.done = False

    def path_left(self) -> int:
        return self.path_len if self.target >= 0 else 0

    def clear_target(self) -> None:
        self.target: int = -1
        self.path_len: int = 0
        self.path_cost: float = float("inf")
        self.budget: int = 0
        self.desired: int = -1
        self.ng_steps: int = 0
        self.stall: int = 0


def _default_model_path() -> Path:
    from usarteam.control.model import shipped_model_path

    return shipped_model_path()


class SemiAutonomousController(SupervisedController):
    """MAXQ semi-autonomous control of a robot team, supervised by one operator.

    Args:
        config: Controller settings.
        tables: Learned tables to start from: a :class:`MaxQTables` of :attr:`hierarchy`, a
            path to a model file, ``"shipped"`` (the pretrained model in the package) or
            ``None`` (zero tables: the untrained ablation).
        oracle: Training only: ``cell -> is a victim there`` from the scene's ground truth,
            rewarding tags as the operator would; ``None`` in missions.
        hierarchy: A prebuilt hierarchy (must match ``config.hierarchy``); built if ``None``.
    """

    name = "maxq"

    def __init__(
        self,
        config: SemiConfig = SemiConfig(),
        tables: MaxQTables | str | Path | None = "shipped",
        *,
        oracle: Any = None,
        hierarchy: Hierarchy | None = None,
    ) -> None:
        self.config = config
        self.hconfig = config.hierarchy
        self.rewards = config.rewards
        self.hierarchy = hierarchy if hierarchy is not None else build_hierarchy(config.hierarchy)
        if isinstance(tables, MaxQTables):
            self.tables = tables
        elif tables is None:
            self.tables = MaxQTables(self.hierarchy)
        else:
            from usarteam.control.model import load_model

            path = _default_model_path() if tables == "shipped" else Path(tables)
            self.tables = load_model(path, self.hierarchy).tables
        self.oracle = oracle
        self.training = config.learn_online
        self.agents: list[MaxQAgent] = []
        self.memory: list[_Memory] = []
        self.candidates: list[VictimCandidateRecord] = []
        self._requests: list[HelpRequest] = []
        self._taken: set[int] = set()
        """Deferred requests an operator has taken the robot over for."""
        self._next_request_id = 0
        self.help_counts: dict[str, int] = {r.name: 0 for r in HelpReason}
        self._view: TeamView | None = None
        self._unknown0 = 0.0
        """Unknown cells of the team map at reset (the search rate's baseline)."""
        self.features: TeamFeatures | None = None  # type: ignore[assignment]
        self.camera_frames = 0
        self.camera_s = 0.0
        self.decisions = 0
        self.reward_log: list[tuple[int, float]] = []
        """``(robot, reward)`` of every primitive observed (own and operator's)."""
        self._bands = self._band_thresholds()
        self._in_joint = False

    # ------------------------------------------------------------------ setup

    def _band_thresholds(self) -> tuple[float, float]:
        high, low = self.config.high_confidence, self.config.low_confidence
        if high is None or low is None:
            try:
                from usarteam.perception import victims as pv  # type: ignore[attr-defined]

                cfg = pv.VictimDetectorConfig()
                high = cfg.high_confidence if high is None else high
                low = cfg.low_confidence if low is None else low
            except (ImportError, AttributeError):
                high = 0.7 if high is None else high
                low = 0.4 if low is None else low
        return float(high), float(low)

    def reset(self, view: TeamView, rng: np.random.Generator) -> None:
        cfg = self.config
        self._view = view
        tm = view.team_map
        self.features = TeamFeatures(tm, cfg.features)
        self.features.refresh(view.rows, view.cols, view.time_s)
        self._unknown0 = float(np.count_nonzero(tm.merged == CellClass.UNKNOWN))
        n = view.n_robots
        self.n_robots = n
        self.team = Team()
        explore = EpsilonGreedy(Constant(cfg.epsilon)) if cfg.epsilon > 0 else Greedy()
        acfg = AgentConfig(
            gamma=cfg.gamma_per_s,
            learning_rate=Constant(cfg.learning_rate),
            exploration=explore,
            sample_average=cfg.sample_average,
            max_update_states=64,
        )
        rngs = rng.spawn(n)
        self.agents = []
        for i in range(n):
            tables = self.tables if cfg.shared_tables else self.tables.copy()
            agent = MaxQAgent(
                self.hierarchy, acfg, rngs[i], tables=tables, team=self.team, agent_id=i
            )
            agent.training = self.training
            self.agents.append(agent)
        self.memory = [_Memory(i) for i in range(n)]
        for m in self.memory:
            m.collisions = deque(maxlen=cfg.collision_window)
        self.candidates = []
        self._requests = []
        self._taken: set[int] = set()
        self._next_request_id = 0
        self.help_counts = {r.name: 0 for r in HelpReason}
        h, w = tm.shape
        self._bonus = np.zeros((n, h, w), dtype=bool)
        self.reserved = np.full((h, w), -1, dtype=np.int64)
        """Cell each moving robot is driving into (robot id; -1: none), so that others do not
        drive into it at the same time."""
        self.avoid_until = np.zeros((n, h, w), dtype=np.float64)
        """Until when each robot leaves frontier cells alone that it failed to reach."""
        self._work: dict[int, np.ndarray] = {}
        self._work_stamp: float | None = None
        self.coverage = CameraCoverage(
            (h, w), float(getattr(view, "cell_size_m", 0.5)), looks=cfg.camera_looks
        )
        self._interesting: np.ndarray | None = None
        self._interesting_stamp: float | None = None
        self.camera_frames = 0
        self.camera_s = 0.0
        """Wall time spent rendering, detecting and recording camera frames (perception)."""
        self.decisions = 0
        self.reward_log = []
        self._hall = tm.n_regions - 1

    # ------------------------------------------------------------------ queries for the state

    def heading(self, robot: int) -> int:
        assert self._view is not None
        return int(self._view.headings[robot])

    def robot_region(self, robot: int) -> int:
        f = self.features
        return int(f.region[f.rows[robot], f.cols[robot]])

    def _front_cell(self, robot: int, back: bool = False) -> tuple[int, int]:
        f = self.features
        h = self.heading(robot)
        dr, dc = HEADING_DELTAS[(h + 4) % 8 if back else h]
        return int(f.rows[robot]) + int(dr), int(f.cols[robot]) + int(dc)

    def _inside(self, r: int, c: int) -> bool:
        h, w = self.features.shape
        return 0 <= r < h and 0 <= c < w

    def bonus_used(self, robot: int) -> bool:
        """Whether no turning / avoidance bonus is to be had on the robot's cell: it earned
        it already, or it did not meet an obstacle here (the front was free when it arrived;
        turning into an obstacle and away again earns nothing)."""
        f = self.features
        if not self.memory[robot].entry_blocked:
            return True
        return bool(self._bonus[robot, f.rows[robot], f.cols[robot]])

    def front_visited(self, robot: int) -> bool:
        r, c = self._front_cell(robot)
        return (not self._inside(r, c)) or bool(self.features.tm.visited_any[r, c])

    def _blocked(self, r: int, c: int) -> bool:
        f = self.features
        if not self._inside(r, c):
            return True
        m = int(f.merged[r, c])
        return (
            m in (CellClass.NON_CLIMBABLE, CellClass.VICTIM)
            or bool(f.occupied[r, c])
            or self.reserved[r, c] >= 0
        )

    def others_at(self, robot: int) -> np.ndarray:
        """Cells other robots stand on or are driving into."""
        f = self.features
        occ = f.occupied | (self.reserved >= 0)
        occ = occ.copy()
        occ[f.rows[robot], f.cols[robot]] = False
        mine = self.reserved == robot
        if mine.any():
            occ[mine] = False
        return occ

    def robot_frontier(self, robot: int) -> np.ndarray:
        """Live frontier cells the robot can reach and has not given up on."""
        assert self._view is not None
        if self._work_stamp != self._view.time_s:
            self._work = {}
            self._work_stamp = self._view.time_s
        hit = self._work.get(robot)
        if hit is None:
            hit = self.features.reachable_for(robot) & ~self._avoided(robot)
            self._work[robot] = hit
        return hit

    def _avoided(self, robot: int) -> np.ndarray:
        assert self._view is not None
        return self.avoid_until[robot] > self._view.time_s

    def has_work(self, robot: int) -> bool:
        """Whether the robot can still search something: a reachable frontier, or a victim
        candidate of its own waiting."""
        if self._own_candidates(robot):
            return True
        return bool(self.robot_frontier(robot).any())

    def region_frontiers_for(self, robot: int, region: int) -> int:
        """Reachable frontier cells a robot bound to ``region`` works on (see
        :meth:`target_candidates`)."""
        f = self.features
        mask = self.robot_frontier(robot)
        return int(((f.frontier_region[mask] == region) | (f.search_region[mask] == region)).sum())

    def joint_exit_choice(self, robot: int) -> str | None:
        """Eq. 12: the child of SSS, NUR or ESS, with the larger sub-team Q (the sum of the
        Q values of the robots searching the robot's sub-scene); ``None`` if the robot is
        alone there, the option is off, or this is a nested evaluation."""
        m = self.memory[robot]
        if not self.config.joint_exit or m.assigned is None or self._in_joint:
            return None
        members = [
            k.robot
            for k in self.memory
            if k.assigned == m.assigned and not k.man and not self.agents[k.robot].suspended
        ]
        if len(members) < 2:
            return None
        self._in_joint = True
        try:
            obs = {i: RobotState(self, i) for i in members}
            name, _ = self.team.joint_choice("SSS", obs, candidates=["NUR", "ESS"])
        except MaxQError:
            name = None
        finally:
            self._in_joint = False
        return name

    def robots_in_group(self, robot: int) -> int:
        reg = self.memory[robot].assigned
        return sum(1 for m in self.memory if m.assigned == reg) if reg is not None else 1

    def _own_candidates(self, robot: int) -> list[VictimCandidateRecord]:
        return [
            c
            for c in self.candidates
            if c.robot == robot and not c.resolved and c.deferred_until_s is None
        ]

    def _oldest_candidate(self, robot: int, band: int) -> VictimCandidateRecord | None:
        """The robot's oldest unresolved candidate in ``band`` (deferred ones wait for the
        operator, not for the robot)."""
        for c in self.candidates:
            if (
                c.robot == robot
                and not c.resolved
                and c.band == band
                and c.deferred_until_s is None
            ):
                return c
        return None

    def claimed_candidate(self, robot: int) -> VictimCandidateRecord | None:
        """The robot's oldest unresolved high-band candidate (the one VI handles)."""
        return self._oldest_candidate(robot, BAND_HIGH)

    def has_claimed(self, robot: int) -> bool:
        return self.claimed_candidate(robot) is not None

    def _uncertain_candidate(self, robot: int) -> VictimCandidateRecord | None:
        return self._oldest_candidate(robot, BAND_UNCERTAIN)

    def victim_uncertain(self, robot: int) -> bool:
        """HighHC's trigger: an unresolved candidate of the robot in the uncertain band."""
        return self._uncertain_candidate(robot) is not None

    def stuck(self, robot: int) -> bool:
        """LowHC's trigger (see the module docstring for the rule)."""
        m = self.memory[robot]
        return m.help_kind == HelpReason.STUCK

    def distance_to_cell(self, robot: int, row: int, col: int) -> float:
        f = self.features
        return float(np.hypot(row - f.rows[robot], col - f.cols[robot]))

    def faces(self, robot: int, row: int, col: int) -> bool:
        f = self.features
        dr, dc = row - int(f.rows[robot]), col - int(f.cols[robot])
        if dr == 0 and dc == 0:
            return True
        ang = np.arctan2(-dr, dc)
        h = self.heading(robot) * np.pi / 4.0
        return bool(np.cos(ang - h) >= np.cos(np.deg2rad(35.0)))

    def camera_would_see_new(self, robot: int, heading: int) -> bool:
        """Whether the camera, turned to ``heading`` where the robot stands, would show an
        interesting cell no frame has covered yet (always false with the camera off)."""
        if not self.config.camera:
            return False
        f = self.features
        r, c = int(f.rows[robot]), int(f.cols[robot])
        return self.coverage.worth_rendering(self._interesting_cells(), r, c, heading)

    def can_tag(self, robot: int, cand: VictimCandidateRecord) -> bool:
        """Tag from here: the candidate is within range, or NG has no approach target (a
        candidate is only ever seen from where the robot's camera could see it)."""
        if self.memory[robot].target < 0:
            return True
        return self.distance_to_cell(robot, cand.row, cand.col) <= self.config.tag_range_cells

    # ------------------------------------------------------------------ candidates (features)

    def region_candidates(self, robot: int) -> list[tuple[int, tuple[int, ...]]]:
        """Root's candidate sub-scenes with their keys, nearest first."""
        f = self.features
        r, c = int(f.rows[robot]), int(f.cols[robot])
        dist, _ = f.dist_from(r, c)
        fr = self.robot_frontier(robot)
        cells = np.flatnonzero(fr)
        regs = f.frontier_region.ravel()[cells]
        dd = dist[cells]
        ok = np.isfinite(dd) & (regs >= 0)
        cells, regs, dd = cells[ok], regs[ok], dd[ok]
        n_reg = f.n_regions
        best = np.full(n_reg, np.inf)
        np.minimum.at(best, regs, dd)
        size = np.bincount(regs, minlength=n_reg)
        victims = np.zeros(n_reg, dtype=bool)
        for cand in self.candidates:
            if not cand.resolved and cand.robot == robot:
                victims[cand.region] = True
                best[cand.region] = min(best[cand.region], 0.0)
        present = np.flatnonzero(np.isfinite(best))
        if present.size == 0:
            return []
        others = np.zeros(n_reg, dtype=np.int64)
        ever = np.zeros(n_reg, dtype=bool)
        for m in self.memory:
            if m.robot != robot and m.assigned is not None:
                others[m.assigned] += 1
            for e in m.ever_assigned:
                ever[e] = True
        order = present[np.argsort(best[present], kind="stable")]
        k = self.hconfig.root_candidates
        free = [int(g) for g in order if others[g] == 0]
        if self.config.free_first:
            pool = free if free else [int(g) for g in order]
            frac = self.config.join_gain_fraction
            if frac is not None:
                gain = self.join_gains(np.asarray(pool), best, others)
                top = max(float(gain[g]) for g in pool)
                if top > 0:
                    pool = [g for g in pool if gain[g] >= frac * top or victims[g]]
            chosen = pool[:k]
        else:
            # At least one occupied sub-scene among the nearest, when there is one.
            chosen = free[: max(1, k - 1)]
            chosen += [int(g) for g in order if int(g) not in chosen][: k - len(chosen)]
        chosen.sort(key=lambda g: (best[g], g))
        out = []
        for g in chosen:
            status = 1 if others[g] > 0 else (2 if ever[g] else 0)
            d = best[g]
            dcls = 0 if d <= 10 else (1 if d <= 25 else 2)
            s = size[g]
            scls = 0 if s <= 5 else (1 if s <= 20 else 2)
            key = (status, int(min(others[g], 2)), dcls, scls, int(victims[g]))
            out.append((g, key))
        return out

    def join_gains(self, regions: np.ndarray, dist: np.ndarray, others: np.ndarray) -> np.ndarray:
        """Time a robot saves a sub-scene's search by joining it, per region (0 elsewhere).

        The ``o`` robots there finish in ``T = U / (max(o, 1) r)``, with ``U`` the search
        left (:func:`open_unknown_cells`) and ``r`` the team's rate so far (cells seen per robot
        and second); one more robot arriving after ``d`` (its path cost, about a second per
        cell) ends it at ``d + (U - o r d) / ((o + 1) r)``, which saves ``(T - d) / (o + 1)``.
        Negative: it would arrive after the others are done.

        Args:
            regions: Region indices to score.
            dist: Path cost from the robot to each region's nearest frontier cell.
            others: Robots bound to each region, this one not counted.
        """
        f = self.features
        unknown = f.tm.merged == CellClass.UNKNOWN
        work = open_unknown_cells(unknown, f.frontier, f.search_region, regions, f.n_regions)
        t_s = max(self._view.time_s, 1.0) if self._view is not None else 1.0
        seen = self._unknown0 - float(np.count_nonzero(unknown))
        rate = max(seen / (t_s * self.n_robots), _MIN_RATE)
        finish = work / (np.maximum(others, 1) * rate)
        gain = np.zeros(f.n_regions)
        idx = np.asarray(regions, dtype=np.int64)
        gain[idx] = (finish[idx] - dist[idx]) / (others[idx] + 1)
        return gain

    def target_candidates(self, robot: int) -> list[tuple[int, tuple[int, ...]]]:
        """NUR's candidate exploration targets (nearest cell of the nearest frontier clusters
        of the bound sub-scene) with their keys.

        A robot works on the frontier that explores its sub-scene and on the frontier that
        lies in it: a cell in front of a side doorway into a neighbour's unknown belongs to
        the neighbour, but the robot next to it is the one to look through (else a part of
        the neighbour that only this doorway reaches waited for a robot to come round).
        """
        f = self.features
        reg = self.memory[robot].assigned
        if reg is None:
            return []
        labels, sizes, cregs = f.clusters
        if sizes.size == 0:
            return []
        r, c = int(f.rows[robot]), int(f.cols[robot])
        dist, _ = f.dist_from(r, c)
        lab_flat = labels.ravel()
        cells = np.flatnonzero(lab_flat)
        lab = lab_flat[cells]
        located = f.search_region.ravel()[cells] == reg
        keep = ((cregs[lab - 1] == reg) | located) & ~self._avoided(robot).ravel()[cells]
        cells, lab = cells[keep], lab[keep]
        dd = dist[cells]
        ok = np.isfinite(dd)
        cells, lab, dd = cells[ok], lab[ok], dd[ok]
        if cells.size == 0:
            return []
        order = np.lexsort((cells, dd, lab))
        lab_o = lab[order]
        first = np.ones(lab_o.size, dtype=bool)
        first[1:] = lab_o[1:] != lab_o[:-1]
        heads = order[first]
        heads = heads[np.lexsort((cells[heads], dd[heads]))][: self.hconfig.nur_candidates]
        claimed_labels = set()
        for m in self.memory:
            if m.robot != robot and m.target >= 0:
                claimed_labels.add(int(lab_flat[m.target]))
        out = []
        region_flat = f.region.ravel()
        for hidx in heads:
            cell = int(cells[hidx])
            lb = int(lab[hidx])
            d = float(dd[hidx])
            dcls = dist_class(d, (3.0, 8.0, 16.0, 32.0))
            s = int(sizes[lb - 1])
            scls = 0 if s <= 2 else (1 if s <= 6 else 2)
            key = (dcls, scls, int(lb in claimed_labels), int(region_flat[cell] == reg))
            out.append((cell, key))
        return out

    # ------------------------------------------------------------------ memory upkeep

    def _set_target(self, robot: int, cell: int) -> None:
        m = self.memory[robot]
        m.clear_target()
        m.target = int(cell)
        self._update_target(robot)
        if m.target >= 0:
            m.budget = 3 * m.path_len + 6

    def _update_target(self, robot: int) -> None:
        """Keep the NG target valid and hand NG the desired direction D_E: the first step of
        a shortest path to it (replanned at every decision, so NG never loses the path; among
        steps within ``FeatureConfig.step_slack`` of the best, straight ahead, then the
        previous direction, so that equal paths do not make D_E flip).

        The target ends when reached or observed (no longer a frontier); it is given up when
        it becomes unreachable, when the path cost has not improved for ``stall_primitives``
        primitives, or after ``3 x path + 6`` primitives.
        """
        f = self.features
        m = self.memory[robot]
        if m.target < 0:
            return
        w = f.shape[1]
        r, c = int(f.rows[robot]), int(f.cols[robot])
        here = r * w + c
        if here == m.target or not f.frontier.ravel()[m.target]:
            m.fail_streak = 0
            m.clear_target()
            return
        # The robot moved at most a cell since the last decision: its cost is rarely far
        # above the last one, so Dijkstra may stop past it; exact again if it was not enough
        # (best_step needs every neighbour within the slack of the robot's own cost).
        within = m.path_cost + _DIST_MARGIN if np.isfinite(m.path_cost) else None
        to_target = f.dist_to(m.target, within)
        cost = float(to_target[here])
        if within is not None and not cost <= within - 1.0:
            to_target = f.dist_to(m.target)
            cost = float(to_target[here])
        if not np.isfinite(cost):
            m.clear_target()
            return
        step = f.best_step(here, to_target, self.heading(robot), m.desired)
        if step < 0:
            m.clear_target()
            return
        # Progress: the path cost fell since the previous decision (robots stepping onto the
        # path raise it, so an all-time best would call a waiting robot stalled).
        if cost < m.path_cost - 0.25:
            m.stall = 0
        m.path_cost = cost
        m.path_len = max(1, round(cost))
        if m.stall >= self.config.stall_primitives or m.ng_steps > m.budget:
            self._give_up(robot, m.target, team=False)
            m.fail_streak += 1
            m.clear_target()
            return
        m.desired = step

    def _give_up(self, robot: int, cell: int, *, team: bool) -> None:
        """Stop targeting ``cell`` (and its neighbours): this robot only, or the whole team
        (after a help request nobody served)."""
        f = self.features
        r, c = divmod(int(cell), f.shape[1])
        box = (slice(max(0, r - 1), r + 2), slice(max(0, c - 1), c + 2))
        if team:
            f.dead[box] = True
            f.invalidate()
        else:
            assert self._view is not None
            self.avoid_until[robot][box] = self._view.time_s + self.config.avoid_s
        self._work = {}

    def _update_help(self, robot: int) -> None:
        """Raise, time out and clear help requests (the HC triggers)."""
        m = self.memory[robot]
        view = self._view
        assert view is not None
        now = view.time_s
        if (
            m.help is not None
            and not m.served
            and now - m.help.time_s >= self.config.help_timeout_s
        ):
            self._timeout(robot)
        if m.help is not None or m.man:
            return
        f = self.features
        cell = (int(f.rows[robot]), int(f.cols[robot]))
        unc = self._uncertain_candidate(robot)
        if unc is not None and not unc.asked:
            unc.asked = True
            self._raise(
                robot,
                HelpLevel.HIGH,
                HelpReason.VICTIM_UNCERTAIN,
                (unc.row, unc.col),
                unc.confidence,
            )
            return
        recent = sum(m.collisions)
        if (
            m.fail_streak >= self.config.failures_for_stuck
            or recent >= self.config.collisions_for_stuck
        ):
            self._raise(robot, HelpLevel.LOW, HelpReason.STUCK, cell, None)
            return
        if (
            not m.trapped_flagged
            and not self.has_work(robot)
            and self._team_has_frontiers_elsewhere(robot)
        ):
            m.trapped_flagged = True
            self._raise(robot, HelpLevel.LOW, HelpReason.STUCK, cell, None)

    def _team_has_frontiers_elsewhere(self, robot: int) -> bool:
        """Trapped: nothing reachable from the robot's free space, while other robots still
        reach frontiers."""
        f = self.features
        return bool(f.reachable_frontier.any()) and not bool(f.reachable_for(robot).any())

    def _raise(
        self,
        robot: int,
        level: HelpLevel,
        reason: HelpReason,
        cell: tuple[int, int],
        confidence: float | None,
    ) -> None:
        assert self._view is not None
        req = HelpRequest(
            id=self._next_request_id,
            robot=robot,
            level=level,
            reason=reason,
            time_s=self._view.time_s,
            cell=cell,
            confidence=confidence,
        )
        self._next_request_id += 1
        m = self.memory[robot]
        m.help = req
        m.help_kind = reason
        m.served = False
        self._requests.append(req)
        self.help_counts[reason.name] += 1

    def _waiting(self) -> set[int]:
        """Ids of the requests a robot is waiting on."""
        return {m.help.id for m in self.memory if m.help is not None}

    def _close_request(self, robot: int) -> None:
        m = self.memory[robot]
        if m.help is not None:
            self._requests = [r for r in self._requests if r.id != m.help.id]
        m.help = None
        m.help_kind = None
        m.served = False

    def _timeout(self, robot: int) -> None:
        m = self.memory[robot]
        if m.help_kind == HelpReason.VICTIM_UNCERTAIN:
            unc = self._uncertain_candidate(robot)
            if unc is not None:
                if (
                    self.oracle is None
                    and self.operator_present
                    and self.config.defer_uncertain_s > 0
                    and m.help
                ):
                    # The request stays queued for the operator; the robot carries on.
                    assert self._view is not None
                    unc.deferred_until_s = self._view.time_s + self.config.defer_uncertain_s
                    m.help = None
                    m.help_kind = None
                    m.served = False
                    return
                self._settle_unserved(unc)
        else:
            if m.target >= 0:
                self._give_up(robot, m.target, team=True)
            m.clear_target()
            m.fail_streak = 0
            m.collisions.clear()
        self._close_request(robot)

    def _settle_unserved(self, cand: VictimCandidateRecord) -> None:
        """Decide an uncertain candidate nobody judged: tag it if its confidence is in the
        upper half of the band (training: the trainer's verdict, as an operator's)."""
        high, low = self._bands
        if self.oracle is not None:
            sure = bool(self.oracle((cand.row, cand.col)))
        else:
            sure = cand.confidence >= 0.5 * (high + low)
        cand.deferred_until_s = None
        if sure:
            cand.band = BAND_HIGH
        else:
            cand.resolved = True

    def _expire_deferred(self) -> None:
        """Settle deferred candidates whose time in the queue is up; drop their requests."""
        assert self._view is not None
        now = self._view.time_s
        for c in self.candidates:
            if c.deferred_until_s is not None and not c.resolved and now >= c.deferred_until_s:
                self._drop_requests_at(c.row, c.col)
                self._settle_unserved(c)

    def _drop_requests_at(self, row: int, col: int) -> None:
        """Remove the uncertain-candidate requests for a cell no robot waits on."""
        waiting = self._waiting()
        self._requests = [
            r
            for r in self._requests
            if r.id in waiting
            or r.reason != HelpReason.VICTIM_UNCERTAIN
            or r.cell is None
            or abs(r.cell[0] - row) > 1
            or abs(r.cell[1] - col) > 1
        ]
        self._taken = {i for i in self._taken if any(r.id == i for r in self._requests)}

    def _settle_tagged(self) -> None:
        """A tag placed next to a candidate (by the operator or a robot) settles it."""
        tagged = self.features.tm.tagged
        for c in self.candidates:
            if c.resolved:
                continue
            if tagged[max(0, c.row - 1) : c.row + 2, max(0, c.col - 1) : c.col + 2].any():
                c.resolved = True
                if c.deferred_until_s is not None:
                    c.deferred_until_s = None
                    self._drop_requests_at(c.row, c.col)

    # ------------------------------------------------------------------ camera

    def _interesting_cells(self) -> np.ndarray:
        assert self._view is not None
        if self._interesting is None or self._interesting_stamp != self._view.time_s:
            f = self.features
            self._interesting = camera_targets(f.merged, f.passable)
            self._interesting_stamp = self._view.time_s
        return self._interesting

    def _look(self, robot: int) -> None:
        """Render the camera if it can show an uncovered cell; turn detections into
        candidates."""
        view = self._view
        assert view is not None
        f = self.features
        r, c, h = int(f.rows[robot]), int(f.cols[robot]), self.heading(robot)
        interesting = self._interesting_cells()
        if not self.coverage.worth_rendering(interesting, r, c, h):
            return
        t0 = time.perf_counter()
        frame = view.camera(robot)
        self.camera_frames += 1
        self.coverage.record_frame(interesting, r, c, h, frame)
        _, low = self._bands
        for cand in _detect(frame):
            if float(cand.confidence) < low:
                # Seen at a bad angle or partly: worth another look from elsewhere.
                cr, cc = _cell_of(cand)
                if self._inside(cr, cc):
                    self.coverage.revisit(cr, cc)
                continue
            self._add_candidate(robot, cand)
        self.camera_s += time.perf_counter() - t0

    def _add_candidate(self, robot: int, cand: Any) -> None:
        high, low = self._bands
        conf = float(cand.confidence)
        if conf < low:
            return
        row, col = _cell_of(cand)
        tm = self.features.tm
        if not self._inside(row, col):
            return
        if tm.tagged[max(0, row - 1) : row + 2, max(0, col - 1) : col + 2].any():
            return
        for k in self.candidates:
            if abs(k.row - row) <= 1 and abs(k.col - col) <= 1:
                if not k.resolved and conf > k.confidence:
                    k.confidence = conf
                    if conf >= high and k.band == BAND_UNCERTAIN and not k.asked:
                        k.band = BAND_HIGH
                return
        tm.mark_candidate(row, col, conf)
        band = BAND_HIGH if conf >= high else BAND_UNCERTAIN
        region = int(self.features.region[row, col])
        if region < 0:
            region = self.robot_region(robot)
        self.candidates.append(
            VictimCandidateRecord(row, col, conf, band, robot, region if region >= 0 else 0)
        )

    # ------------------------------------------------------------------ acting

    def _state(self, robot: int) -> RobotState:
        return RobotState(self, robot)

    def act(self, robot: int, view: TeamView) -> Command:
        self._view = view
        f = self.features
        f.refresh(view.rows, view.cols, view.time_s)
        m = self.memory[robot]
        self.decisions += 1
        self._expire_deferred()
        if self.config.camera:
            self._look(robot)
        self._update_target(robot)
        self._update_help(robot)
        agent = self.agents[robot]
        state = self._state(robot)
        if m.pending is not None:
            reward, duration = m.pending
            m.pending = None
            agent.observe(reward, state, duration)
        if state.all_searched():
            m.done = True
            return self._issue(robot, "Wait", state, agent_step=False)
        m.done = False
        for _ in range(64):
            prim = agent.act(state)
            name = prim.name
            if name in WORLD_ACTION:
                return self._issue(robot, name, state, agent_step=True)
            reward = self._logical(robot, name)
            state = self._state(robot)
            agent.observe(reward, state, 0.0)
            if state.all_searched():
                m.done = True
                return self._issue(robot, "Wait", state, agent_step=False)
        # Unreachable with the availability masks (a premature ESS / Standby needs a world
        # primitive first); kept as a guard that never lets a mission hang.
        return self._issue(robot, "Wait", state, agent_step=False)

    def _logical(self, robot: int, name: str) -> float:
        """Execute a zero-time primitive; return its reward."""
        m = self.memory[robot]
        rw = self.rewards
        st = RobotState(self, robot)
        if name.startswith("Select"):
            k = int(name[6:])
            cands = st.root_candidates()
            reg = cands[k][0]
            m.assigned = reg
            m.ever_assigned.add(reg)
            m.exited = False
            m.standby = False
            m.moves_in_sss = 0
            m.clear_target()
            self.team.set_group(robot, reg)
            return rw.select
        if name.startswith("Aim"):
            k = int(name[3:])
            cell = st.aim_candidates()[k][0]
            self._set_target(robot, cell)
            # Charge the progress potential of the whole path (see RewardTable.progress); the
            # path's steps stand for its cost (other robots' cells are priced higher).
            cost = float(m.path_len) if m.target >= 0 else 0.0
            return rw.aim - rw.progress * cost
        if name == "Standby":
            done = st.sss()[0] == 0
            m.standby = True
            m.clear_target()
            return rw.standby_done if done else rw.standby_premature
        if name == "ESS":
            fcls, _, vic = st.sss()
            explored = fcls == 0 and not vic
            k = self.robots_in_group(robot)
            r = rw.exit_explored / max(1, k) if explored else rw.exit_premature
            m.exited = True
            m.assigned = None
            m.standby = False
            m.clear_target()
            self.team.set_group(robot, None)
            return r
        raise RuntimeError(f"unknown zero-time primitive {name!r}")

    def _issue(self, robot: int, name: str, state: RobotState, *, agent_step: bool) -> Command:
        m = self.memory[robot]
        f = self.features
        prim = WORLD_ACTION[name]
        ctx: dict[str, Any] = {
            "name": name,
            "agent": agent_step,
            "heading": self.heading(robot),
            "desired": m.desired,
            "row": int(f.rows[robot]),
            "col": int(f.cols[robot]),
            "t0": self._view.time_s if self._view is not None else 0.0,
            "target": m.target,
            "cost": m.path_cost if m.target >= 0 else None,
        }
        target = None
        if prim == Primitive.STANDBY and m.target >= 0 and agent_step and m.help is None:
            # Waiting for a robot in the way is not a lack of progress, nor is waiting for
            # the operator (HC): that gave up the target the robot asked about, and its room
            # with it.
            fr, fc = self._front_cell(robot)
            if not (self._inside(fr, fc) and self._blocked(fr, fc)):
                m.stall += 1
            m.ng_steps += 1
        if prim in (
            Primitive.FORWARD,
            Primitive.BACKWARD,
            Primitive.ROTATE_LEFT,
            Primitive.ROTATE_RIGHT,
        ):
            fr, fc = self._front_cell(robot)
            ctx["front_blocked"] = self._blocked(fr, fc)
            ctx["bonus_used"] = self.bonus_used(robot)
            if prim != Primitive.ROTATE_LEFT and prim != Primitive.ROTATE_RIGHT:
                tr, tc = self._front_cell(robot, back=prim == Primitive.BACKWARD)
                ctx["dest_visited"] = (not self._inside(tr, tc)) or bool(f.tm.visited_any[tr, tc])
                if self._inside(tr, tc):
                    self.reserved[tr, tc] = robot
                    ctx["reserved"] = (tr, tc)
            m.ng_steps += 1
            m.stall += 1
        elif prim == Primitive.TAG:
            cand = self.claimed_candidate(robot)
            if cand is not None:
                target = (cand.row, cand.col)
                ctx["cand"] = cand
        m.moves_in_sss += 1
        m.ctx = ctx
        m.agent_busy = agent_step
        return Command(prim, target)

    # ------------------------------------------------------------------ observing

    def observe(self, result: StepResult, terrain: TerrainObservation, view: TeamView) -> None:
        self._view = view
        f = self.features
        f.refresh(view.rows, view.cols, view.time_s)
        for k in range(result.robots.size):
            robot = int(result.robots[k])
            prim = int(result.primitives[k])
            collided = bool(result.collided[k])
            m = self.memory[robot]
            ctx = m.ctx
            own = ctx is not None and m.agent_busy and NAME_OF_WORLD.get(prim) == ctx["name"]
            before: RobotState | None = None
            if not own:
                before, ctx = self._operator_ctx(robot, prim)
            reward = self._reward(robot, prim, collided, ctx)
            res = ctx.get("reserved")
            if res is not None and self.reserved[res] == robot:
                self.reserved[res] = -1
            m.ctx = None
            if prim in (Primitive.FORWARD, Primitive.BACKWARD):
                # An obstacle met on arrival (or by bumping into it) is what the avoidance
                # bonuses reward avoiding.
                fr, fc = self._front_cell(robot)
                m.entry_blocked = collided or self._blocked(fr, fc)
                m.collisions.append(collided)
                if not collided:
                    m.trapped_flagged = False
                    m.moves += 1
                    m.last_turn = 0
            elif prim in (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT):
                m.last_turn = TURN_LEFT if prim == Primitive.ROTATE_LEFT else TURN_RIGHT
                m.turn_desired = m.desired
            self.reward_log.append((robot, reward))
            agent = self.agents[robot]
            duration = max(0.0, float(result.time_s) - float(ctx.get("t0", result.time_s)))
            if own:
                m.agent_busy = False
                if ctx["agent"]:
                    if m.man:
                        agent.observe(reward, self._state(robot), duration)
                        agent.suspend()
                    else:
                        m.pending = (reward, duration)
            elif m.man and agent.suspended:
                name = NAME_OF_WORLD.get(prim)
                if name is not None:
                    agent.observe_external(name, reward, self._state(robot), duration, state=before)
            if m.man:
                self._man_snapshot(robot)
        if np.any(result.primitives == Primitive.TAG):
            self._settle_tagged()

    def _man_snapshot(self, robot: int) -> None:
        """Remember a MAN robot's state before the operator's next primitive (its keys are
        evaluated now, while the pose is still the one the primitive starts from)."""
        f = self.features
        m = self.memory[robot]
        self._update_target(robot)  # a fresh D_E, as NG would have had it
        st = self._state(robot)
        st.ng_key()
        fr, fc = self._front_cell(robot)
        br, bc = self._front_cell(robot, back=True)
        ctx: dict[str, Any] = {
            "name": None,
            "agent": False,
            "heading": self.heading(robot),
            "desired": m.desired,
            "row": int(f.rows[robot]),
            "col": int(f.cols[robot]),
            "front_blocked": self._blocked(fr, fc),
            "bonus_used": self.bonus_used(robot),
            "front_visited": (not self._inside(fr, fc)) or bool(f.tm.visited_any[fr, fc]),
            "back_visited": (not self._inside(br, bc)) or bool(f.tm.visited_any[br, bc]),
            "t0": self._view.time_s if self._view is not None else 0.0,
            "target": m.target,
            "cost": m.path_cost if m.target >= 0 else None,
        }
        m.man_snap = (st, ctx)

    def _operator_ctx(self, robot: int, prim: int) -> tuple[RobotState | None, dict[str, Any]]:
        """State and context before an operator primitive (from the last snapshot)."""
        m = self.memory[robot]
        snap = m.man_snap
        if snap is None:
            self._man_snapshot(robot)
            snap = m.man_snap
        st, ctx = snap
        ctx = dict(ctx)
        ctx["name"] = NAME_OF_WORLD.get(prim, "Wait")
        ctx["dest_visited"] = (
            ctx["back_visited"] if prim == Primitive.BACKWARD else ctx["front_visited"]
        )
        return st, ctx

    def _reward(self, robot: int, prim: int, collided: bool, ctx: dict[str, Any]) -> float:
        rw = self.rewards
        f = self.features
        nav = (Primitive.FORWARD, Primitive.BACKWARD, Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT)
        if prim in nav:
            h_after = self.heading(robot)
            rotation = prim in (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT)
            faced_unvisited = False
            if rotation:
                fr, fc = self._front_cell(robot)
                faced_unvisited = (
                    self._inside(fr, fc)
                    and bool(f.passable[fr, fc])
                    and not bool(f.tm.visited_any[fr, fc])
                )
            desired = ctx["desired"] if ctx["desired"] >= 0 else None
            move_dir = ctx["heading"] if prim != Primitive.BACKWARD else (ctx["heading"] + 4) % 8
            progress = 0.0
            turn = 0
            if desired is not None:
                if rotation:
                    turn = heading_error(ctx["heading"], desired) - heading_error(h_after, desired)
                elif not collided and move_dir == desired:
                    # Along a shortest path the path cost falls by exactly the edge's cost:
                    # the potential difference without the noise of other robots moving.
                    fr0, fc0 = ctx["row"], ctx["col"]
                    r1, c1 = int(f.rows[robot]), int(f.cols[robot])
                    length = 1.4142135623730951 if (r1 != fr0 and c1 != fc0) else 1.0
                    cost = f.cost_terrain
                    progress = length * 0.5 * (cost[fr0, fc0] + cost[r1, c1])
            r = ng_reward(
                prim,
                heading_after=h_after,
                desired_direction=desired,
                collided=collided,
                front_blocked_before=bool(ctx.get("front_blocked", False)),
                entered_unvisited=not bool(ctx.get("dest_visited", True)),
                moved_in_desired_direction=desired is not None and move_dir == desired,
                faced_unvisited=faced_unvisited,
                bonus_used=bool(ctx.get("bonus_used", True)),
                path_progress_cells=progress,
                turn_progress_steps=turn,
                table=rw,
            )
            paid_bonus = (not ctx.get("bonus_used", True)) and (
                (rotation and (ctx.get("front_blocked") or faced_unvisited))
                or (prim == Primitive.BACKWARD and ctx.get("front_blocked"))
            )
            if paid_bonus:
                self._bonus[robot, ctx["row"], ctx["col"]] = True
            return r
        if prim == Primitive.TAG:
            cand = ctx.get("cand")
            if cand is None:
                return rw.tag_victim if ctx["agent"] is False else rw.tag_false
            cand.resolved = True
            f.tm.tag(cand.row, cand.col, robot)
            f.invalidate()
            truth = True if self.oracle is None else bool(self.oracle((cand.row, cand.col)))
            return rw.tag_victim if truth else rw.tag_false
        return rw.wait

    # ------------------------------------------------------------------ mission end

    def finished(self, view: TeamView) -> bool:
        f = self.features
        f.refresh(view.rows, view.cols, view.time_s)
        self._view = view
        self._expire_deferred()
        if any(not c.resolved for c in self.candidates):
            return False
        if self._requests:
            return False
        # Frontiers a robot gave up on for a while still count: the mission is over only when
        # no robot can reach any frontier at all.
        return not any(
            self._own_candidates(i) or f.reachable_for(i).any() for i in range(self.n_robots)
        )

    # ------------------------------------------------------------------ supervision

    def pending_requests(self) -> list[HelpRequest]:
        served = {m.help.id for m in self.memory if m.help is not None and m.served}
        served |= self._taken
        return [r for r in self._requests if r.id not in served]

    def mode(self, robot: int) -> Mode:
        return Mode.MAN if self.memory[robot].man else Mode.AUTO

    def take_control(self, robot: int, view: TeamView) -> None:
        m = self.memory[robot]
        if m.man:
            return
        m.man = True
        # Every open request of the robot is being served: the one it waits on and its
        # deferred ones (the operator sees its camera and alerts).
        if m.help is not None:
            m.served = True
        waiting = self._waiting()
        self._taken |= {r.id for r in self._requests if r.robot == robot and r.id not in waiting}
        agent = self.agents[robot]
        if m.pending is not None:
            reward, duration = m.pending
            m.pending = None
            self.features.refresh(view.rows, view.cols, view.time_s)
            agent.observe(reward, self._state(robot), duration)
        self.features.refresh(view.rows, view.cols, view.time_s)
        self._view = view
        self._man_snapshot(robot)
        if m.agent_busy:
            # The agent's primitive is still running: suspend once its outcome is observed.
            return
        if not agent.suspended:
            agent.suspend()

    def resolve_victim(self, robot: int, cell: tuple[int, int], is_victim: bool) -> None:
        row, col = int(cell[0]), int(cell[1])
        match = None
        for c in self.candidates:
            if not c.resolved and abs(c.row - row) <= 1 and abs(c.col - col) <= 1:
                match = c
                break
        if is_victim:
            if match is not None:
                match.band = BAND_HIGH
                match.robot = robot
                match.row, match.col = row, col
            else:
                self.candidates.append(
                    VictimCandidateRecord(
                        row, col, 1.0, BAND_HIGH, robot, max(0, int(self.features.region[row, col]))
                    )
                )
        elif match is not None:
            match.resolved = True
        if match is not None and match.deferred_until_s is not None:
            match.deferred_until_s = None
            self._drop_requests_at(row, col)
        m = self.memory[robot]
        # Only the request about this cell: the robot may wait on another one meanwhile.
        if (
            m.help_kind == HelpReason.VICTIM_UNCERTAIN
            and m.help is not None
            and (
                m.help.cell is None
                or (abs(m.help.cell[0] - row) <= 1 and abs(m.help.cell[1] - col) <= 1)
            )
        ):
            self._close_request(robot)

    def hand_back(self, robot: int, view: TeamView) -> None:
        m = self.memory[robot]
        m.man = False
        m.man_snap = None
        # Deferred requests the operator did not settle go back to the queue.
        self._taken = {
            i for i in self._taken if all(r.id != i or r.robot != robot for r in self._requests)
        }
        if m.help_kind == HelpReason.STUCK or (
            m.help_kind == HelpReason.VICTIM_UNCERTAIN and not self.victim_uncertain(robot)
        ):
            self._close_request(robot)
        elif m.help is not None:
            # Not settled (the operator dealt with something else): back to the queue.
            m.served = False
        m.fail_streak = 0
        m.collisions.clear()
        m.clear_target()
        agent = self.agents[robot]
        self.features.refresh(view.rows, view.cols, view.time_s)
        self._view = view
        if agent.suspended:
            agent.resume(self._state(robot))


def open_unknown_cells(
    unknown: np.ndarray,
    frontier: np.ndarray,
    region: np.ndarray,
    regions: Any,
    n_regions: int,
) -> np.ndarray:
    """Search left per region: its unknown cells that a frontier cell borders, directly or
    through unknown cells of the same region (4-neighbours).

    Pockets that known walls enclose, which no sensor will see, do not count, nor does the
    unknown of a region nobody can see into yet.

    Args:
        unknown: ``bool [H, W]`` unknown cells of the map.
        frontier: ``bool [H, W]`` frontier cells.
        region: ``int [H, W]`` region per cell (``-1``: none).
        regions: The region indices to count.
        n_regions: Length of the result.

    Returns:
        ``float [n_regions]`` cell counts (0 for regions not asked for).
    """
    out = np.zeros(n_regions)
    touch = ndimage.binary_dilation(frontier, structure=np.ones((3, 3), bool))
    # Each region on its bounding box only: one pass over the grid, not one per region (a
    # 100-sub-scene scene asks for up to 100).
    boxes = ndimage.find_objects(np.where(region >= 0, region + 1, 0))
    for g in regions:
        g = int(g)
        box = boxes[g] if g < len(boxes) else None
        if box is None:
            continue
        lab, k = ndimage.label(unknown[box] & (region[box] == g))
        if k == 0:
            continue
        hit = np.unique(lab[touch[box] & (lab > 0)])
        if hit.size:
            out[g] = np.count_nonzero(np.isin(lab, hit))
    return out


def _detect(frame: Any) -> list[Any]:
    """Victim candidates of a camera frame (empty if the detector is not available)."""
    try:
        from usarteam.perception import detect_victims  # type: ignore[attr-defined]
    except ImportError:
        return []
    return list(detect_victims(frame))


def _cell_of(cand: Any) -> tuple[int, int]:
    cell = getattr(cand, "cell", None)
    if cell is not None:
        return int(cell[0]), int(cell[1])
    return int(cand.row), int(cand.col)
