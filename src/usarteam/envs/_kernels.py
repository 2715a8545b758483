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

from usarteam.mapping.grid import _dijkstra_kernel, _frontiers_kernel
from usarteam.mapping.team_map import _moves_kernel, _update_kernel
from usarteam.world.jit import njit
from usarteam.world.world import _command_kernel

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


# ---------------------------------------------------------------------- the fused env step
#
# ``RescueSim.step_team`` runs one env step of a team in a few calls instead of about sixteen:
# each of these kernels calls the kernels above and the world's and the map's in the order
# their Python wrappers call them, with the wrappers' bookkeeping (map versions, the plan's
# change checks) returned for the caller to apply, so the results are the same bit for bit.


@njit
def command_step_kernel(actions, dist, time_s, o_direction, o_neighbours, o_adjacent,
                        heading_deltas, c_direction, c_heading, c_row, c_col, c_front_blocked,
                        c_cost, c_cost_to, c_start_s, o_busy, o_mask, busy_mask, cand_conf,
                        out_robots, out_prims, out_ticks, current, until, target, rows, cols,
                        heads, move, move_ticks, fixed_ticks, deltas, n_rows, n_cols,
                        tick):  # fmt: skip
    """Command every idle robot (``current < 0``, ascending) with its entry of ``actions``:
    :func:`command_kernel`'s context, then the world's ``_command_kernel`` (its arguments
    from ``current`` on). Writes the ``m`` robots, their primitives and durations in ticks
    into ``out_robots[:m]``, ``out_prims[:m]``, ``out_ticks[:m]`` and returns ``(m, state)``:
    ``state`` 0 when the world was commanded, 1 when a TAG may aim at a victim candidate (the
    world is left to the caller), 2 when a pair was invalid (nothing was started: the caller
    raises the world's error)."""
    n = current.shape[0]
    m = 0
    for r in range(n):
        if current[r] < 0:
            out_robots[m] = r
            out_prims[m] = actions[r]
            m += 1
    if m == 0:
        return 0, 0
    robots = out_robots[:m]
    prims = out_prims[:m]
    tagging = command_kernel(robots, prims, rows, cols, heads, o_direction, o_neighbours,
                             o_adjacent, dist, time_s, heading_deltas, c_direction, c_heading,
                             c_row, c_col, c_front_blocked, c_cost, c_cost_to, c_start_s, o_busy,
                             o_mask, busy_mask)  # fmt: skip
    if tagging:
        for v in cand_conf.ravel():
            if v != 0:
                return m, 1
    ticks = _command_kernel(robots, prims, current, until, target, rows, cols, heads, move,
                            move_ticks, fixed_ticks, deltas, n_rows, n_cols, tick)  # fmt: skip
    if ticks.shape[0] != m:
        return m, 2
    out_ticks[:m] = ticks
    return m, 0


@njit
def _entries_in_range(t_robot, t_row, t_col, t_cls, robots, rows, cols, n_robots, h, w):
    """Whether every terrain entry and robot cell is in range for the map (the range checks
    of ``_update_kernel`` and ``_moves_kernel``, made before anything changes)."""
    ok = True
    for i in range(t_robot.shape[0]):
        if not (0 <= t_robot[i] < n_robots and 0 <= t_row[i] < h and 0 <= t_col[i] < w
                and 1 <= t_cls[i] <= 3):  # fmt: skip
            ok = False
    for i in range(robots.shape[0]):
        r = robots[i]
        if not (0 <= r < n_robots and 0 <= rows[r] < h and 0 <= cols[r] < w):
            ok = False
    return ok


@njit
def _plan_distances(frontier, passable, cost, half_len, d_row, d_col, max_buckets):
    """``distance_map(frontier, passable, cost)``'s kernel path, flat: the sources are the
    passable frontier cells; an empty array when the kernel gives up or there is no source
    (the numpy path then computes the map)."""
    n = frontier.size
    f_flat = frontier.ravel()
    p_flat = passable.ravel()
    n_src = 0
    for i in range(n):
        if f_flat[i] and p_flat[i]:
            n_src += 1
    if n_src == 0:
        return np.empty(0)
    src = np.empty(n_src, np.int64)
    n_src = 0
    for i in range(n):
        if f_flat[i] and p_flat[i]:
            src[n_src] = i
            n_src += 1
    return _dijkstra_kernel(passable, cost, src, half_len, d_row, d_col, False, max_buckets)


