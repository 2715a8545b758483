"""NG's targets: the frontier a robot works on, NUR's candidate targets, the desired direction
``D_E`` along a shortest path, and giving a target up."""

from __future__ import annotations

import numpy as np

from usarteam.control.features import dist_class

__all__ = ["NavigationTargets"]

_DIST_MARGIN = 24.0
"""How far past the last path cost the next one is looked for first (see _update_target)."""


class NavigationTargets:
    """Navigation targets (a part of :class:`SemiAutonomousController`)."""

    def robot_frontier(self, robot: int) -> np.ndarray:
        """Live frontier cells the robot can reach and has not given up on."""
        assert self._view is not None
        if self._work_stamp != self._view.time_s:
            self._work = {}
            self._work_stamp = self._view.time_s
        hit = self._work.get(robot)
        if hit is None:
            hit = self.features.reachable_for(robot) & ~self._avoided(robot)
            self._work[robot] = hit
        return hit

    def _avoided(self, robot: int) -> np.ndarray:
        assert self._view is not None
        return self.avoid_until[robot] > self._view.time_s

    def has_work(self, robot: int) -> bool:
        """Whether the robot can still search something: a reachable frontier, or a victim
        candidate of its own waiting."""
        if self._own_candidates(robot):
            return True
        return bool(self.robot_frontier(robot).any())

    def region_frontiers_for(self, robot: int, region: int) -> int:
        """Reachable frontier cells a robot bound to ``region`` works on (see
        :meth:`target_candidates`)."""
        f = self.features
        mask = self.robot_frontier(robot)
        return int(((f.frontier_region[mask] == region) | (f.search_region[mask] == region)).sum())

    def target_candidates(self, robot: int) -> list[tuple[int, tuple[int, ...]]]:
        """NUR's candidate exploration targets (nearest cell of the nearest frontier clusters
        of the bound sub-scene) with their keys.

        A robot works on the frontier that explores its sub-scene and on the frontier that
        lies in it: a cell in front of a side doorway into a neighbour's unknown belongs to
        the neighbour, but the robot next to it is the one to look through (else a part of
        the neighbour that only this doorway reaches waited for a robot to come round).
        """
        f = self.features
        reg = self.memory[robot].assigned
        if reg is None:
            return []
        labels, sizes, cregs = f.clusters
        if sizes.size == 0:
            return []
        r, c = int(f.rows[robot]), int(f.cols[robot])
        dist, _ = f.dist_from(r, c)
        lab_flat = labels.ravel()
        cells = np.flatnonzero(lab_flat)
        lab = lab_flat[cells]
        located = f.search_region.ravel()[cells] == reg
        keep = ((cregs[lab - 1] == reg) | located) & ~self._avoided(robot).ravel()[cells]
        cells, lab = cells[keep], lab[keep]
        dd = dist[cells]
        ok = np.isfinite(dd)
        cells, lab, dd = cells[ok], lab[ok], dd[ok]
        if cells.size == 0:
            return []
        order = np.lexsort((cells, dd, lab))
        lab_o = lab[order]
        first = np.ones(lab_o.size, dtype=bool)
        first[1:] = lab_o[1:] != lab_o[:-1]
        heads = order[first]
        k_nur = 1 if self.hconfig.shield("nearest_cluster") else self.hconfig.nur_candidates
        heads = heads[np.lexsort((cells[heads], dd[heads]))][:k_nur]
        claimed_labels = set()
        for m in self.memory:
            if m.robot != robot and m.target >= 0:
                claimed_labels.add(int(lab_flat[m.target]))
        out = []
        region_flat = f.region.ravel()
        for hidx in heads:
            cell = int(cells[hidx])
            lb = int(lab[hidx])
            d = float(dd[hidx])
            dcls = dist_class(d, (3.0, 8.0, 16.0, 32.0))
            s = int(sizes[lb - 1])
            scls = 0 if s <= 2 else (1 if s <= 6 else 2)
            key = (dcls, scls, int(lb in claimed_labels), int(region_flat[cell] == reg))
            out.append((cell, key))
        return out

    def _set_target(self, robot: int, cell: int) -> None:
        m = self.memory[robot]
        m.clear_target()
        m.target = int(cell)
        self._update_target(robot)
        if m.target >= 0:
            m.budget = 3 * m.path_len + 6

    def _update_target(self, robot: int) -> None:
        """Keep the NG target valid and hand NG the desired direction D_E: the first step of
        a shortest path to it (replanned at every decision, so NG never loses the path; among
        steps within ``FeatureConfig.step_slack`` of the best, straight ahead, then the
        previous direction, so that equal paths do not make D_E flip).

        The target ends when reached or observed (no longer a frontier); it is given up when
        it becomes unreachable, when the path cost has not improved for ``stall_primitives``
        primitives, or after ``3 x path + 6`` primitives.
        """
        f = self.features
        m = self.memory[robot]
        if m.target < 0:
            return
        w = f.shape[1]
        r, c = int(f.rows[robot]), int(f.cols[robot])
        here = r * w + c
        if here == m.target or not f.frontier.ravel()[m.target]:
            m.fail_streak = 0
            m.clear_target()
            return
        # The robot moved at most a cell since the last decision: its cost is rarely far
        # above the last one, so Dijkstra may stop past it; exact again if it was not enough
        # (best_step needs every neighbour within the slack of the robot's own cost).
        within = m.path_cost + _DIST_MARGIN if np.isfinite(m.path_cost) else None
        to_target = f.dist_to(m.target, within)
        cost = float(to_target[here])
        if within is not None and not cost <= within - 1.0:
            to_target = f.dist_to(m.target)
            cost = float(to_target[here])
        if not np.isfinite(cost):
            m.clear_target()
            return
        step = f.best_step(here, to_target, self.heading(robot), m.desired)
        if step < 0:
            m.clear_target()
            return
        # Progress: the path cost fell since the previous decision (robots stepping onto the
        # path raise it, so an all-time best would call a waiting robot stalled).
        if cost < m.path_cost - 0.25:
            m.stall = 0
        m.path_cost = cost
        m.path_len = max(1, round(cost))
        if m.stall >= self.config.stall_primitives or m.ng_steps > m.budget:
            self._give_up(robot, m.target, team=False)
            m.fail_streak += 1
            m.clear_target()
            return
        m.desired = step

    def _give_up(self, robot: int, cell: int, *, team: bool) -> None:
        """Stop targeting ``cell`` (and its neighbours): this robot only, or the whole team
        (after a help request nobody served)."""
        f = self.features
        r, c = divmod(int(cell), f.shape[1])
        box = (slice(max(0, r - 1), r + 2), slice(max(0, c - 1), c + 2))
        if team:
            f.dead[box] = True
            f.invalidate()
        else:
            assert self._view is not None
            self.avoid_until[robot][box] = self._view.time_s + self.config.avoid_s
        self._work = {}
