"""The paper's MAXQ task hierarchy for a USAR robot team (Fig. 1), on :mod:`usarteam.maxq`.

::

    Root ── Select_k (k < K_root) ─ bind SSS_i to candidate sub-scene k  (zero time)
         └─ SSS ── NUR ── Aim_k (k < K_nur) ─ bind an exploration target  (zero time)
                │      ├─ NG(step) ── RotL, RotR, Fwd, Bwd, Wait   (one cell along D_E)
                │      ├─ Standby                                           (zero time)
                │      └─ LowHC ── RotL, RotR, Fwd, Bwd, Wait   (the operator drives NG)
                ├─ VI ─── NG(step), Tag, LowHC
                ├─ ESS                                                       (zero time)
                └─ HighHC ── RotL, RotR, Fwd, Bwd, Tag, Wait    (the operator does NUR/VI)

``SSS`` is the paper's ``SSS_i``: its parameter ``i`` (the sub-scene) is bound by Root's choice
of a ``Select_k`` action among the ``K_root`` candidate sub-scenes the features rank (nearest
first, preferring ones nobody searches). Binding by a zero-time action rather than one node
per sub-scene keeps the tables independent of the number of sub-scenes and lets what is learned
in one scene carry over to any other; the same holds for ``NUR``'s choice of target (the
desired exploration direction ``D_E`` handed to NG is then part of NG's state, as in the paper's
``S_NG(C_l, D_E, D_xy, L_V)``).

State functions (the keys of the completion tables; :class:`RobotState` computes them):

- ``S_Root``: per candidate sub-scene: status (never searched / being searched / searched
  before), robots already there (0 / 1 / 2+), distance class, frontier-size class, victim
  evidence. ``A_o,Root`` enters through the robots-there count.
- ``S_SSS_i``: frontier class of the sub-scene's merged map ``M_G,i``, whether the robot is
  inside it, victim candidates waiting, and ``A_o,SSS_i``: how many others in the sub-scene run
  NUR (0 / 1 / 2+) and VI (0 / 1+), through :class:`usarteam.maxq.Team` groups.
- ``S_NUR``: per candidate target: distance class, cluster-size class, claimed by another
  robot, inside the sub-scene; ``A_o,NUR``: others in the sub-scene running NG (0 / 1 / 2+).
- ``S_VI``: the candidate's confidence band, distance class, whether the robot faces it.
- ``S_NG``: the desired direction relative to the heading (8), the front cell's class (open,
  climbable, blocked, unknown, another robot), whether the front-left / front-right / back
  cells are blocked, whether the front cell is unvisited and whether the turning bonus is
  still to be had on this cell; the path-length class for the completion tables. Besides the
  paper's rotate / forward / backward, NG may ``Wait`` (one STANDBY) for a robot in its way.

NG navigates one cell along ``D_E`` (rotating as needed, then moving), so its completion
values span a few primitives and stay accurate; NUR calls it again for the next cell. Its
parameter ``step`` is the parity of the robot's move count: a subtask that has just ended is
terminal in that very state and MAXQ could not choose it again, so NUR alternates between
``NG(step=0)`` and ``NG(step=1)`` (the two share the primitives' values).

HC subtasks are *available only when a trigger holds* (stuck for LowHC, a victim candidate in
the uncertain band for HighHC); with the ``help_when_triggered`` shield they are then the only
choice: the robot waits (``Wait`` = STANDBY) until the operator takes over or the request times
out. While the operator drives, the agent is suspended and the operator's primitives train the
tables through ``observe_external``.

Shields. Every hand-written rule that removes or replaces a learned choice is a named shield
(:data:`SHIELDS`), switched on or off in :class:`HierarchyConfig` (recorded in the model file):
``shielded`` has them all on, ``paper`` none. Masks for what is impossible or meaningless are
not shields. The callables read the controller only through :class:`StateQueries`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Protocol

from usarteam.control.features import BLOCKED, CLIMB, FREE, ROBOT, dist_class
from usarteam.control.rewards import DEFAULT_REWARDS, PAPER_REWARDS, RewardTable
from usarteam.maxq import Call, Hierarchy, Primitive, Subtask, constant_key
from usarteam.world.types import Primitive as WorldPrimitive

__all__ = [
    "CONFIGS",
    "LOGICAL",
    "PAPER_CONFIG",
    "SHIELDED",
    "SHIELDED_CONFIG",
    "SHIELDS",
    "TURN_LEFT",
    "TURN_RIGHT",
    "WORLD_ACTION",
    "CandidateView",
    "HierarchyConfig",
    "Logical",
    "LogicalAction",
    "MemoryView",
    "RobotState",
    "StateQueries",
    "build_hierarchy",
]


SHIELDS: dict[str, str] = {
    "free_first": "Root is offered only sub-scenes no other robot is bound to while one of them "
    "has a reachable frontier (occupied ones once none is free).",
    "join_gain": "Of those, Root is offered only the sub-scenes where the robot saves the "
    "search at least SemiConfig.join_gain_fraction of the best saving (time-saved rule).",
    "nearest_cluster": "NUR is offered only the nearest frontier cluster of its sub-scene as "
    "the exploration target (Aim_0), not a choice among nur_candidates clusters.",
    "forward_when_free": "NG may not rotate while the robot faces a free cell in the desired "
    "direction D_E: only Fwd / Bwd remain.",
    "back_up_behind": "With D_E straight behind a free cell (and nothing new for the camera "
    "there), NG's only choice is Bwd.",
    "no_undo_turn": "NG may not undo its last rotation (for the same D_E) before the robot "
    "has moved.",
    "wait_only_for_robot": "NG's Wait is offered only while another robot stands (or drives "
    "into) the cell in front.",
    "victim_interrupts": "A victim candidate of the robot ends NUR at once (SSS then "
    "chooses VI or HighHC); without it a candidate waits until NUR ends (Standby).",
    "help_when_triggered": "While a help trigger holds (stuck; a victim candidate in the "
    "uncertain band) the HC subtask is the only choice; without it HC is one more learned "
    "option next to the others.",
}
"""Every hand-written rule that removes or replaces a learned choice, one line each.

