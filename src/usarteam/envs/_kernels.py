"""Compiled kernels of the env layer (:class:`usarteam.envs.core.RescueSim`).

One env step did a few dozen small numpy calls beside the pipeline (the observations, the
plan's change checks, the reward facts), each paying numpy's per-call cost for one to a few
robots. These kernels do the same work in one pass each, with the very same integer logic and
floating-point operations in the same order, so the results are bit-identical to the numpy
reference in ``core.py`` (which runs when :func:`usarteam.world.jit.enabled` is false:
``USARTEAM_NUMBA=0`` or ``jit.numpy_only()``). ``tests/test_envs_kernels_exact.py`` runs
episodes both ways and compares every observation, reward, info and saved state.

Conventions as in :mod:`usarteam.world.jit`: numba ``nopython``, ``cache=True``, no fast-math.
"""

from __future__ import annotations

import numpy as np

from usarteam.world.jit import njit

# Cell classes (usarteam.scene.cells.CellClass) and primitives (usarteam.world.types):
# plain ints here, so that the kernels read no enum.
UNKNOWN, OPEN, CLIMBABLE, NON_CLIMBABLE = 0, 1, 2, 3
ROT_L, ROT_R, FWD, BWD, TAG, STANDBY = 0, 1, 2, 3, 4, 5
NO_DIRECTION = 8


@njit
def observe_kernel(
    robots,
    rows,
    cols,
    heads,
    merged,
    visited_any,
    cand_conf,
    tagged,
    dist,
    passable,
    turned,
    neighbours8,
    delta_dir,
    mask_known_obstacles,
    o_neighbours,
    o_adjacent,
    o_direction,
    o_heading,
    o_local,
    o_conf,
    o_mask,
    o_busy,
    faced,
):
    """The observations of ``robots`` (``RescueSim._observe``'s numpy path, in one pass).

    ``turned[h, k]`` is the (row, col) step of heading-relative direction ``k`` at heading
    ``h``; ``neighbours8`` the plan's neighbour order; ``delta_dir[dr + 1, dc + 1]`` the
    heading of a step. Beyond the grid reads NON_CLIMBABLE, unvisited, no robot, no
    candidate. Writes the ``o_*`` rows of ``robots`` and ``faced`` (one per robot given).
    """
    h, w = merged.shape
    n_all = rows.shape[0]
    c = o_local.shape[2]
    p = c // 2
    for i in range(robots.shape[0]):
        r = robots[i]
        r0 = rows[r]
        c0 = cols[r]
        hd = heads[r]
        # Neighbours (heading-relative) and the robots on them.
        for k in range(8):
            nr = r0 + turned[hd, k, 0]
            nc = c0 + turned[hd, k, 1]
            cls = NON_CLIMBABLE
            if 0 <= nr < h and 0 <= nc < w:
                cls = merged[nr, nc]
            o_neighbours[r, k] = cls
            adj = 0
            for j in range(n_all):
                if rows[j] == nr and cols[j] == nc:
                    adj = 1
                    break
            o_adjacent[r, k] = adj
        # The north-up crop: class, visited, robots, untagged candidates.
        best = np.float32(0.0)
        for a in range(c):
            rr = r0 - p + a
            for b in range(c):
                cc = c0 - p + b
                if 0 <= rr < h and 0 <= cc < w:
                    o_local[r, 0, a, b] = merged[rr, cc]
                    o_local[r, 1, a, b] = visited_any[rr, cc]
                    # Untagged candidates (none anywhere: the channel and confidence are 0).
                    u = np.float32(0.0) if tagged[rr, cc] else cand_conf[rr, cc]
                    o_local[r, 3, a, b] = 1 if u > 0 else 0
                    if u > best:
                        best = u
                else:
                    o_local[r, 0, a, b] = NON_CLIMBABLE
                    o_local[r, 1, a, b] = 0
                    o_local[r, 3, a, b] = 0
                o_local[r, 2, a, b] = 0
        for j in range(n_all):
            a = rows[j] - r0 + p
            b = cols[j] - c0 + p
            if 0 <= a < c and 0 <= b < c:
                o_local[r, 2, a, b] = 1
        o_conf[r, 0] = best
        # The next cell on the plan (mapping.grid.next_steps_towards: beyond the grid is
        # unreachable and impassable; a diagonal may not cut between two impassable cells).
        best_d = np.inf
        best_j = 0
        for j in range(8):
            dr = neighbours8[j, 0]
            dc = neighbours8[j, 1]
            nr = r0 + dr
            nc = c0 + dc
            d = np.inf
            if 0 <= nr < h and 0 <= nc < w:
                d = dist[nr, nc]
                if dr != 0 and dc != 0 and not (passable[r0, nc] or passable[nr, c0]):
                    d = np.inf
            if d < best_d:
                best_d = d
                best_j = j
        if best_d < dist[r0, c0]:
            absolute = delta_dir[neighbours8[best_j, 0] + 1, neighbours8[best_j, 1] + 1]
            o_direction[r] = (absolute - hd) % 8
        else:
            o_direction[r] = NO_DIRECTION
        o_heading[r] = hd
        o_busy[r] = 0
        for a in range(o_mask.shape[1]):
            o_mask[r, a] = 1
        if mask_known_obstacles:
            # Ahead is neighbour 0, behind neighbour 4.
            o_mask[r, FWD] = 0 if (o_neighbours[r, 0] >= NON_CLIMBABLE or o_adjacent[r, 0]) else 1
            o_mask[r, BWD] = 0 if (o_neighbours[r, 4] >= NON_CLIMBABLE or o_adjacent[r, 4]) else 1
        front = o_neighbours[r, 0]
        fr = r0 + turned[hd, 0, 0]
        fc = c0 + turned[hd, 0, 1]
        seen = 0 <= fr < h and 0 <= fc < w and visited_any[fr, fc]
        faced[i] = (front in (OPEN, CLIMBABLE)) and not seen