@njit
def map_step_kernel(robots, prims, collided, time_s, env_before, t_robot, t_row, t_col, t_cls,
                    apply_cap, overlay, raw_frontier, dist, before, stale, rows, cols, heads,
                    env_now, target, n_done, visited_flat, visited_any_flat, robot_cls_flat,
                    votes_flat, merged_flat, victim_flat, vote_weights, map_deltas, n_robots, cap,
                    bump_votes, merged, visited_any, tagged, cand_conf, victim_at, found,
                    plan_copy, new_cells, climb_cost, accessible_cells, exclude_visited,
                    traversable, cost, frontier, passable, scratch, half_len, d_row, d_col,
                    max_buckets, turned, neighbours8, delta_dir, mask_known_obstacles,
                    o_neighbours, o_adjacent, o_direction, o_heading, o_local, o_conf, o_mask,
                    o_busy, c_direction, c_heading, c_row, c_col, c_front_blocked, c_cost,
                    c_cost_to, c_start_s, bonus_used, weights, out_reward, out_busy,
                    out_primitive, out_collided, out_duration, out_new_cells, write_outcome,
                    flags, reward_rows):  # fmt: skip
    """Everything of ``RescueSim.advance`` after the world's advance and the terrain
    classification, in the order of its numpy reference: entered-unvisited, the tags'
    outcomes, ``TeamMap.update`` / ``record_moves`` / ``tag`` (``fold_step``), the new cells,
    the plan (``RescueSim._refresh_plan``), then :func:`tail_kernel` (observations, reward
    facts with the default reward, the dense outcome rows).

    ``before`` is the merged map before this update: the plan's copy when its map version is
    the map's (``stale`` false), a copy of the map otherwise (``stale``: a call since the plan
    may have changed the grid, e.g. ``TeamMap.mark_visited`` at a reset, so the plan's copy
    is compared with the map whatever this update does, as ``_refresh_plan`` does on a
    version it has not seen). Per completed robot ``i`` it writes ``flags[:, i]`` (entered
    unvisited, the tag found a new victim, the tag's victim was found before, a new tag on
    the map, a new victim cell, faced unvisited) and ``reward_rows[i]``. Returns ``(state,
    map_calls, n_found, fresh, known, raw_frontier, replanned, dist, reachable)``: ``state``
    0 when done; 1 when a terrain entry or a robot is out of range for the map (nothing was
    changed: the caller runs the step's numpy path, which raises as the map does); 2 when
    the distance map needs the numpy path (scipy): the plan's masks and costs are written,
    the caller computes the distances and runs the tail. ``map_calls`` is what the map's
    ``version`` counts for these calls."""
    k = robots.shape[0]
    h, w = merged.shape
    m = t_robot.shape[0]
    for j in range(1, 5):
        for i in range(k):
            flags[j, i] = False
    entered = flags[0, :k]
    tag_new = flags[1, :k]
    tag_before = flags[2, :k]
    tag_fresh = flags[3, :k]
    tag_victim = flags[4, :k]
    faced = flags[5, :k]
    rewards = reward_rows[:k]
    # The range checks of _update_kernel and _moves_kernel first, so that nothing changes.
    if not _entries_in_range(t_robot, t_row, t_col, t_cls, robots, rows, cols, n_robots, h, w):
        return 1, 0, 0, False, 0, raw_frontier, False, dist, False
    entered_kernel(robots, prims, collided, rows, cols, visited_any, entered, n_done)
    # The tags' outcomes (victims found), in ascending robot order as the world placed them.
    n_found = 0
    for i in range(k):
        if prims[i] == TAG:
            victim = victim_at[target[robots[i], 0], target[robots[i], 1]]
            new = victim >= 0 and not found[victim]
            tag_new[i] = new
            tag_before[i] = victim >= 0 and not new
            if victim >= 0:
                if not found[victim]:
                    n_found += 1
                found[victim] = True
    calls = 0
    if m:
        calls += 1
        _update_kernel(robot_cls_flat, votes_flat, merged_flat, victim_flat, vote_weights,
                       t_robot, t_row, t_col, t_cls, n_robots, h, w, cap, apply_cap,
                       overlay)  # fmt: skip
    _, move_calls = _moves_kernel(visited_flat, visited_any_flat, robot_cls_flat, votes_flat,
                                  merged_flat, victim_flat, robots, prims, collided, rows, cols,
                                  heads, env_now, env_before, map_deltas, n_robots, h, w,
                                  bump_votes, cap)  # fmt: skip
    calls += move_calls
    # TeamMap.tag: a cell tagged twice keeps one tag; every tag marks the victim.
    for i in range(k):
        if prims[i] == TAG:
            tr = target[robots[i], 0]
            tc = target[robots[i], 1]
            tag_fresh[i] = not tagged[tr, tc]
            tagged[tr, tc] = True
            calls += 1
            cell = tr * w + tc
            tag_victim[i] = not victim_flat[cell]
            victim_flat[cell] = True
            merged_flat[cell] = 4
    new_cells_kernel(t_robot, t_row, t_col, before, new_cells)
    # The plan (RescueSim._refresh_plan on a valid plan copy).
    fresh = False
    if calls or stale:
        fresh = sync_kernel(merged, plan_copy)
    known = 0
    if fresh:
        raw_frontier = _frontiers_kernel(merged)
        known = plan_inputs_kernel(merged, climb_cost, accessible_cells, traversable, cost)
    changed = plan_masks_kernel(raw_frontier, visited_any, exclude_visited, traversable, rows,
                                cols, frontier, passable, scratch)  # fmt: skip
    replanned = fresh or changed
    if replanned:
        out = _plan_distances(frontier, passable, cost, half_len, d_row, d_col, max_buckets)
        if out.shape[0] != h * w:
            return 2, calls, n_found, fresh, known, raw_frontier, True, dist, False
        dist = out.reshape(h, w)
    reachable = reachable_kernel(dist, rows, cols)
    tail_kernel(robots, prims, collided, entered, time_s, rows, cols, heads, merged, visited_any,
                cand_conf, tagged, dist, passable, turned, neighbours8, delta_dir,
                mask_known_obstacles, o_neighbours, o_adjacent, o_direction, o_heading, o_local,
                o_conf, o_mask, o_busy, faced, c_direction, c_heading, c_row, c_col,
                c_front_blocked, c_cost, c_cost_to, c_start_s, bonus_used, new_cells, tag_new,
                tag_before, weights, rewards, out_reward, out_busy, out_primitive, out_collided,
                out_duration, out_new_cells, write_outcome)  # fmt: skip
    return 0, calls, n_found, fresh, known, raw_frontier, replanned, dist, reachable


