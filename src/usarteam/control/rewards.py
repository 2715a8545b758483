"""The reward table of the USAR MAXQ hierarchy (paper section 3 and Table 1).

Values the paper states are marked *paper*; the others are chosen by the paper's two criteria
(1: reward transitions into desirable states, punish transitions into undesirable ones; 2: size
each reward by the benefit or cost it stands for, so that the learned policies converge to the
intended ones). ``docs/rewards.md`` has the whole table with the reasoning per entry.

The NG reward is a plain function of a transition (:func:`ng_outcome`: the reward and whether
it paid the once-per-cell avoidance / turning bonus) so that the controller, the Gymnasium and
PettingZoo environments and ``benchmarks/ng_flat.py`` score NG alike, through this one path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from usarteam.world.types import Primitive

__all__ = [
    "DEFAULT_REWARDS",
    "PAPER_REWARDS",
    "NgOutcome",
    "RewardTable",
    "heading_error",
    "ng_outcome",
    "ng_reward",
]


@dataclass(frozen=True)
class RewardTable:
    """Every reward the hierarchy hands out, in one place."""

    # -- Root / SSS_i ---------------------------------------------------------------------
    all_searched_pseudo: float = 100.0
    """*paper*: pseudo-reward at Root when every sub-scene has been searched."""
    exit_explored: float = 50.0
    """*paper*: ESS out of a sub-scene with no reachable unexplored cell left; shared r/k
    among the k robots searching it (eq. 8)."""
    exit_premature: float = -10.0
    """*paper*: ESS before all accessible unknown cells of the sub-scene are explored."""
    select: float = 0.0
    """Root binding a sub-scene to SSS (zero-time bookkeeping: no benefit, no cost)."""
    # -- NUR ------------------------------------------------------------------------------
    standby_done: float = 10.0
    """*paper*: NUR completed into Standby (no reachable frontier left in the sub-scene)."""
    standby_premature: float = -10.0
    """Standby while reachable frontiers remain: mirrors ``exit_premature`` (criterion 1)."""
    aim: float = 0.0
    """NUR binding an exploration target (zero-time bookkeeping; the progress potential of
    its path is charged on top, see ``progress``)."""
    # -- VI -------------------------------------------------------------------------------
    tag_victim: float = 20.0
    """Tag of a victim (a candidate confirmed by confidence, by the operator or, in
    training, by the scene): the mission's purpose, worth two newly explored cells' rewards."""
    tag_false: float = -20.0
    """Tag of something that is not a victim: a false alarm costs a rescuer's trip, as much as
    a find is worth (criterion 2)."""
    # -- NG (navigate) --------------------------------------------------------------------
    avoid_obstacle: float = 10.0
    """*paper*: a rotate or backward move that turns away from a blocked cell in front.
    Paid at most once per robot and cell, so that turning back and forth cannot farm it."""
    unvisited_desired: float = 10.0
    """*paper*: moving (or turning to face) into an unvisited cell in the desired
    exploration direction. Rotations earn it once per robot and cell."""
    unvisited_backward: float = 10.0
    """A backward move into an unvisited cell along the desired direction (in place of
    ``unvisited_desired``): the robot backs into new ground that its camera and depth
    sensor, facing away, do not look at."""
    visited: float = -1.0
    """*paper*: a rotation, or a move into an already visited cell (also charged for a move
    that earns no bonus: every primitive costs time)."""
    collision: float = -25.0
    """*paper*: a move into a non-traversable cell or another robot."""
    progress: float = 2.0
    """Per cell of path cost to the target gained (lost) by a move: shaping in the sense of
    Ng et al. (1999), a potential difference, so detours and back-and-forth cost and no cycle
    can pay (criterion 2: it makes the values converge fast). Binding a target (``Aim``)
    costs the potential of its whole path, so far targets are not made attractive."""
    off_course: float = -2.0
    """A move that does not go along the desired direction: NG is to follow D_E (the first
    step of the shortest known path); moving off it earns no progress credit and this
    penalty, so that no back-and-forth can pay (criterion 1)."""
    turn: float = 1.0
    """Per 45 deg a rotation turns towards (away from) the desired direction: the same
    shaping for the heading."""
    # -- HC / waiting ---------------------------------------------------------------------
    wait: float = -1.0
    """One STANDBY while waiting for the operator (time passes, nothing is gained)."""

    def as_rows(self) -> list[tuple[str, float]]:
        """``(name, value)`` for every entry, in declaration order (for docs and logs)."""
        return [(name, float(getattr(self, name))) for name in self.__dataclass_fields__]


DEFAULT_REWARDS = RewardTable()
"""The table of the ``shielded`` configuration (and of every configuration that names none)."""

PAPER_REWARDS = RewardTable(turn=0.0, unvisited_backward=-1.0)
"""The table of the ``paper`` configuration: the paper's NG terms without the heading shaping
(``turn``), and the unvisited-cell bonus for what the robot moves *towards* (forward; backing
into a cell is a move within visited cells, as in the paper's example: -1).

A rotation costs its -1 (Table 1: a rotation within a visited cell) and earns the avoidance /
facing bonuses only. With ``turn`` the four rotations that turn a robot round to a ``D_E``
behind it cost nothing (-1 + 1 each), so they tie with backing up into the same cell (one
primitive, a third of the time) and the facing bonus breaks the tie for turning; nothing then
charges the heading back, because NG ends at the move. Without it, backing into a visited cell
is worth 4 more than turning round, and turning round to face new ground is worth more than
backing into it blind (the camera looks where the robot has been): the choice the
``back_up_behind`` shield makes by rule is NG's to learn."""


def heading_error(heading: int, direction: int) -> int:
    """Smallest number of 45 deg steps between ``heading`` and ``direction`` (0..4)."""
    d = (int(direction) - int(heading)) % 8
    return d if d <= 4 else 8 - d


@dataclass(frozen=True)
class NgOutcome:
    """What one NG primitive earns."""

    reward: float
    """The reward (see :class:`RewardTable` for each term)."""
    bonus_paid: bool
    """The reward includes an avoidance or turning bonus: the robot's cell is then used up
    for bonuses (they are paid once per robot and cell)."""


def ng_outcome(
    primitive: Primitive | int,
    *,
    heading_after: int,
    desired_direction: int | None,
    collided: bool,
    front_blocked_before: bool,
    entered_unvisited: bool,
    moved_in_desired_direction: bool,
    faced_unvisited: bool,
    bonus_used: bool,
    path_progress_cells: float = 0.0,
    turn_progress_steps: int = 0,
    table: RewardTable = DEFAULT_REWARDS,
) -> NgOutcome:
    """Reward of one NG primitive (rotate, forward, backward) from plain facts about it, and
    whether it paid the once-per-cell bonus.

    Args:
        primitive: ROTATE_LEFT, ROTATE_RIGHT, FORWARD or BACKWARD.
        heading_after: Heading (0..7) when it ended.
        desired_direction: Desired exploration direction (0..7, heading convention) that NUR
            or VI handed to NG, or ``None`` if there is none (operator driving freely).
        collided: The move ended in a collision (the robot stayed in place).
        front_blocked_before: The cell in front was known non-traversable (or held a robot)
            when the primitive started.
        entered_unvisited: The move ended on a cell no robot had stood on.
        moved_in_desired_direction: The move went along the desired direction.
        faced_unvisited: After a rotation, the cell now in front is traversable and unvisited.
        bonus_used: The robot already earned an avoidance or turning bonus on the cell it
            started from (bonuses are paid once per robot and cell, so that turning or backing
            and forth cannot farm them).
        path_progress_cells: Path cost to the target before minus after the primitive.
        turn_progress_steps: Heading error to the desired direction before minus after, in
            45 deg steps.
        table: Reward values.

    Returns:
        The :class:`NgOutcome`. The paper's example (a non-climbable cell in front, unvisited
        cells to the sides): rotating towards the desired side earns +19 (+10 avoid, +10
        unvisited region, -1 rotation), forward -25, backward +9 (+10 avoid, -1 visited
        cell), before the shaping terms.

    Raises:
        ValueError: If ``primitive`` is not a navigation primitive.
    """
    p = int(primitive)
    t = table
    if p in (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT):
        r = t.visited + t.turn * turn_progress_steps
        paid = False
        if not bonus_used:
            if front_blocked_before:
                r += t.avoid_obstacle
                paid = True
            if (
                desired_direction is not None
                and faced_unvisited
                and heading_error(heading_after, desired_direction) == 0
            ):
                r += t.unvisited_desired
                paid = True
        return NgOutcome(r, paid)
    if p in (Primitive.FORWARD, Primitive.BACKWARD):
        if collided:
            return NgOutcome(t.collision, False)
        r = 0.0
        paid = p == Primitive.BACKWARD and front_blocked_before and not bonus_used
        if paid:
            r += t.avoid_obstacle
        if desired_direction is not None and not moved_in_desired_direction:
            # Off the planned direction: a step cost and the off-course penalty, no credit.
            return NgOutcome(r + t.visited + t.off_course, paid)
        r += t.progress * path_progress_cells
        if entered_unvisited and moved_in_desired_direction:
            r += t.unvisited_desired if p == Primitive.FORWARD else t.unvisited_backward
        else:
            r += t.visited
        return NgOutcome(r, paid)
    raise ValueError(
        f"ng_outcome needs ROTATE_LEFT, ROTATE_RIGHT, FORWARD or BACKWARD, got {primitive!r}"
    )


def ng_reward(primitive: Primitive | int, **facts: Any) -> float:
    """The reward of :func:`ng_outcome` (same arguments, given by keyword)."""
    return ng_outcome(primitive, **facts).reward
