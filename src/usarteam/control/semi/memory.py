"""What the controller remembers about each robot between decisions."""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

from usarteam.control.base import HelpReason, HelpRequest

if TYPE_CHECKING:
    from usarteam.control.hierarchy import RobotState
    from usarteam.control.semi.bookkeeping import PrimitiveStart

__all__ = ["RobotMemory"]


class RobotMemory:
    """What the controller remembers about one robot between decisions (it answers the
    hierarchy's :class:`usarteam.control.hierarchy.MemoryView`)."""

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
        self.man_snap: tuple[RobotState, PrimitiveStart] | None = None
        """While MAN: the state and start facts before the operator's next primitive."""
        self.entry_blocked = True
        """The front was blocked when the robot arrived on its cell (bonuses need it)."""
        self.start: PrimitiveStart | None = None
        """What the robot's running primitive started from (its reward is computed from it)."""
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
