"""Reward bookkeeping: what a primitive started from, and its reward when it completes (own or
the operator's), through :func:`usarteam.control.rewards.ng_outcome`."""

from __future__ import annotations

from dataclasses import dataclass, replace

from usarteam.control.base import Command
from usarteam.control.hierarchy import NAME_OF_WORLD, WORLD_ACTION, RobotState
from usarteam.control.rewards import heading_error, ng_outcome
from usarteam.control.semi.victims import VictimCandidateRecord
from usarteam.world.types import Primitive

__all__ = ["PrimitiveStart", "RewardBookkeeping"]

_NAV = (Primitive.FORWARD, Primitive.BACKWARD, Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT)
_ROTATIONS = (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT)


@dataclass
class PrimitiveStart:
    """What a primitive started from: the facts its reward is computed from when it
    completes (the robot's own primitive, or the operator's while the robot is in MAN)."""

    name: str | None
    """Hierarchy primitive name (``None``: an operator snapshot, named when it completes)."""
    by_agent: bool
    """The MAXQ agent chose it (else the controller's own Wait, or the operator)."""
    heading: int
    """Heading when it started."""
    desired: int
    """``D_E`` when it started (``-1``: none)."""
    row: int
    col: int
    time_s: float
    """Clock when it started."""
    front_blocked: bool = False
    """The front cell was blocked (navigation primitives)."""
    bonus_used: bool = True
    """No avoidance / turning bonus was to be had on the start cell."""
    dest_visited: bool = True
    """The cell a move drives into was visited already (or off the grid)."""
    front_visited: bool = True
    """Operator snapshots: the front cell was visited already."""
    back_visited: bool = True
    """Operator snapshots: the back cell was visited already."""
    reserved: tuple[int, int] | None = None
    """The cell a move reserved (others do not drive into it meanwhile)."""
    candidate: VictimCandidateRecord | None = None
    """TAG: the candidate it tags."""


