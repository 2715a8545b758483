"""What the envs reward: one primitive's outcome, as a :class:`Transition`, scored by a
reward function.

The envs describe each completed primitive as a :class:`Transition` (plain facts, taken from
the robot's observation when it was commanded and from the world's outcome) and pass it to a
reward function ``Callable[[Transition], float]``. The default is
:data:`exploration_reward` (:class:`ExplorationReward`: newly classified cells and victims
found pay, small penalties). :func:`table_reward` scores it with
:mod:`usarteam.control.rewards`, the paper's table the MAXQ controller trains on, so an RL
agent and the shipped controller can be judged alike:

- ROTATE_LEFT / ROTATE_RIGHT / FORWARD / BACKWARD: :func:`usarteam.control.rewards.ng_outcome`
  (the paper's NG rewards: +10 avoiding an obstacle, +10 into an unvisited cell in the desired
  direction, -1 a rotation or a move within visited cells, -25 a collision; plus the table's
  shaping terms: path cost gained towards the nearest frontier by a move, turning towards the
  desired direction, moves off it);
- TAG: ``tag_victim`` (+20) when the tag finds a new victim (ground truth: the env judges, the
  agent never sees it), ``wait`` (-1, time lost) on a victim found before, else ``tag_false``
  (-20);
- STANDBY: ``wait`` (-1): time passes, nothing is gained.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from usarteam.control.rewards import DEFAULT_REWARDS, NgOutcome, RewardTable, ng_outcome
from usarteam.world.types import Primitive

__all__ = [
    "NG_PRIMITIVES",
    "ExplorationReward",
    "RewardFn",
    "Transition",
    "earns_bonus",
    "exploration_reward",
    "table_reward",
]

NG_PRIMITIVES = frozenset(
    (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT, Primitive.FORWARD, Primitive.BACKWARD)
)
"""The navigation primitives NG chooses among (scored by ``control.rewards.ng_outcome``)."""


@dataclass(frozen=True)
class Transition:
    """One completed primitive of one robot, as the reward table sees it."""

    robot: int
    """Robot id."""
    primitive: int
    """The :class:`~usarteam.world.types.Primitive` that completed."""
    duration_s: float
    """How long it ran (simulated seconds)."""
    heading_before: int
    """Heading (0..7) when it started."""
    heading_after: int
    """Heading when it completed."""
    desired_direction: int
    """The desired exploration direction relative to ``heading_before`` when the robot was
    commanded (the observation's ``direction``: ``k`` x 45 deg counter-clockwise from ahead;
    ``8`` = none)."""
    collided: bool
    """The move ended in a collision (the robot stayed in place)."""
    moved: bool
    """FORWARD or BACKWARD succeeded: the robot is on a new cell."""
    moved_in_desired_direction: bool
    """A FORWARD / BACKWARD (collided or not) drove along the desired direction."""
    path_progress_cells: float
    """A successful move: path cost to the nearest frontier from the start cell minus from the
    new cell, both on the frontier distance map of command time (one potential, so a move
    along the plan gains its cost and no cycle pays); 0 otherwise or when unreachable."""
    turn_progress_steps: int
    """Rotations: the heading error to the desired direction (of command time) before minus
    after, in 45 deg steps; 0 otherwise."""
    entered_unvisited: bool
    """It moved onto a cell no robot had stood on before."""
    front_blocked_before: bool
    """The cell in front was known non-traversable (NON_CLIMBABLE, VICTIM, off the grid) or
    held another robot when the robot was commanded."""
    faced_unvisited: bool
    """After the primitive, the cell in front is known traversable and unvisited."""
    bonus_used: bool
    """The robot already earned an avoidance or turning bonus on the cell it started from."""
    tag_new_victim: bool
    """TAG only: the tag finds a victim no tag had found before (ground truth: a victim's body
    within one cell of the tagged cell)."""
    tag_found_before: bool
    """TAG only: the tag lies on a victim that an earlier tag already found."""
    new_cells: int = 0
    """Cells this robot's scan after the primitive classified that the team map had not known
    before (the exploration the primitive bought; several robots completing at one instant
    may each count a cell they all saw first)."""

    @property
    def desired_heading(self) -> int | None:
        """The desired direction as an absolute heading (0..7), or ``None`` if there is none."""
        if self.desired_direction >= 8:
            return None
        return (self.heading_before + self.desired_direction) % 8


RewardFn = Callable[[Transition], float]
"""Scores one :class:`Transition`."""


def _ng(t: Transition, table: RewardTable) -> NgOutcome:
    return ng_outcome(
        t.primitive,
        heading_after=t.heading_after,
        desired_direction=t.desired_heading,
        collided=t.collided,
        front_blocked_before=t.front_blocked_before,
        entered_unvisited=t.entered_unvisited,
        moved_in_desired_direction=t.moved_in_desired_direction,
        faced_unvisited=t.faced_unvisited,
        bonus_used=t.bonus_used,
        path_progress_cells=t.path_progress_cells,
        turn_progress_steps=t.turn_progress_steps,
        table=table,
    )


def table_reward(t: Transition, table: RewardTable = DEFAULT_REWARDS) -> float:
    """The paper's reward table, the controller's (see the module docstring)."""
    if t.primitive in NG_PRIMITIVES:
        return _ng(t, table).reward
    if t.primitive == Primitive.TAG:
        if t.tag_new_victim:
            return table.tag_victim
        return table.wait if t.tag_found_before else table.tag_false
    return table.wait


def earns_bonus(t: Transition, table: RewardTable = DEFAULT_REWARDS) -> bool:
    """Whether ``t`` is paid an avoidance / turning bonus (``control.rewards.ng_outcome``).

    The table pays those bonuses once per robot and cell; the env asks this to mark the cell
    as used for the robot.
    """
    if t.primitive not in NG_PRIMITIVES:
        return False
    return _ng(t, table).bonus_paid


@dataclass(frozen=True)
class ExplorationReward:
    """The envs' default reward: exploring pays, and the penalties do not swamp it.

    ``new_cell * new_cells + victim_found * [a tag found a new victim] + false_tag * [a tag
    found none] + collision * [a collision] + per_second * duration_s``. With the defaults a
    move into the unknown (a few newly classified cells) earns about +1 to +3, a collision
    costs 0.5, a tag of no victim 2 (a false tag also walls off a cell), a second 0.02; a
    re-tag of a victim found before costs only the time. Nothing here reads the desired
    direction, so a policy is paid for what it finds, not for following the planner.

    Measured on ``cluttered-96`` (4 layouts, 200 steps; ``benchmarks/env_rewards.py``):
    driving forward whenever the cell ahead is free earns about +26, the nearest-frontier
    explorer +155, turning on the spot -2, a random policy over the four moves about 0.
    """

    new_cell: float = 0.5
    """Per cell the robot's scan newly classified (:attr:`Transition.new_cells`)."""
    victim_found: float = 10.0
    """A TAG that finds a victim no tag had found (ground truth)."""
    false_tag: float = -2.0
    """A TAG within one cell of no victim (ground truth)."""
    collision: float = -0.5
    """A FORWARD / BACKWARD that hit something."""
    per_second: float = -0.02
    """Per simulated second the primitive ran (time is the mission's budget)."""

    def __call__(self, t: Transition) -> float:
        """Score one completed primitive."""
        r = self.new_cell * t.new_cells + self.per_second * t.duration_s
        if t.collided:
            r += self.collision
        if t.primitive == Primitive.TAG:
            if t.tag_new_victim:
                r += self.victim_found
            elif not t.tag_found_before:
                r += self.false_tag
        return float(r)


exploration_reward = ExplorationReward()
"""The default ``reward_fn`` of both envs (:class:`ExplorationReward` with its defaults); the
paper's reward table is :func:`table_reward`."""
