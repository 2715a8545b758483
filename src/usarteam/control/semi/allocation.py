"""Sub-scene allocation: which sub-scenes Root is offered, the time a robot saves by joining
one, and the sub-team's decision to leave (eq. 12)."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import ndimage

from usarteam.control.hierarchy import RobotState
from usarteam.scene.cells import CellClass

__all__ = ["SubSceneAllocation", "open_unknown_cells"]

_MIN_RATE = 0.05
"""Floor of the search rate estimate (cells per robot-second) of ``join_gains``: the first
instants have seen almost nothing yet."""


class SubSceneAllocation:
    """Sub-scene allocation (a part of :class:`SemiAutonomousController`)."""

    def region_candidates(self, robot: int) -> list[tuple[int, tuple[int, ...]]]:
        """Root's candidate sub-scenes with their keys, nearest first."""
        f = self.features
        r, c = int(f.rows[robot]), int(f.cols[robot])
        dist, _ = f.dist_from(r, c)
        fr = self.robot_frontier(robot)
        cells = np.flatnonzero(fr)
        regs = f.frontier_region.ravel()[cells]
        dd = dist[cells]
        ok = np.isfinite(dd) & (regs >= 0)
        cells, regs, dd = cells[ok], regs[ok], dd[ok]
        n_reg = f.n_regions
        best = np.full(n_reg, np.inf)
        np.minimum.at(best, regs, dd)
        size = np.bincount(regs, minlength=n_reg)
        victims = np.zeros(n_reg, dtype=bool)
        for cand in self.candidates:
            if not cand.resolved and cand.robot == robot:
                victims[cand.region] = True
                best[cand.region] = min(best[cand.region], 0.0)
        present = np.flatnonzero(np.isfinite(best))
        if present.size == 0:
            return []
        others = np.zeros(n_reg, dtype=np.int64)
        ever = np.zeros(n_reg, dtype=bool)
        for m in self.memory:
            if m.robot != robot and m.assigned is not None:
                others[m.assigned] += 1
            for e in m.ever_assigned:
                ever[e] = True
        order = present[np.argsort(best[present], kind="stable")]
        k = self.hconfig.root_candidates
        free = [int(g) for g in order if others[g] == 0]
        hc = self.hconfig
        pool = [int(g) for g in order]
        if hc.shield("free_first") and free:
            pool = free
        if hc.shield("join_gain"):
            frac = self.config.join_gain_fraction
            gain = self.join_gains(np.asarray(pool), best, others)
            top = max(float(gain[g]) for g in pool)
            if top > 0:
                pool = [g for g in pool if gain[g] >= frac * top or victims[g]]
        if hc.shield("free_first") or hc.shield("join_gain"):
            chosen = pool[:k]
        else:
            # No rule on Root's options: the nearest free sub-scenes and at least one occupied
            # one (when there is one), so that spreading out or joining is Root's choice.
            chosen = [g for g in pool if others[g] == 0][: max(1, k - 1)]
            chosen += [g for g in pool if g not in chosen][: k - len(chosen)]
        chosen.sort(key=lambda g: (best[g], g))
        out = []
        for g in chosen:
            status = 1 if others[g] > 0 else (2 if ever[g] else 0)
            d = best[g]
            dcls = 0 if d <= 10 else (1 if d <= 25 else 2)
            s = size[g]
            scls = 0 if s <= 5 else (1 if s <= 20 else 2)
            key = (status, int(min(others[g], 2)), dcls, scls, int(victims[g]))
            out.append((g, key))
        return out

    def join_gains(self, regions: np.ndarray, dist: np.ndarray, others: np.ndarray) -> np.ndarray:
        """Time a robot saves a sub-scene's search by joining it, per region (0 elsewhere).

        The ``o`` robots there finish in ``T = U / (max(o, 1) r)``, with ``U`` the search
        left (:func:`open_unknown_cells`) and ``r`` the team's rate so far (cells seen per robot
        and second); one more robot arriving after ``d`` (its path cost, about a second per
        cell) ends it at ``d + (U - o r d) / ((o + 1) r)``, which saves ``(T - d) / (o + 1)``.
        Negative: it would arrive after the others are done.

        Args:
            regions: Region indices to score.
            dist: Path cost from the robot to each region's nearest frontier cell.
            others: Robots bound to each region, this one not counted.
        """
        f = self.features
        unknown = f.tm.merged == CellClass.UNKNOWN
        work = open_unknown_cells(unknown, f.frontier, f.search_region, regions, f.n_regions)
        t_s = max(self._view.time_s, 1.0) if self._view is not None else 1.0
        seen = self._unknown0 - float(np.count_nonzero(unknown))
        rate = max(seen / (t_s * self.n_robots), _MIN_RATE)
        finish = work / (np.maximum(others, 1) * rate)
        gain = np.zeros(f.n_regions)
        idx = np.asarray(regions, dtype=np.int64)
        gain[idx] = (finish[idx] - dist[idx]) / (others[idx] + 1)
        return gain

    def robots_in_group(self, robot: int) -> int:
        reg = self.memory[robot].assigned
        return sum(1 for m in self.memory if m.assigned == reg) if reg is not None else 1

    def joint_exit_choice(self, robot: int) -> str | None:
        """Eq. 12: the child of SSS, NUR or ESS, with the larger sub-team Q (the sum of the
        members' Q values, members being the robots in AUTO bound to the robot's sub-scene).

        ``None`` (the robot decides alone) if it is alone there, if ``SemiConfig.joint_exit``
        is off, inside a member's evaluation (no recursion), or if neither NUR nor ESS is open
        to every member (one is identifying a victim, say).
        """
        m = self.memory[robot]
        if not self.config.joint_exit or m.assigned is None or self._in_joint:
            return None
        members = [
            k.robot
            for k in self.memory
            if k.assigned == m.assigned and not k.man and not self.agents[k.robot].suspended
        ]
        if len(members) < 2:
            return None
        self._in_joint = True
        try:
            q = [self.agents[i].q_values("SSS", RobotState(self, i)) for i in members]
        finally:
            self._in_joint = False
        open_to_all = [c for c in ("NUR", "ESS") if all(c in qi for qi in q)]
        if not open_to_all:
            return None
        # Ties go to the first in SSS's order (NUR), as Team.joint_choice breaks them.
        return max(open_to_all, key=lambda c: (sum(qi[c] for qi in q), c == "NUR"))


