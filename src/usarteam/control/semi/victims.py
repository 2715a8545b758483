"""Victim candidates: the camera's detections, their bands, tagging and settling them."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from usarteam.control.base import HelpReason
from usarteam.control.features import camera_targets
from usarteam.perception import detect_victims
from usarteam.perception.victims import VictimCandidate, VictimDetectorConfig

__all__ = ["BAND_HIGH", "BAND_UNCERTAIN", "VictimCandidateRecord", "VictimCandidates"]

BAND_HIGH, BAND_UNCERTAIN = 1, 0
"""Victim candidate bands: tag it, or ask the operator."""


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


class VictimCandidates:
    """Victim candidates of the team (a part of :class:`SemiAutonomousController`)."""

    def _band_thresholds(self) -> tuple[float, float]:
        """``(high, low)`` confidence bands: the config's, else the detector's."""
        detector = VictimDetectorConfig()
        high, low = self.config.high_confidence, self.config.low_confidence
        high = detector.high_confidence if high is None else high
        low = detector.low_confidence if low is None else low
        return float(high), float(low)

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
        for cand in detect_victims(frame):
            if float(cand.confidence) < low:
                # Seen at a bad angle or partly: worth another look from elsewhere.
                cr, cc = int(cand.row), int(cand.col)
                if self._inside(cr, cc):
                    self.coverage.revisit(cr, cc)
                continue
            self._add_candidate(robot, cand)
        self.camera_s += time.perf_counter() - t0

    def _add_candidate(self, robot: int, cand: VictimCandidate) -> None:
        high, low = self._bands
        conf = float(cand.confidence)
        if conf < low:
            return
        row, col = int(cand.row), int(cand.col)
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
