"""What the envs reward: one primitive's outcome, scored by a reward table.

The envs describe each completed primitive as a :class:`Transition` (plain facts, taken from
the robot's observation when it was commanded and from the world's outcome) and pass it to a
reward function ``Callable[[Transition], float]``. The default, :func:`table_reward`, applies
the paper's NG rewards (section 3): +10 avoiding an obstacle (a rotation away from a blocked
front cell), +10 into an unvisited cell in the desired direction (within 45 deg), -1 a
rotation or a move within visited cells, -25 a collision (bonuses paid once per robot and
cell); TAG +20 when it finds a new victim (ground truth: the env judges, the agent never sees
it), -1 (time lost) on a victim already found, -20 otherwise; STANDBY -1.

Stand-in: these values mirror the controller's reward table, which the envs will import
(``usarteam.control.rewards``) once it is committed, so that an RL agent in these envs and the
MAXQ controller are judged alike.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from usarteam.world.types import Primitive

__all__ = ["NG_PRIMITIVES", "RewardFn", "Transition", "earns_bonus", "table_reward"]

NG_PRIMITIVES = frozenset(
    (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT, Primitive.FORWARD, Primitive.BACKWARD)
)
"""The navigation primitives NG chooses among."""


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

    @property
    def desired_heading(self) -> int | None:
        """The desired direction as an absolute heading (0..7), or ``None`` if there is none."""
        if self.desired_direction >= 8:
            return None
        return (self.heading_before + self.desired_direction) % 8


RewardFn = Callable[[Transition], float]
"""Scores one :class:`Transition`."""


COLLISION = -25.0
"""A move into a non-traversable cell or another robot."""
UNVISITED_DESIRED = 10.0
"""A move (or a rotation to face) into an unvisited cell in the desired direction."""
AVOID_OBSTACLE = 10.0
"""A rotation (or a backward move) away from a blocked cell in front, once per robot and cell."""
VISITED = -1.0
"""A rotation, or a move within already visited cells."""
TAG_VICTIM = 20.0
"""A tag on a victim."""
TAG_FALSE = -20.0
"""A tag on anything else."""
WAIT = -1.0
"""A STANDBY: time passes, nothing is gained."""


def _error(heading: int, direction: int) -> int:
    d = (int(direction) - int(heading)) % 8
    return d if d <= 4 else 8 - d


def _ng(t: Transition, bonus_used: bool) -> float:
    desired = t.desired_heading
    if t.primitive in (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT):
        r = VISITED
        if not bonus_used:
            if t.front_blocked_before:
                r += AVOID_OBSTACLE
            if desired is not None and t.faced_unvisited and t.heading_after == desired:
                r += UNVISITED_DESIRED
        return r
    if t.collided:
        return COLLISION
    r = 0.0
    if t.primitive == Primitive.BACKWARD and t.front_blocked_before and not bonus_used:
        r += AVOID_OBSTACLE
    move_dir = t.heading_before if t.primitive == Primitive.FORWARD else (t.heading_before + 4) % 8
    if t.entered_unvisited:
        if desired is not None and _error(move_dir, desired) <= 1:
            r += UNVISITED_DESIRED
    else:
        r += VISITED
    return r


def table_reward(t: Transition) -> float:
    """The envs' default reward (see the module docstring)."""
    if t.primitive in NG_PRIMITIVES:
        return _ng(t, t.bonus_used)
    if t.primitive == Primitive.TAG:
        if t.tag_new_victim:
            return TAG_VICTIM
        return WAIT if t.tag_found_before else TAG_FALSE
    return WAIT


def earns_bonus(t: Transition) -> bool:
    """Whether ``t`` (with its bonus still unused) is paid an avoidance / turning bonus.

    The bonuses are paid once per robot and cell; the env asks this to mark the cell as used
    for the robot.
    """
    if t.bonus_used or t.primitive not in NG_PRIMITIVES:
        return False
    return _ng(t, False) != _ng(t, True)