@njit
def sync_kernel(src, copy):
    """Whether ``src`` differs from ``copy`` (same shape); makes ``copy`` equal to it."""
    s = src.ravel()
    d = copy.ravel()
    changed = False
    for i in range(s.shape[0]):
        if s[i] != d[i]:
            d[i] = s[i]
            changed = True
    return changed


@njit
def plan_masks_kernel(raw_frontier, visited_any, exclude_visited, traversable, rows, cols,
                      frontier, passable, scratch):  # fmt: skip
    """The plan's frontier (``raw & ~visited`` if ``exclude_visited``) and passable mask
    (``traversable`` plus the robots' cells), written into ``frontier`` / ``passable``;
    returns whether either changed. ``scratch`` is an all-False ``bool`` grid (left so)."""
    h, w = raw_frontier.shape
    changed = False
    for j in range(rows.shape[0]):
        scratch[rows[j], cols[j]] = True
    for r in range(h):
        for c in range(w):
            f = raw_frontier[r, c] and not (exclude_visited and visited_any[r, c])
            if frontier[r, c] != f:
                frontier[r, c] = f
                changed = True
            t = traversable[r, c] or scratch[r, c]
            if passable[r, c] != t:
                passable[r, c] = t
                changed = True
    for j in range(rows.shape[0]):
        scratch[rows[j], cols[j]] = False
    return changed


@njit
def plan_inputs_kernel(merged, climb_cost, accessible_cells, traversable, cost):
    """``TeamMap.traversable()`` (OPEN or CLIMBABLE) and ``TeamMap.path_cost()`` (1, or
    ``climb_cost`` on CLIMBABLE) written into ``traversable`` / ``cost``; returns how many
    of ``accessible_cells`` (flat indices) are known (not UNKNOWN)."""
    m = merged.ravel()
    t = traversable.ravel()
    k = cost.ravel()
    for i in range(m.shape[0]):
        v = m[i]
        t[i] = v in (OPEN, CLIMBABLE)
        k[i] = climb_cost if v == CLIMBABLE else 1.0
    known = 0
    for j in range(accessible_cells.shape[0]):
        if m[accessible_cells[j]] != UNKNOWN:
            known += 1
    return known