class RewardBookkeeping:
    """Reward bookkeeping (a part of :class:`SemiAutonomousController`)."""

    def bonus_used(self, robot: int) -> bool:
        """Whether no turning / avoidance bonus is to be had on the robot's cell: it earned
        it already, or it did not meet an obstacle here (the front was free when it arrived;
        turning into an obstacle and away again earns nothing)."""
        f = self.features
        if not self.memory[robot].entry_blocked:
            return True
        return bool(self._bonus[robot, f.rows[robot], f.cols[robot]])

    def _issue(self, robot: int, name: str, state: RobotState, *, agent_step: bool) -> Command:
        m = self.memory[robot]
        f = self.features
        prim = WORLD_ACTION[name]
        start = PrimitiveStart(
            name=name,
            by_agent=agent_step,
            heading=self.heading(robot),
            desired=m.desired,
            row=int(f.rows[robot]),
            col=int(f.cols[robot]),
            time_s=self._view.time_s,
        )
        target = None
        if prim == Primitive.STANDBY and m.target >= 0 and agent_step and m.help is None:
            # Waiting for a robot in the way is not a lack of progress, nor is waiting for
            # the operator (HC): that gave up the target the robot asked about, and its room
            # with it.
            fr, fc = self._front_cell(robot)
            if not (self._inside(fr, fc) and self._blocked(fr, fc)):
                m.stall += 1
            m.ng_steps += 1
        if prim in _NAV:
            fr, fc = self._front_cell(robot)
            start.front_blocked = self._blocked(fr, fc)
            start.bonus_used = self.bonus_used(robot)
            if prim not in _ROTATIONS:
                tr, tc = self._front_cell(robot, back=prim == Primitive.BACKWARD)
                start.dest_visited = (not self._inside(tr, tc)) or bool(f.tm.visited_any[tr, tc])
                if self._inside(tr, tc):
                    self.reserved[tr, tc] = robot
                    start.reserved = (tr, tc)
            m.ng_steps += 1
            m.stall += 1
        elif prim == Primitive.TAG:
            cand = self.claimed_candidate(robot)
            if cand is not None:
                target = (cand.row, cand.col)
                start.candidate = cand
        m.moves_in_sss += 1
        m.start = start
        m.agent_busy = agent_step
        return Command(prim, target)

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
        start = PrimitiveStart(
            name=None,
            by_agent=False,
            heading=self.heading(robot),
            desired=m.desired,
            row=int(f.rows[robot]),
            col=int(f.cols[robot]),
            time_s=self._view.time_s,
            front_blocked=self._blocked(fr, fc),
            bonus_used=self.bonus_used(robot),
            front_visited=(not self._inside(fr, fc)) or bool(f.tm.visited_any[fr, fc]),
            back_visited=(not self._inside(br, bc)) or bool(f.tm.visited_any[br, bc]),
        )
        m.man_snap = (st, start)

    def _operator_start(self, robot: int, prim: int) -> tuple[RobotState, PrimitiveStart]:
        """State and start facts before an operator primitive (from the last snapshot)."""
        m = self.memory[robot]
        if m.man_snap is None:
            self._man_snapshot(robot)
        assert m.man_snap is not None
        st, snap = m.man_snap
        start = replace(
            snap,
            name=NAME_OF_WORLD.get(prim, "Wait"),
            dest_visited=snap.back_visited if prim == Primitive.BACKWARD else snap.front_visited,
        )
        return st, start

    def _reward(self, robot: int, prim: int, collided: bool, start: PrimitiveStart) -> float:
        """The reward of a completed primitive (own or the operator's), through
        :func:`usarteam.control.rewards.ng_outcome` for navigation; marks the bonus used."""
        rw = self.rewards
        f = self.features
        if prim in _NAV:
            h_after = self.heading(robot)
            rotation = prim in _ROTATIONS
            faced_unvisited = False
            if rotation:
                fr, fc = self._front_cell(robot)
                faced_unvisited = (
                    self._inside(fr, fc)
                    and bool(f.passable[fr, fc])
                    and not bool(f.tm.visited_any[fr, fc])
                )
            desired = start.desired if start.desired >= 0 else None
            move_dir = start.heading if prim != Primitive.BACKWARD else (start.heading + 4) % 8
            progress = 0.0
            turn = 0
            if desired is not None:
                if rotation:
                    turn = heading_error(start.heading, desired) - heading_error(h_after, desired)
                elif not collided and move_dir == desired:
                    # Along a shortest path the path cost falls by exactly the edge's cost:
                    # the potential difference without the noise of other robots moving.
                    fr0, fc0 = start.row, start.col
                    r1, c1 = int(f.rows[robot]), int(f.cols[robot])
                    length = 1.4142135623730951 if (r1 != fr0 and c1 != fc0) else 1.0
                    cost = f.cost_terrain
                    progress = length * 0.5 * (cost[fr0, fc0] + cost[r1, c1])
            out = ng_outcome(
                prim,
                heading_after=h_after,
                desired_direction=desired,
                collided=collided,
                front_blocked_before=start.front_blocked,
                entered_unvisited=not start.dest_visited,
                moved_in_desired_direction=desired is not None and move_dir == desired,
                faced_unvisited=faced_unvisited,
                bonus_used=start.bonus_used,
                path_progress_cells=progress,
                turn_progress_steps=turn,
                table=rw,
            )
            if out.bonus_paid:
                self._bonus[robot, start.row, start.col] = True
            return out.reward
        if prim == Primitive.TAG:
            cand = start.candidate
            if cand is None:
                # The operator tags what it sees (a victim); the agent tagging nothing is false.
                return rw.tag_false if start.by_agent else rw.tag_victim
            cand.resolved = True
            f.tm.tag(cand.row, cand.col, robot)
            f.invalidate()
            truth = True if self.oracle is None else bool(self.oracle((cand.row, cand.col)))
            return rw.tag_victim if truth else rw.tag_false
        return rw.wait