@njit
def tail_kernel(robots, prims, collided, entered, time_s, rows, cols, heads, merged, visited_any,
                cand_conf, tagged, dist, passable, turned, neighbours8, delta_dir,
                mask_known_obstacles, o_neighbours, o_adjacent, o_direction, o_heading, o_local,
                o_conf, o_mask, o_busy, faced, c_direction, c_heading, c_row, c_col,
                c_front_blocked, c_cost, c_cost_to, c_start_s, bonus_used, new_cells, tag_new,
                tag_before, weights, rewards, out_reward, out_busy, out_primitive, out_collided,
                out_duration, out_new_cells, write_outcome):  # fmt: skip
    """The end of the fused step on the current plan: the observations of ``robots``
    (:func:`observe_kernel`), the reward facts with the default reward
    (:func:`transitions_kernel`) and, with ``write_outcome``, the dense outcome rows
    (:func:`dense_kernel`); ``faced`` and ``rewards`` are written."""
    k = robots.shape[0]
    observe_kernel(robots, rows, cols, heads, merged, visited_any, cand_conf, tagged, dist,
                   passable, turned, neighbours8, delta_dir, mask_known_obstacles, o_neighbours,
                   o_adjacent, o_direction, o_heading, o_local, o_conf, o_mask, o_busy,
                   faced)  # fmt: skip
    durations = np.empty(k, np.float64)
    along = np.empty(k, np.bool_)
    progress = np.empty(k, np.float64)
    turn = np.empty(k, np.int64)
    used = np.empty(k, np.bool_)
    transitions_kernel(robots, prims, collided, entered, faced, heads, time_s, c_direction,
                       c_heading, c_row, c_col, c_front_blocked, c_cost, c_cost_to, c_start_s,
                       bonus_used, new_cells, tag_new, tag_before, True, weights, durations,
                       along, progress, turn, used, rewards)  # fmt: skip
    if write_outcome:
        dense_kernel(robots, rewards, prims, collided, durations, new_cells, out_reward,
                     out_busy, out_primitive, out_collided, out_duration,
                     out_new_cells)  # fmt: skip


