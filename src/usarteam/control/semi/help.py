"""The help-request queue: the HC triggers, raising, serving, timing out and deferring
requests (see ``docs/control.md``, "Help requests")."""

from __future__ import annotations

from usarteam.control.base import HelpLevel, HelpReason, HelpRequest
from usarteam.control.semi.victims import BAND_HIGH, VictimCandidateRecord

__all__ = ["HelpRequests"]


class HelpRequests:
    """Help requests (a part of :class:`SemiAutonomousController`)."""

    def stuck(self, robot: int) -> bool:
        """LowHC's trigger (see the module docstring for the rule)."""
        m = self.memory[robot]
        return m.help_kind == HelpReason.STUCK

    def pending_requests(self) -> list[HelpRequest]:
        served = {m.help.id for m in self.memory if m.help is not None and m.served}
        served |= self._taken
        return [r for r in self._requests if r.id not in served]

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
