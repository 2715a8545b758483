"""The reward table of the USAR MAXQ hierarchy (paper section 3 and Table 1).

Values the paper states are marked *paper*; the others are chosen by the paper's two criteria
(1: reward transitions into desirable states, punish transitions into undesirable ones; 2: size
each reward by the benefit or cost it stands for, so that the learned policies converge to the
intended ones). ``docs/rewards.md`` has the whole table with the reasoning per entry.

The NG reward is a plain function of a transition (:func:`ng_reward`) so that the Gymnasium
and PettingZoo environments compute exactly what the controller trains on.
"""

from __future__ import annotations

from dataclasses import dataclass

from usarteam.world.types import Primitive

__all__ = ["DEFAULT_REWARDS", "RewardTable", "heading_error", "ng_reward"]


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
    """NUR binding an exploration target (zero-time bookkeeping)."""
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
    visited: float = -1.0
    """*paper*: a rotation, or a move into an already visited cell."""
    collision: float = -25.0
    """*paper*: a move into a non-traversable cell or another robot."""
    progress: float = 2.0
    """A move in the desired direction into a visited cell: reaching the target through known
    space is desirable, but worth far less than new ground (criterion 2). Without it, every
    move through known space would look alike (-1)."""
    wrong_way: float = -2.0
    """A move more than 90 deg away from the desired direction, or a rotation that turns
    away from it: the mirror of ``progress`` (turning away and back is then a net loss, so
    no rotation cycle can pay)."""
    # -- HC / waiting ---------------------------------------------------------------------
    wait: float = -1.0
    """One STANDBY while waiting for the operator (time passes, nothing is gained)."""

    def as_rows(self) -> list[tuple[str, float]]:
        """``(name, value)`` for every entry, in declaration order (for docs and logs)."""
        return [(name, float(getattr(self, name))) for name in self.__dataclass_fields__]


DEFAULT_REWARDS = RewardTable()
"""The table the shipped model was trained with."""


def heading_error(heading: int, direction: int) -> int:
    """Smallest number of 45 deg steps between ``heading`` and ``direction`` (0..4)."""
    d = (int(direction) - int(heading)) % 8
    return d if d <= 4 else 8 - d


def ng_reward(
    primitive: Primitive | int,
    *,
    heading_before: int,
    heading_after: int,
    desired_direction: int | None,
    collided: bool,
    front_blocked_before: bool,
    entered_unvisited: bool,
    faced_unvisited: bool,
    bonus_used: bool,
    table: RewardTable = DEFAULT_REWARDS,
) -> float:
    """Reward of one NG primitive (rotate, forward, backward) from plain facts about it.

    Args:
        primitive: ROTATE_LEFT, ROTATE_RIGHT, FORWARD or BACKWARD.
        heading_before: Heading (0..7) when the primitive started.
        heading_after: Heading when it ended.
        desired_direction: Desired exploration direction (0..7, heading convention) that NUR
            or VI handed to NG, or ``None`` if there is none (operator driving freely).
        collided: The move ended in a collision (the robot stayed in place).
        front_blocked_before: The cell in front was known non-traversable (or held a robot)
            when the primitive started.
        entered_unvisited: The move ended on a cell no robot had stood on.
        faced_unvisited: After a rotation, the cell now in front is traversable and unvisited.
        bonus_used: The robot already earned an avoidance or turning bonus on the cell it
            started from (bonuses are paid once per robot and cell, so that turning or backing
            and forth cannot farm them).
        table: Reward values.

    Returns:
        The reward (see :class:`RewardTable` for each term).

    Raises:
        ValueError: If ``primitive`` is not a navigation primitive.
    """
    p = int(primitive)
    t = table
    if p in (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT):
        r = t.visited
        if desired_direction is not None and heading_error(
            heading_after, desired_direction
        ) > heading_error(heading_before, desired_direction):
            r += t.wrong_way
        if not bonus_used:
            if front_blocked_before:
                r += t.avoid_obstacle
            if (
                desired_direction is not None
                and faced_unvisited
                and heading_error(heading_after, desired_direction) == 0
            ):
                r += t.unvisited_desired
        return r
    if p in (Primitive.FORWARD, Primitive.BACKWARD):
        if collided:
            return t.collision
        move_dir = heading_before if p == Primitive.FORWARD else (heading_before + 4) % 8
        err = heading_error(move_dir, desired_direction) if desired_direction is not None else 2
        r = 0.0
        if p == Primitive.BACKWARD and front_blocked_before and not bonus_used:
            r += t.avoid_obstacle
        if entered_unvisited:
            r += t.unvisited_desired if err == 0 else 0.0
        else:
            r += t.visited
            if err == 0:
                r += t.progress
        if err >= 3:
            r += t.wrong_way
        return r
    raise ValueError(
        f"ng_reward needs ROTATE_LEFT, ROTATE_RIGHT, FORWARD or BACKWARD, got {primitive!r}"
    )