@njit
def reachable_kernel(dist, rows, cols):
    """Whether any robot's cell has a finite frontier distance (the end rule)."""
    found = False
    for j in range(rows.shape[0]):
        found = found or bool(np.isfinite(dist[rows[j], cols[j]]))
    return found


@njit
def new_cells_kernel(t_robot, t_row, t_col, merged_before, out):
    """``out[r]``: terrain entries of robot ``r`` on cells UNKNOWN in ``merged_before``."""
    out[:] = 0
    for i in range(t_robot.shape[0]):
        if merged_before[t_row[i], t_col[i]] == UNKNOWN:
            out[t_robot[i]] += 1


@njit
def entered_kernel(robots, prims, collided, rows, cols, visited_any, out, n_done):
    """``out[i]``: robot ``robots[i]`` moved (FORWARD / BACKWARD, no collision) onto a cell
    no robot had stood on (``visited_any`` before the batch's visits are marked); counts one
    more completed primitive of each in ``n_done``."""
    for i in range(robots.shape[0]):
        p = prims[i]
        r = robots[i]
        n_done[r] += 1
        out[i] = (p in (FWD, BWD)) and not collided[i] and not visited_any[rows[r], cols[r]]


@njit
def _heading_error(heading, direction):
    d = (direction - heading) % 8
    return d if d <= 4 else 8 - d


@njit
def transitions_kernel(
    robots,
    prims,
    collided,
    entered,
    faced,
    heads_after,
    time_s,
    c_direction,
    c_heading,
    c_row,
    c_col,
    c_front_blocked,
    c_cost,
    c_cost_to,
    c_start_s,
    bonus_used,
    new_cells,
    tag_new,
    tag_before,
    exploration,
    weights,
    durations,
    along,
    progress,
    turn,
    used,
    rewards,
):
    """The reward facts of each completed robot (``RescueSim.advance``'s
    :class:`~usarteam.envs.rewards.Transition` fields), whether it earns the table's
    once-per-cell bonus (``rewards.earns_bonus``, marked in ``bonus_used``), and with
    ``exploration`` the :class:`~usarteam.envs.rewards.ExplorationReward` with ``weights``
    ``(new_cell, per_second, collision, victim_found, false_tag)``."""
    for i in range(robots.shape[0]):
        r = robots[i]
        p = prims[i]
        h0 = c_heading[r]
        h1 = heads_after[r]
        rel = c_direction[r]
        has_desired = rel != NO_DIRECTION
        desired = (h0 + rel) % 8
        is_move = p in (FWD, BWD)
        moved = is_move and not collided[i]
        back = 4 if p == BWD else 0
        along[i] = is_move and has_desired and (h0 + back) % 8 == desired
        before = c_cost[r]
        after = c_cost_to[r]
        prog = 0.0
        if moved and np.isfinite(before) and np.isfinite(after):
            prog = before - after
        progress[i] = prog
        t = 0
        if has_desired and (p in (ROT_L, ROT_R)):
            t = _heading_error(h0, desired) - _heading_error(h1, desired)
        turn[i] = t
        durations[i] = time_s - c_start_s[r]
        r0 = c_row[r]
        c0 = c_col[r]
        was_used = bonus_used[r, r0, c0]
        used[i] = was_used
        # rewards.earns_bonus (control.rewards.ng_outcome's bonus_paid; no table value in it).
        front_blocked = c_front_blocked[r]
        paid = False
        if p in (ROT_L, ROT_R):
            if not was_used:
                if front_blocked:
                    paid = True
                if has_desired and faced[i] and _heading_error(h1, desired) == 0:
                    paid = True
        elif is_move and not collided[i]:
            paid = p == BWD and front_blocked and not was_used
        if paid:
            bonus_used[r, r0, c0] = True
        if exploration:
            x = weights[0] * new_cells[r] + weights[1] * durations[i]
            if collided[i]:
                x += weights[2]
            if p == TAG:
                if tag_new[i]:
                    x += weights[3]
                elif not tag_before[i]:
                    x += weights[4]
            rewards[i] = x