def open_unknown_cells(
    unknown: np.ndarray,
    frontier: np.ndarray,
    region: np.ndarray,
    regions: Any,
    n_regions: int,
) -> np.ndarray:
    """Search left per region: its unknown cells that a frontier cell borders, directly or
    through unknown cells of the same region (4-neighbours).

    Pockets that known walls enclose, which no sensor will see, do not count, nor does the
    unknown of a region nobody can see into yet.

    Args:
        unknown: ``bool [H, W]`` unknown cells of the map.
        frontier: ``bool [H, W]`` frontier cells.
        region: ``int [H, W]`` region per cell (``-1``: none).
        regions: The region indices to count.
        n_regions: Length of the result.

    Returns:
        ``float [n_regions]`` cell counts (0 for regions not asked for).
    """
    out = np.zeros(n_regions)
    touch = ndimage.binary_dilation(frontier, structure=np.ones((3, 3), bool))
    # Each region on its bounding box only: one pass over the grid, not one per region (a
    # 100-sub-scene scene asks for up to 100).
    boxes = ndimage.find_objects(np.where(region >= 0, region + 1, 0))
    for g in regions:
        g = int(g)
        box = boxes[g] if g < len(boxes) else None
        if box is None:
            continue
        lab, k = ndimage.label(unknown[box] & (region[box] == g))
        if k == 0:
            continue
        hit = np.unique(lab[touch[box] & (lab > 0)])
        if hit.size:
            out[g] = np.count_nonzero(np.isin(lab, hit))
    return out