@njit
def start_kernel(robots, prims, collided, t_robot, t_row, t_col, t_cls, apply_cap, overlay,
                 rows, cols, heads, env_now, visited_flat, visited_any_flat, robot_cls_flat,
                 votes_flat, merged_flat, victim_flat, vote_weights, map_deltas, n_robots, cap,
                 bump_votes, merged, visited_any, tagged, cand_conf, plan_copy, new_cells,
                 climb_cost, accessible_cells, exclude_visited, traversable, cost, frontier,
                 passable, scratch, half_len, d_row, d_col, max_buckets, turned, neighbours8,
                 delta_dir, mask_known_obstacles, o_neighbours, o_adjacent, o_direction,
                 o_heading, o_local, o_conf, o_mask, o_busy, faced):  # fmt: skip
    """A reset's first scans folded into a new team map, in the order of
    ``RescueSim._start``'s numpy reference after the terrain classification: the new cells,
    ``TeamMap.update`` / ``record_moves`` (``fold_step``; a reset completes no primitive, so
    no tag), the first plan (``RescueSim._refresh_plan`` without a valid plan: the plan's
    copy, frontiers, inputs, masks, distances, the end rule), ``TeamMap.mark_visited`` of
    every scanned robot's cell, then the observations (:func:`observe_kernel`).

    Returns ``(state, map_calls, known, raw_frontier, dist, reachable, known_after)``:
    ``known`` and ``known_after`` count the ``accessible_cells`` known on the plan's map and
    after the visits (``known_after`` -1 unless ``state`` is 0); ``state`` 0 when
    done; 1 when a terrain entry or a robot is out of range for the map (nothing was
    changed: the caller runs the numpy path, which raises as the map does); 2 when the
    distance map needs the numpy path (scipy): the map is updated and the plan's masks and
    costs are written, and the caller computes the distances, marks the visits and observes.
    ``map_calls`` is what the map's ``version`` counts for the update and moves (not the
    visits)."""
    k = robots.shape[0]
    h, w = merged.shape
    m = t_robot.shape[0]
    dist = np.empty((0, 0))
    if not _entries_in_range(t_robot, t_row, t_col, t_cls, robots, rows, cols, n_robots, h, w):
        return 1, 0, 0, frontier, dist, False, -1
    # The new cells on the map before the update (read where the update writes them).
    new_cells_kernel(t_robot, t_row, t_col, merged, new_cells)
    calls = 0
    if m:
        calls += 1
        _update_kernel(robot_cls_flat, votes_flat, merged_flat, victim_flat, vote_weights,
                       t_robot, t_row, t_col, t_cls, n_robots, h, w, cap, apply_cap,
                       overlay)  # fmt: skip
    _, move_calls = _moves_kernel(visited_flat, visited_any_flat, robot_cls_flat, votes_flat,
                                  merged_flat, victim_flat, robots, prims, collided, rows, cols,
                                  heads, env_now, env_now, map_deltas, n_robots, h, w,
                                  bump_votes, cap)  # fmt: skip
    calls += move_calls
    # The first plan.
    copy_flat = plan_copy.ravel()
    for i in range(h * w):
        copy_flat[i] = merged_flat[i]
    raw_frontier = _frontiers_kernel(merged)
    known = plan_inputs_kernel(merged, climb_cost, accessible_cells, traversable, cost)
    plan_masks_kernel(raw_frontier, visited_any, exclude_visited, traversable, rows, cols,
                      frontier, passable, scratch)  # fmt: skip
    out = _plan_distances(frontier, passable, cost, half_len, d_row, d_col, max_buckets)
    if out.shape[0] != h * w:
        return 2, calls, known, raw_frontier, dist, False, -1
    dist = out.reshape(h, w)
    reachable = reachable_kernel(dist, rows, cols)
    # TeamMap.mark_visited: a visited cell no observation classified reads OPEN.
    for i in range(k):
        r = robots[i]
        cell = rows[r] * w + cols[r]
        visited_flat[r * h * w + cell] = True
        visited_any_flat[cell] = True
        if merged_flat[cell] == UNKNOWN:
            merged_flat[cell] = OPEN
    known_after = 0
    for j in range(accessible_cells.shape[0]):
        if merged_flat[accessible_cells[j]] != UNKNOWN:
            known_after += 1
    observe_kernel(robots, rows, cols, heads, merged, visited_any, cand_conf, tagged, dist,
                   passable, turned, neighbours8, delta_dir, mask_known_obstacles, o_neighbours,
                   o_adjacent, o_direction, o_heading, o_local, o_conf, o_mask, o_busy,
                   faced)  # fmt: skip
    return 0, calls, known, raw_frontier, dist, reachable, known_after
