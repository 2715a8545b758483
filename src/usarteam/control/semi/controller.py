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

from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from usarteam.control.base import (
    Command,
    HelpReason,
    HelpRequest,
    Mode,
    SupervisedController,
    TeamView,
)
from usarteam.control.choices import ChoiceCounter
from usarteam.control.features import CameraCoverage, TeamFeatures, local_cells
from usarteam.control.hierarchy import (
    NAME_OF_WORLD,
    TURN_LEFT,
    TURN_RIGHT,
    Logical,
    LogicalAction,
    RobotState,
    build_hierarchy,
)
from usarteam.control.semi.allocation import SubSceneAllocation
from usarteam.control.semi.bookkeeping import RewardBookkeeping
from usarteam.control.semi.config import SemiConfig
from usarteam.control.semi.help import HelpRequests
from usarteam.control.semi.memory import RobotMemory
from usarteam.control.semi.targets import NavigationTargets
from usarteam.control.semi.victims import VictimCandidateRecord, VictimCandidates
from usarteam.maxq import (
    AgentConfig,
    Constant,
    EpsilonGreedy,
    Greedy,
    Hierarchy,
    MaxQAgent,
    MaxQTables,
    Team,
)
from usarteam.perception.terrain import TerrainObservation
from usarteam.scene.cells import HEADING_DELTAS, CellClass
from usarteam.world.types import Primitive, StepResult

__all__ = ["SemiAutonomousController"]

_DEFAULT_CONFIG = SemiConfig()

_MAX_EMPTY_CYCLES = 2
"""Sub-scene exits (ESS) one decision may take without a world primitive before the robot
waits (the empty-cycle rule of :meth:`SemiAutonomousController.act`, ``docs/control.md``)."""

_MAX_ZERO_TIME = 256
"""Zero-time primitives (Select, Aim, Standby, ESS) one decision may take before it is an
error: each failed Aim gives its target up, so a decision binds a target or runs out of them."""