Masks for what is impossible or meaningless (tagging with no candidate, navigating without a
target, a zero-time exit before any primitive in the sub-scene) are not shields: they hold in
every configuration."""

SHIELDED: frozenset[str] = frozenset(SHIELDS)
"""All shields on: the ``shielded`` configuration."""


@dataclass(frozen=True)
class HierarchyConfig:
    """Shape of the hierarchy and the shields on its choices (part of a model's identity)."""

    root_candidates: int = 3
    """Number of ``Select_k`` children of Root."""
    nur_candidates: int = 1
    """Number of ``Aim_k`` children of NUR (the exploration targets NUR chooses among)."""
    shields: frozenset[str] = SHIELDED
    """The shields that are on (names of :data:`SHIELDS`)."""
    name: str = "shielded"
    """Name of the configuration (``shielded``, ``paper`` or any other)."""
    rewards: RewardTable = DEFAULT_REWARDS
    """The reward table the configuration learns with (in training and online): part of the
    model's identity, since values learned under one table mean nothing under another."""

    def __post_init__(self) -> None:
        shields = frozenset(self.shields)
        unknown = sorted(shields - SHIELDED)
        if unknown:
            raise ValueError(
                f"HierarchyConfig.shields: unknown shield(s) {unknown}; valid: {sorted(SHIELDED)}"
            )
        object.__setattr__(self, "shields", shields)
        if self.root_candidates < 1 or self.nur_candidates < 1:
            raise ValueError(
                "root_candidates and nur_candidates must be >= 1, got "
                f"{self.root_candidates} and {self.nur_candidates}"
            )

    def shield(self, name: str) -> bool:
        """Whether shield ``name`` is on.

        Raises:
            ValueError: If ``name`` is not a shield.
        """
        if name not in SHIELDS:
            raise ValueError(f"unknown shield {name!r}; valid: {sorted(SHIELDED)}")
        return name in self.shields

    def identity(self) -> dict[str, object]:
        """What a model file records of the configuration (compared on loading); the reward
        table only when it is not :data:`~usarteam.control.rewards.DEFAULT_REWARDS`."""
        out: dict[str, object] = {
            "name": self.name,
            "root_candidates": int(self.root_candidates),
            "nur_candidates": int(self.nur_candidates),
            "shields": sorted(self.shields),
        }
        if self.rewards != DEFAULT_REWARDS:
            out["rewards"] = dict(self.rewards.as_rows())
        return out

    @classmethod
    def from_identity(cls, data: dict[str, object]) -> HierarchyConfig:
        """The inverse of :meth:`identity`.

        Raises:
            ValueError: If ``data`` is not a configuration identity.
        """
        try:
            table = data.get("rewards")
            rewards = (
                DEFAULT_REWARDS
                if table is None
                else RewardTable(**{str(k): float(v) for k, v in table.items()})  # type: ignore[attr-defined]
            )
            return cls(
                root_candidates=int(data["root_candidates"]),  # type: ignore[call-overload]
                nur_candidates=int(data["nur_candidates"]),  # type: ignore[call-overload]
                shields=frozenset(str(x) for x in data["shields"]),  # type: ignore[attr-defined]
                name=str(data["name"]),
                rewards=rewards,
            )
        except (KeyError, TypeError, AttributeError, ValueError) as exc:
            raise ValueError(f"not a hierarchy configuration: {data!r} ({exc})") from None


SHIELDED_CONFIG = HierarchyConfig()
"""The shielded configuration: every shield on, NUR bound to the nearest cluster."""

PAPER_CONFIG = HierarchyConfig(
    nur_candidates=3, shields=frozenset(), name="paper", rewards=PAPER_REWARDS
)
"""The paper's configuration: no shield; Root's sub-scene, NUR's target among three
clusters, NG's primitive, Standby, VI and HC are all learned choices of Fig. 1; the paper's
NG rewards without the heading shaping (:data:`~usarteam.control.rewards.PAPER_REWARDS`)."""

CONFIGS: dict[str, HierarchyConfig] = {"shielded": SHIELDED_CONFIG, "paper": PAPER_CONFIG}
"""The named configurations (``usarteam train --config NAME``)."""


WORLD_ACTION: dict[str, WorldPrimitive] = {
    "RotL": WorldPrimitive.ROTATE_LEFT,
    "RotR": WorldPrimitive.ROTATE_RIGHT,
    "Fwd": WorldPrimitive.FORWARD,
    "Bwd": WorldPrimitive.BACKWARD,
    "Tag": WorldPrimitive.TAG,
    "Wait": WorldPrimitive.STANDBY,
}
"""Hierarchy primitives the world executes, and the world primitive each one is."""

NAME_OF_WORLD: dict[int, str] = {int(v): k for k, v in WORLD_ACTION.items()}
"""World primitive -> hierarchy primitive name (for the operator's primitives)."""


class Logical(IntEnum):
    """Zero-time primitives the controller executes itself (no world primitive)."""

    SELECT = 0
    """Root's ``Select_k``: bind SSS to candidate sub-scene ``k``."""
    AIM = 1
    """NUR's ``Aim_k``: bind candidate exploration target ``k``."""
    STANDBY = 2
    """NUR's ``Standby``: end the exploration of the sub-scene."""
    EXIT = 3
    """SSS's ``ESS``: exit the sub-scene."""


@dataclass(frozen=True)
class LogicalAction:
    """The ``action`` of a zero-time hierarchy primitive."""

    kind: Logical
    """What it does."""
    slot: int = 0
    """The candidate it binds (``SELECT`` / ``AIM``)."""


LOGICAL = frozenset({"ESS", "Standby"})
"""Names of the zero-time primitives besides ``Select_k`` / ``Aim_k``."""

TURN_LEFT, TURN_RIGHT = 1, 2
"""Values of the controller's per-robot ``last_turn`` (0: none since the last move)."""

_DIST_BOUNDS_ROOT = (10.0, 25.0)
_DIST_BOUNDS_NUR = (3.0, 8.0, 16.0)
_DIST_BOUNDS_PATH = (1.0, 3.0, 7.0)


class MemoryView(Protocol):
    """What the hierarchy reads of the controller's memory of one robot."""

    assigned: int | None
    """Sub-scene SSS is bound to (``None``: none)."""
    exited: bool
    """ESS was executed since the binding."""
    standby: bool
    """Standby was executed since the binding."""
    target: int
    """Flat cell of NG's target (``-1``: none)."""
    desired: int
    """The desired direction ``D_E`` (heading 0..7; ``-1``: none)."""
    moves: int
    """Successful moves so far."""
    moves_in_sss: int
    """World primitives since the sub-scene was bound."""
    last_turn: int
    """Last rotation since the last move (``TURN_LEFT`` / ``TURN_RIGHT``, 0: none)."""
    turn_desired: int
    """The ``D_E`` that rotation was made for."""

    def path_left(self) -> int:
        """Path length to NG's target in cells (0 without a target)."""
        ...


class CandidateView(Protocol):
    """What the hierarchy reads of a victim candidate."""

    row: int
    col: int
    band: int


class StateQueries(Protocol):
    """The queries the hierarchy's state functions and masks ask of a controller.

    :class:`usarteam.control.semi.SemiAutonomousController` answers them; the hierarchy needs
    nothing else of it.
    """

    hconfig: HierarchyConfig
    rewards: RewardTable
    memory: Sequence[MemoryView]

    def heading(self, robot: int) -> int: ...
    def has_work(self, robot: int) -> bool: ...
    def sub_scenes_with_work(self) -> int: ...
    def region_candidates(self, robot: int) -> list[tuple[int, tuple[int, ...]]]: ...
    def region_frontiers_for(self, robot: int, region: int) -> int: ...
    def robot_region(self, robot: int) -> int: ...
    def has_claimed(self, robot: int) -> bool: ...
    def claimed_candidate(self, robot: int) -> CandidateView | None: ...
    def victim_uncertain(self, robot: int) -> bool: ...
    def stuck(self, robot: int) -> bool: ...
    def target_candidates(self, robot: int) -> list[tuple[int, tuple[int, ...]]]: ...
    def local_cells(self, robot: int) -> tuple[int, ...]: ...
    def front_visited(self, robot: int) -> bool: ...
    def bonus_used(self, robot: int) -> bool: ...
    def distance_to_cell(self, robot: int, row: int, col: int) -> float: ...
    def faces(self, robot: int, row: int, col: int) -> bool: ...
    def can_tag(self, robot: int, cand: Any) -> bool: ...
    def camera_would_see_new(self, robot: int, heading: int) -> bool: ...
    def joint_exit_choice(self, robot: int) -> str | None: ...
    def robots_in_group(self, robot: int) -> int: ...


class RobotState:
    """The MAXQ state of one robot at one decision: lazily computed, memoised features.

    Built by the controller for every decision; the hierarchy's callables read it. Nothing in
    it is ground truth: it is made of the team map, the INS poses and the controller's memory.
    """

    __slots__ = (
        "_aim",
        "_local",
        "_ngkey",
        "_root",
        "_sss",
        "ctrl",
        "mem",
        "robot",
    )

    def __init__(self, ctrl: StateQueries, robot: int) -> None:
        self.ctrl = ctrl
        self.robot = robot
        self.mem = ctrl.memory[robot]
        self._root: list[tuple[int, tuple[int, ...]]] | None = None
        self._aim: list[tuple[int, tuple[int, ...]]] | None = None
        self._sss: tuple[int, int, int] | None = None
        self._local: tuple[int, ...] | None = None
        self._ngkey: tuple[int, ...] | None = None

    # -- Root -------------------------------------------------------------------------------

    def all_searched(self) -> bool:
        """Root's termination: nothing left this robot can search (no reachable frontier,
        no victim candidate waiting)."""
        return not self.ctrl.has_work(self.robot)

    def root_candidates(self) -> list[tuple[int, tuple[int, ...]]]:
        """``[(region, key)]`` of the sub-scenes Root may bind (empty while one is bound)."""
        if self._root is None:
            if self.mem.assigned is not None:
                self._root = []
            else:
                self._root = self.ctrl.region_candidates(self.robot)
        return self._root

    def select_key(self, k: int) -> tuple[int, ...]:
        cands = self.root_candidates()
        return cands[k][1] if k < len(cands) else ()

    def root_progress_key(self) -> int:
        """Class of how many sub-scenes still have reachable frontiers (0, 1-2, 3+)."""
        n = self.ctrl.sub_scenes_with_work()
        return 0 if n == 0 else (1 if n <= 2 else 2)

    # -- SSS --------------------------------------------------------------------------------

    def sss(self) -> tuple[int, int, int]:
        """``(frontier class, inside, victims waiting)`` of the bound sub-scene."""
        if self._sss is None:
            reg = self.mem.assigned
            if reg is None:
                self._sss = (0, 0, 0)
            else:
                n = int(self.ctrl.region_frontiers_for(self.robot, reg))
                fcls = 0 if n == 0 else (1 if n <= 5 else (2 if n <= 20 else 3))
                inside = int(self.ctrl.robot_region(self.robot) == reg)
                vic = int(self.ctrl.has_claimed(self.robot))
                self._sss = (fcls, inside, vic)
        return self._sss

    # -- NUR --------------------------------------------------------------------------------

    def aim_candidates(self) -> list[tuple[int, tuple[int, ...]]]:
        """``[(flat target cell, key)]`` of the exploration targets NUR may bind (empty while
        NG has a valid target)."""
        if self._aim is None:
            if self.mem.target >= 0:
                self._aim = []
            else:
                self._aim = self.ctrl.target_candidates(self.robot)
        return self._aim

    def aim_key(self, k: int) -> tuple[int, ...]:
        cands = self.aim_candidates()
        return cands[k][1] if k < len(cands) else ()

    # -- NG ---------------------------------------------------------------------------------

    def local(self) -> tuple[int, ...]:
        """The 8 surrounding cells' local classes, relative to the heading."""
        if self._local is None:
            self._local = self.ctrl.local_cells(self.robot)
        return self._local

    def desired_rel(self) -> int:
        """Desired direction relative to the heading (0..7; 0 = straight ahead), 0 if none."""
        d = self.mem.desired
        if d < 0:
            return 0
        return (d - int(self.ctrl.heading(self.robot))) % 8

    def ng_key(self) -> tuple[int, ...]:
        if self._ngkey is None:
            self._ngkey = self._compute_ng_key()
        return self._ngkey

    def _compute_ng_key(self) -> tuple[int, ...]:
        loc = self.local()
        front = loc[0]
        fvis = int(front in (FREE, CLIMB) and not self.ctrl.front_visited(self.robot))
        return (
            self.desired_rel(),
            front,
            int(loc[1] in (BLOCKED, ROBOT)),
            int(loc[7] in (BLOCKED, ROBOT)),
            int(loc[4] in (BLOCKED, ROBOT)),
            fvis,
            int(not self.ctrl.bonus_used(self.robot)),
        )

    def path_class(self) -> int:
        return dist_class(float(self.mem.path_left()), _DIST_BOUNDS_PATH)

    # -- VI ---------------------------------------------------------------------------------

    def vi_key(self) -> tuple[int, ...]:
        c = self.ctrl.claimed_candidate(self.robot)
        if c is None:
            return ()
        d = self.ctrl.distance_to_cell(self.robot, c.row, c.col)
        return (c.band, dist_class(d, (2.0, 5.0)), int(self.ctrl.faces(self.robot, c.row, c.col)))


# ---------------------------------------------------------------------------- callables
# Every callable takes the state (and the node's bound parameters, unused: the hierarchy binds
# its parameters through Select_k / Aim_k instead).


def _root_terminal(s: RobotState, p: Any) -> bool:
    return s.all_searched()


def _root_pseudo(s: RobotState, p: Any) -> float:
    return s.ctrl.rewards.all_searched_pseudo if s.all_searched() else 0.0


def _root_available(s: RobotState, p: Any) -> Sequence[bool]:
    k_root = s.ctrl.hconfig.root_candidates
    if s.mem.assigned is not None:
        return [False] * k_root + [True]
    n = len(s.root_candidates())
    return [k < n for k in range(k_root)] + [False]


def _sss_terminal(s: RobotState, p: Any) -> bool:
    return s.mem.assigned is None or s.mem.exited


def _sss_key(s: RobotState, p: Any) -> tuple[int, int, int]:
    return s.sss()


def _sss_available(s: RobotState, p: Any) -> Sequence[bool]:
    # Children: NUR, VI, ESS, HighHC. Shield help_when_triggered: HighHC is the only choice
    # while its trigger holds; without it HighHC is offered next to the others.
    uncertain = s.ctrl.victim_uncertain(s.robot)
    if uncertain and s.ctrl.hconfig.shield("help_when_triggered"):
        return [False, False, False, True]
    vi = s.ctrl.has_claimed(s.robot)
    # ESS before the sub-scene is done needs one world primitive in it (no zero-time cycles).
    ess = s.mem.moves_in_sss > 0 or (s.sss()[0] == 0 and not vi)
    nur = not s.mem.standby
    if ess and nur:
        # Eq. 12: whether to leave or keep exploring is the sub-team's decision.
        joint = s.ctrl.joint_exit_choice(s.robot)
        if joint == "NUR":
            ess = False
        elif joint == "ESS":
            nur = False
    return [nur, vi, ess, uncertain]


def _sss_coordination(others: tuple[str, ...]) -> tuple[int, int]:
    nur = sum(1 for o in others if o == "NUR")
    vi = sum(1 for o in others if o == "VI")
    return (min(nur, 2), min(vi, 1))


def _nur_terminal(s: RobotState, p: Any) -> bool:
    # Shield victim_interrupts: a victim candidate interrupts exploration (SSS then chooses
    # VI or HighHC); without it a candidate waits until NUR ends (Standby).
    if s.mem.standby or s.mem.assigned is None:
        return True
    if not s.ctrl.hconfig.shield("victim_interrupts"):
        return False
    return s.ctrl.has_claimed(s.robot) or s.ctrl.victim_uncertain(s.robot)


def _nur_available(s: RobotState, p: Any) -> Sequence[bool]:
    # Children: Aim_0..Aim_{K-1}, NG(step=0), NG(step=1), Standby, LowHC.
    k_nur = s.ctrl.hconfig.nur_candidates
    stuck = s.ctrl.stuck(s.robot)
    if stuck and s.ctrl.hconfig.shield("help_when_triggered"):
        return [False] * (k_nur + 3) + [True]
    n = len(s.aim_candidates())
    has_target = s.mem.target >= 0
    par = s.mem.moves % 2
    standby = s.mem.moves_in_sss > 0 or (n == 0 and not has_target)
    return [(not has_target) and k < n for k in range(k_nur)] + [
        has_target and par == 0,
        has_target and par == 1,
        standby,
        stuck,
    ]


def _nur_coordination(others: tuple[str, ...]) -> int:
    return min(sum(1 for o in others if o == "NG"), 2)


def _vi_terminal(s: RobotState, p: Any) -> bool:
    return not s.ctrl.has_claimed(s.robot)


def _vi_available(s: RobotState, p: Any) -> Sequence[bool]:
    # Children: NG(step=0), NG(step=1), Tag, LowHC.
    stuck = s.ctrl.stuck(s.robot)
    if stuck and s.ctrl.hconfig.shield("help_when_triggered"):
        return [False, False, False, True]
    c = s.ctrl.claimed_candidate(s.robot)
    can_tag = c is not None and s.ctrl.can_tag(s.robot, c)
    has_target = s.mem.target >= 0
    par = s.mem.moves % 2
    return [has_target and par == 0, has_target and par == 1, can_tag, stuck]


def _ng_available(s: RobotState, p: Any) -> Sequence[bool]:
    # Children: RotL, RotR, Fwd, Bwd, Wait. Every mask here is a shield (HierarchyConfig).
    key = s.ng_key()
    front = key[1]
    m = s.mem
    hc = s.ctrl.hconfig
    # forward_when_free: no turning away from a free cell in the desired direction, so that
    # every NG call ends in a move even where the values have not settled.
    if hc.shield("forward_when_free") and m.desired >= 0 and key[0] == 0 and front in (FREE, CLIMB):
        return [False, False, True, True, False]
    # back_up_behind: D_E straight behind a free cell: back into it (one primitive) rather
    # than turn round (four rotations, then a move), unless the camera, turned round, would
    # see something new there (backing, it looks where the robot has been).
    if (
        hc.shield("back_up_behind")
        and m.desired >= 0
        and key[0] == 4
        and s.local()[4] in (FREE, CLIMB)
        and not s.ctrl.camera_would_see_new(s.robot, (int(s.ctrl.heading(s.robot)) + 4) % 8)
    ):
        return [False, False, False, True, False]
    undo = hc.shield("no_undo_turn") and m.turn_desired == m.desired
    return [
        not (undo and m.last_turn == TURN_RIGHT),
        not (undo and m.last_turn == TURN_LEFT),
        True,
        True,
        front == ROBOT or not hc.shield("wait_only_for_robot"),
    ]


def _ng_terminal(s: RobotState, p: Any) -> bool:
    # NG(step) navigates one cell: it ends when the robot has moved (the parity of its move
    # count changed) or when the target is gone.
    return s.mem.target < 0 or s.mem.moves % 2 != p["step"]


def _hc_low_terminal(s: RobotState, p: Any) -> bool:
    return not s.ctrl.stuck(s.robot)


def _hc_high_terminal(s: RobotState, p: Any) -> bool:
    return not s.ctrl.victim_uncertain(s.robot)


def _only_wait(n: int) -> Any:
    mask = [False] * (n - 1) + [True]

    def available(s: RobotState, p: Any) -> Sequence[bool]:
        return mask

    return available


def _ng_key(s: RobotState, p: Any) -> tuple[int, ...]:
    return s.ng_key()


def _ng_c_key(s: RobotState, p: Any) -> tuple[int, ...]:
    k = s.ng_key()
    return (k[0], k[1], k[4], k[5], k[6])


def _prim_ng_key(s: RobotState) -> tuple[int, ...]:
    k = s.ng_key()
    # V(a, s) of a navigation primitive: desired direction, front class, back blocked, front
    # unvisited (what its reward depends on); the side cells only matter for what follows.
    return (k[0], k[1], k[4], k[5], k[6])


def _ess_key(s: RobotState) -> tuple[int, int]:
    fcls, _, vic = s.sss()
    k = s.ctrl.robots_in_group(s.robot)
    return (int(fcls == 0 and not vic), min(k, 3))


def _standby_key(s: RobotState) -> int:
    return int(s.sss()[0] == 0)


def _tag_key(s: RobotState) -> tuple[int, ...]:
    return s.vi_key()


def _aim_v_key(k: int) -> Any:
    def key(s: RobotState) -> tuple[int, ...]:
        return s.aim_key(k)

    return key


def _const(s: Any, p: Any = None) -> tuple[()]:
    return ()


def build_hierarchy(config: HierarchyConfig = HierarchyConfig()) -> Hierarchy:
    """The USAR task hierarchy (see the module docstring for its shape and state functions).

    Args:
        config: Numbers of candidate sub-scenes and targets.

    Returns:
        A validated :class:`usarteam.maxq.Hierarchy` whose callables expect
        :class:`RobotState` states (of a controller answering :class:`StateQueries`).
    """
    k_root, k_nur = int(config.root_candidates), int(config.nur_candidates)
    prims = [
        Primitive("RotL", WORLD_ACTION["RotL"], abstraction=_prim_ng_key),
        Primitive("RotR", WORLD_ACTION["RotR"], abstraction=_prim_ng_key),
        Primitive("Fwd", WORLD_ACTION["Fwd"], abstraction=_prim_ng_key),
        Primitive("Bwd", WORLD_ACTION["Bwd"], abstraction=_prim_ng_key),
        Primitive("Tag", WORLD_ACTION["Tag"], abstraction=_tag_key),
        Primitive("Wait", WORLD_ACTION["Wait"], abstraction=constant_key),
        Primitive("ESS", LogicalAction(Logical.EXIT), abstraction=_ess_key),
        Primitive("Standby", LogicalAction(Logical.STANDBY), abstraction=_standby_key),
    ]
    # Select_k / Aim_k are slots for "the k-th candidate": the keys describe the candidate,
    # the slot means nothing, so all slots learn one table (V here, C in Root / NUR below).
    prims += [
        Primitive(
            f"Select{k}",
            LogicalAction(Logical.SELECT, k),
            abstraction=constant_key,
            value_table="Select",
        )
        for k in range(k_root)
    ]
    # Binding a target is charged its path's progress potential, so V(Aim_k) depends on the
    # candidate (its distance class is in the key).
    prims += [
        Primitive(
            f"Aim{k}", LogicalAction(Logical.AIM, k), abstraction=_aim_v_key(k), value_table="Aim"
        )
        for k in range(k_nur)
    ]
    selects = [tuple(f"Select{k}" for k in range(k_root))] if k_root > 1 else []
    aims = [tuple(f"Aim{k}" for k in range(k_nur))] if k_nur > 1 else []
    # NG(step=0) and NG(step=1) differ only by the parity that lets NUR call NG again.
    ng_pair = ("NG(step=0)", "NG(step=1)")

    def select_key_fn(k: int) -> Any:
        def key(s: RobotState, p: Any) -> tuple[int, ...]:
            return s.select_key(k)

        return key

    def aim_key_fn(k: int) -> Any:
        def key(s: RobotState, p: Any) -> tuple[int, ...]:
            return s.aim_key(k)

        return key

    root = Subtask(
        "Root",
        children=[f"Select{k}" for k in range(k_root)] + ["SSS"],
        terminal=_root_terminal,
        abstraction=lambda s, p: s.root_progress_key(),
        child_abstractions={f"Select{k}": select_key_fn(k) for k in range(k_root)},
        pseudo_reward=_root_pseudo,
        available=_root_available,
        shared_completions=selects,
    )
    sss = Subtask(
        "SSS",
        children=["NUR", "VI", "ESS", "HighHC"],
        terminal=_sss_terminal,
        abstraction=_sss_key,
        available=_sss_available,
        coordination=_sss_coordination,
    )
    ng_calls = [Call("NG", {"step": 0}), Call("NG", {"step": 1})]
    nur = Subtask(
        "NUR",
        children=[f"Aim{k}" for k in range(k_nur)] + [*ng_calls, "Standby", "LowHC"],
        terminal=_nur_terminal,
        abstraction=lambda s, p: s.path_class(),
        child_abstractions={
            **{f"Aim{k}": aim_key_fn(k) for k in range(k_nur)},
            "Standby": lambda s, p: s.sss()[0],
            "LowHC": _const,
        },
        available=_nur_available,
        coordination=_nur_coordination,
        shared_completions=[*aims, ng_pair],
    )
    vi = Subtask(
        "VI",
        children=[*ng_calls, "Tag", "LowHC"],
        terminal=_vi_terminal,
        abstraction=lambda s, p: s.vi_key(),
        child_abstractions={"LowHC": _const},
        available=_vi_available,
        shared_completions=[ng_pair],
    )
    ng = Subtask(
        "NG",
        children=["RotL", "RotR", "Fwd", "Bwd", "Wait"],
        terminal=_ng_terminal,
        abstraction=_ng_c_key,
        params=("step",),
        available=_ng_available,
    )
    low = Subtask(
        "LowHC",
        children=["RotL", "RotR", "Fwd", "Bwd", "Wait"],
        terminal=_hc_low_terminal,
        abstraction=_const,
        available=_only_wait(5),
    )
    high = Subtask(
        "HighHC",
        children=["RotL", "RotR", "Fwd", "Bwd", "Tag", "Wait"],
        terminal=_hc_high_terminal,
        abstraction=_const,
        available=_only_wait(6),
    )
    return Hierarchy("Root", [*prims, root, sss, nur, vi, ng, low, high])