@njit
def command_kernel(
    robots,
    prims,
    rows,
    cols,
    heads,
    o_direction,
    o_neighbours,
    o_adjacent,
    dist,
    time_s,
    heading_deltas,
    c_direction,
    c_heading,
    c_row,
    c_col,
    c_front_blocked,
    c_cost,
    c_cost_to,
    c_start_s,
    o_busy,
    o_mask,
    busy_mask,
):
    """``RescueSim.command``'s context for each of ``robots`` (what it saw when commanded:
    the reward's "before" facts) and its busy observation; the world is commanded apart.
    Returns whether one of the primitives is a TAG."""
    h, w = dist.shape
    tag = False
    for i in range(robots.shape[0]):
        r = robots[i]
        p = prims[i]
        r0 = rows[r]
        c0 = cols[r]
        hd = heads[r]
        c_direction[r] = o_direction[r]
        c_heading[r] = hd
        c_row[r] = r0
        c_col[r] = c0
        c_front_blocked[r] = o_neighbours[r, 0] >= NON_CLIMBABLE or o_adjacent[r, 0] != 0
        c_cost[r] = dist[r0, c0]
        cost_to = np.inf
        if p in (FWD, BWD):
            hh = hd if p == FWD else (hd + 4) % 8
            tr = r0 + heading_deltas[hh, 0]
            tc = c0 + heading_deltas[hh, 1]
            if 0 <= tr < h and 0 <= tc < w:
                cost_to = dist[tr, tc]
        c_cost_to[r] = cost_to
        c_start_s[r] = time_s
        o_busy[r] = 1
        for a in range(o_mask.shape[1]):
            o_mask[r, a] = busy_mask[a]
        tag = tag or p == TAG
    return tag


@njit
def dense_kernel(robots, rewards, prims, collided, durations, new_cells, o_reward, o_busy,
                 o_primitive, o_collided, o_duration, o_new_cells):  # fmt: skip
    """One advance's outcome per robot of the team (completed robots' values, the others
    busy with reward 0, primitive -1), written into the ``o_*`` rows."""
    o_reward[:] = 0.0
    o_busy[:] = True
    o_primitive[:] = -1
    o_collided[:] = False
    o_duration[:] = 0.0
    o_new_cells[:] = 0
    for i in range(robots.shape[0]):
        r = robots[i]
        o_reward[r] = rewards[i]
        o_busy[r] = False
        o_primitive[r] = prims[i]
        o_collided[r] = collided[i]
        o_duration[r] = durations[i]
        o_new_cells[r] = new_cells[r]


@njit
def victim_lookup_kernel(body, rad, out):
    """``usarteam.envs.core._victim_lookup``: ``out [rows, cols]`` (all -1 on entry) gets,
    for each cell within ``rad`` (Chebyshev) of a victim's body (``body [V, 2, 2]``: head and
    feet cells), the nearest victim, ties to the first."""
    h, w = out.shape
    best = np.full((h, w), rad + 1, dtype=np.int64)
    for i in range(body.shape[0]):
        for b in range(2):
            br, bc = body[i, b, 0], body[i, b, 1]
            for r in range(max(0, br - rad), min(h, br + rad + 1)):
                for c in range(max(0, bc - rad), min(w, bc + rad + 1)):
                    d = max(abs(r - br), abs(c - bc))
                    other = body[i, 1 - b]
                    d = min(d, max(abs(r - other[0]), abs(c - other[1])))
                    if d < best[r, c]:
                        best[r, c] = d
                        out[r, c] = i