class SemiAutonomousController(
    VictimCandidates,
    SubSceneAllocation,
    NavigationTargets,
    HelpRequests,
    RewardBookkeeping,
    SupervisedController,
):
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
        config: SemiConfig = _DEFAULT_CONFIG,
        tables: MaxQTables | str | Path | None = "shipped",
        *,
        oracle: Any = None,
        hierarchy: Hierarchy | None = None,
    ) -> None:
        self.config = config
        self.hconfig = config.hierarchy
        self.rewards = config.rewards if config.rewards is not None else self.hconfig.rewards
        self.hierarchy = hierarchy if hierarchy is not None else build_hierarchy(config.hierarchy)
        if isinstance(tables, MaxQTables):
            self.tables = tables
        elif tables is None:
            self.tables = MaxQTables(self.hierarchy)
        else:
            from usarteam.control.model import load_model, shipped_model_path

            path = shipped_model_path(self.hconfig.name) if tables == "shipped" else Path(tables)
            self.tables = load_model(path, self.hierarchy, self.hconfig).tables
        self.oracle = oracle
        self.training = config.learn_online
        self.agents: list[MaxQAgent] = []
        self.memory: list[RobotMemory] = []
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
        self.empty_cycles = 0
        """Decisions ended by the empty-cycle rule (see :meth:`act`)."""
        self.reward_log: list[tuple[int, float]] = []
        """``(robot, reward)`` of every primitive observed (own and operator's)."""
        self._bands = self._band_thresholds()
        self._in_joint = False
        self.choices = ChoiceCounter(self.hierarchy)
        """The learned-choice counter of the current mission (all robots)."""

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
        self.choices = ChoiceCounter(self.hierarchy)
        for i in range(n):
            tables = self.tables if cfg.shared_tables else self.tables.copy()
            agent = MaxQAgent(
                self.hierarchy, acfg, rngs[i], tables=tables, team=self.team, agent_id=i
            )
            agent.training = self.training
            self.choices.attach(agent)
            self.agents.append(agent)
        self.memory = [RobotMemory(i) for i in range(n)]
        for m in self.memory:
            m.collisions = deque(maxlen=cfg.collision_window)
        self.candidates = []
        self._revisits = 0
        """Times the ``revisit_given_up`` end rule opened given-up frontiers again."""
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
            (h, w),
            float(getattr(view, "cell_size_m", 0.5)),
            attempts=cfg.camera_attempts,
            looks=cfg.camera_looks,
            by_side=cfg.look_sides,
        )
        self._interesting: np.ndarray | None = None
        self._interesting_stamp: float | None = None
        self.camera_frames = 0
        self.camera_s = 0.0
        """Wall time spent rendering, detecting and recording camera frames (perception)."""
        self.decisions = 0
        self.empty_cycles = 0
        self.reward_log = []
        self._hall = tm.n_regions - 1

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

    def front_visited(self, robot: int) -> bool:
        r, c = self._front_cell(robot)
        return (not self._inside(r, c)) or bool(self.features.tm.visited_any[r, c])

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

    def local_cells(self, robot: int) -> tuple[int, ...]:
        """The 8 surrounding cells' local classes, relative to the heading (NG's ``C_l``)."""
        f = self.features
        return local_cells(
            f.merged,
            self.others_at(robot),
            int(f.rows[robot]),
            int(f.cols[robot]),
            self.heading(robot),
        )

    def sub_scenes_with_work(self) -> int:
        """Sub-scenes that still have reachable frontiers."""
        return int((self.features.region_frontier_counts > 0).sum())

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
        exits = 0
        for _ in range(_MAX_ZERO_TIME):
            prim = agent.act(state)
            action = prim.action
            if not isinstance(action, LogicalAction):
                return self._issue(robot, prim.name, state, agent_step=True)
            reward = self._logical(robot, action)
            state = self._state(robot)
            agent.observe(reward, state, 0.0)
            if state.all_searched():
                m.done = True
                return self._issue(robot, "Wait", state, agent_step=False)
            if action.kind == Logical.EXIT:
                exits += 1
                if exits >= _MAX_EMPTY_CYCLES:
                    # Empty-cycle rule: every sub-scene Root offers ends at once (Select ->
                    # Standby -> ESS) for this robot; it waits one STANDBY for the team's map
                    # to change instead of cycling through Root without time passing.
                    self.empty_cycles += 1
                    return self._issue(robot, "Wait", state, agent_step=False)
        raise RuntimeError(
            f"robot {robot}: {_MAX_ZERO_TIME} zero-time primitives in a row (stack "
            f"{agent.stack}); a premature ESS / Standby needs a world primitive and a failed Aim "
            "gives its target up, so this is a bug"
        )

    def _logical(self, robot: int, action: LogicalAction) -> float:
        """Execute a zero-time primitive; return its reward."""
        m = self.memory[robot]
        rw = self.rewards
        st = RobotState(self, robot)
        kind = action.kind
        if kind == Logical.SELECT:
            reg = st.root_candidates()[action.slot][0]
            m.assigned = reg
            m.ever_assigned.add(reg)
            m.exited = False
            m.standby = False
            m.moves_in_sss = 0
            m.clear_target()
            self.team.set_group(robot, reg)
            return rw.select
        if kind == Logical.AIM:
            cell = st.aim_candidates()[action.slot][0]
            self._set_target(robot, cell)
            if m.target < 0:
                # No step towards it (an instant's map can close the way): leave it alone for
                # a while, as a target given up, so that the next Aim binds another one.
                self._give_up(robot, cell, team=False)
            # Charge the progress potential of the whole path (see RewardTable.progress); the
            # path's steps stand for its cost (other robots' cells are priced higher).
            cost = float(m.path_len) if m.target >= 0 else 0.0
            return rw.aim - rw.progress * cost
        if kind == Logical.STANDBY:
            done = st.sss()[0] == 0
            m.standby = True
            m.clear_target()
            return rw.standby_done if done else rw.standby_premature
        # Logical.EXIT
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

    def observe(self, result: StepResult, terrain: TerrainObservation, view: TeamView) -> None:
        self._view = view
        f = self.features
        f.refresh(view.rows, view.cols, view.time_s)
        for k in range(result.robots.size):
            robot = int(result.robots[k])
            prim = int(result.primitives[k])
            collided = bool(result.collided[k])
            m = self.memory[robot]
            start = m.start
            own = start is not None and m.agent_busy and NAME_OF_WORLD.get(prim) == start.name
            before: RobotState | None = None
            if not own or start is None:
                before, start = self._operator_start(robot, prim)
            reward = self._reward(robot, prim, collided, start)
            res = start.reserved
            if res is not None and self.reserved[res] == robot:
                self.reserved[res] = -1
            m.start = None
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
            duration = max(0.0, float(result.time_s) - start.time_s)
            if own:
                m.agent_busy = False
                if start.by_agent:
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

    def finished(self, view: TeamView) -> bool:
        f = self.features
        f.refresh(view.rows, view.cols, view.time_s)
        self._view = view
        self._expire_deferred()
        if any(not c.resolved for c in self.candidates):
            return False
        if self._requests:
            return False
        # Frontiers one robot gave up on for a while still count: the mission is over only
        # when no robot can reach any frontier at all (the team's give-ups: the end rule).
        if any(self._own_candidates(i) or f.reachable_for(i).any() for i in range(self.n_robots)):
            return False
        return not self._revisit_given_up()

    def _revisit_given_up(self) -> bool:
        """The ``revisit_given_up`` end rule (``SemiConfig.revisit_given_up``): open the
        frontiers the team gave up on again if some robot can reach one; ``True`` if it did."""
        f = self.features
        if self._revisits >= self.config.revisit_given_up or not f.dead.any():
            return False
        dead = f.dead.copy()
        f.dead[:] = False
        f.invalidate()
        if any(f.reachable_for(i).any() for i in range(self.n_robots)):
            self._revisits += 1
            self._work = {}
            return True
        f.dead[:] = dead
        f.invalidate()
        return False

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
