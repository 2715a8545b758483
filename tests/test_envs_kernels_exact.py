"""The env layer's numba kernels (``usarteam.envs._kernels``) give what the numpy reference
gives, bit for bit.

Whole episodes (random actions, autoresets, every documented option the kernels touch: the
default reward and the paper's table, ``mask_known_obstacles``, camera-based victim
candidates, teams, the batch with its bound observation rows) run with the kernels and under
``jit.numpy_only()``; one digest of every observation, reward, termination, info and saved
state is compared. The kernels' reward facts are also checked against
``usarteam.envs.rewards.earns_bonus`` on random transitions.
"""

from __future__ import annotations

import hashlib
from typing import Any

import gymnasium
import numpy as np
import pytest

from usarteam.envs import GYM_ID
from usarteam.envs import _kernels as kern
from usarteam.envs.batched import BatchedRescue
from usarteam.envs.rescue_team import RescueTeamEnv
from usarteam.envs.rewards import Transition, earns_bonus, exploration_reward, table_reward
from usarteam.world import jit

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")


def _feed(h: Any, o: Any) -> None:
    if isinstance(o, dict):
        for k in sorted(o):
            h.update(str(k).encode())
            _feed(h, o[k])
    elif isinstance(o, (list, tuple)):
        for x in o:
            _feed(h, x)
    elif isinstance(o, np.ndarray):
        h.update(str(o.dtype).encode())
        h.update(np.ascontiguousarray(o).tobytes())
    else:
        h.update(repr(o).encode())


def _both(run: Any) -> tuple[str, str]:
    kernels = run()
    with jit.numpy_only():
        reference = run()
    return kernels, reference


@pytest.mark.parametrize(
    "kwargs",
    [
        {"num_layouts": 2, "max_steps": 60},
        {
            "scenario": "cluttered-96",
            "num_layouts": 2,
            "max_steps": 70,
            "reward_fn": table_reward,
            "mask_known_obstacles": True,
            "victim_check_interval": 2,
        },
    ],
    ids=["default", "table-mask-victims"],
)
def test_rescue_v0_episodes_match_the_numpy_reference(kwargs: dict) -> None:
    def run() -> str:
        env = gymnasium.make(GYM_ID, **kwargs).unwrapped
        h = hashlib.sha256()
        rng = np.random.default_rng(5)
        _feed(h, env.reset(seed=3))
        for t in range(150):
            out = env.step(int(rng.choice(np.flatnonzero(env.action_masks()))))
            _feed(h, out)
            if out[2] or out[3]:
                _feed(h, env.reset())
            if t % 40 == 0:
                _feed(h, env.get_state())
        return h.hexdigest()

    kernels, reference = _both(run)
    assert kernels == reference


@pytest.mark.parametrize(
    ("n_robots", "kwargs"),
    [
        (4, {"num_layouts": 2, "max_cycles": 50}),
        (
            3,
            {
                "scenario": "cluttered-96",
                "num_layouts": 2,
                "max_cycles": 60,
                "reward_fn": table_reward,
                "mask_known_obstacles": True,
                "victim_check_interval": 3,
            },
        ),
    ],
    ids=["default", "table-mask-victims"],
)
def test_team_episodes_match_the_numpy_reference(n_robots: int, kwargs: dict) -> None:
    def run() -> str:
        env = RescueTeamEnv(n_robots=n_robots, **kwargs)
        h = hashlib.sha256()
        rng = np.random.default_rng(6)
        _feed(h, env.reset(seed=4))
        for t in range(120):
            if not env.agents:
                _feed(h, env.reset())
            _feed(h, env.step({a: int(rng.integers(6)) for a in env.agents}))
            if t % 40 == 0:
                _feed(h, (env.get_state(), env.state()))
        return h.hexdigest()

    kernels, reference = _both(run)
    assert kernels == reference


@pytest.mark.parametrize(
    ("scenario", "kwargs"),
    [
        ("default", {"num_layouts": 3, "max_cycles": 20}),
        ("cluttered-96", {"num_layouts": 2, "max_cycles": 30, "victim_check_interval": 1}),
    ],
    ids=["default", "victim-candidates"],
)
def test_batch_matches_the_numpy_reference(scenario: str, kwargs: dict) -> None:
    """The batch's bound rows, ``command_many`` (TAGs aimed at candidates included) and the
    per-agent outcome kernel."""

    def run() -> str:
        batch = BatchedRescue(3, scenario, 3, **kwargs)
        h = hashlib.sha256()
        rng = np.random.default_rng(7)
        _feed(h, batch.reset(seed=2))
        for _ in range(60):
            _feed(h, batch.step_arrays(rng.integers(0, 6, (3, 3))))
        return h.hexdigest()

    kernels, reference = _both(run)
    assert kernels == reference


def test_transitions_kernel_matches_earns_bonus_and_the_default_reward() -> None:
    """Random facts: the kernel's bonus equals ``earns_bonus`` (the paper's table rule) and
    its default reward equals ``exploration_reward`` on the same :class:`Transition`."""
    rng = np.random.default_rng(0)
    n, k = 6, 400
    for _ in range(k // 8):
        robots = np.sort(rng.choice(n, size=rng.integers(1, n + 1), replace=False))
        m = robots.size
        prims = rng.integers(0, 6, m)
        collided = rng.random(m) < 0.3
        entered = rng.random(m) < 0.5
        faced = rng.random(m) < 0.5
        heads_after = rng.integers(0, 8, n)
        c_direction = rng.integers(0, 9, n)
        c_heading = rng.integers(0, 8, n)
        c_row, c_col = rng.integers(0, 4, n), rng.integers(0, 4, n)
        c_front = rng.random(n) < 0.4
        c_cost = np.where(rng.random(n) < 0.2, np.inf, rng.random(n) * 20)
        c_cost_to = np.where(rng.random(n) < 0.2, np.inf, rng.random(n) * 20)
        c_start = rng.random(n) * 10
        bonus_used = rng.random((n, 4, 4)) < 0.3
        new_cells = rng.integers(0, 30, n)
        tag_new = rng.random(m) < 0.3
        tag_before = ~tag_new & (rng.random(m) < 0.3)
        time_s = 12.25
        w = exploration_reward
        weights = np.array([w.new_cell, w.per_second, w.collision, w.victim_found, w.false_tag])
        out = [np.empty(m), np.empty(m, bool), np.empty(m), np.empty(m, np.int64)]
        used, rewards = np.empty(m, bool), np.empty(m)
        before = bonus_used.copy()
        kern.transitions_kernel(
            robots, prims, collided, entered, faced, heads_after, time_s, c_direction,
            c_heading, c_row, c_col, c_front, c_cost, c_cost_to, c_start, bonus_used,
            new_cells, tag_new, tag_before, True, weights, *out, used, rewards,
        )  # fmt: skip
        durations, along, progress, turn = out
        for i, r in enumerate(robots):
            p, rel = int(prims[i]), int(c_direction[r])
            is_move = p in (2, 3)
            t = Transition(
                robot=int(r),
                primitive=p,
                duration_s=float(time_s - c_start[r]),
                heading_before=int(c_heading[r]),
                heading_after=int(heads_after[r]),
                desired_direction=rel,
                collided=bool(collided[i]),
                moved=is_move and not collided[i],
                moved_in_desired_direction=bool(along[i]),
                path_progress_cells=float(progress[i]),
                turn_progress_steps=int(turn[i]),
                entered_unvisited=bool(entered[i]),
                front_blocked_before=bool(c_front[r]),
                faced_unvisited=bool(faced[i]),
                bonus_used=bool(before[r, c_row[r], c_col[r]]),
                tag_new_victim=bool(tag_new[i]),
                tag_found_before=bool(tag_before[i]),
                new_cells=int(new_cells[r]),
            )
            assert used[i] == t.bonus_used
            assert bonus_used[r, c_row[r], c_col[r]] == (t.bonus_used or earns_bonus(t))
            assert rewards[i] == exploration_reward(t)
            assert durations[i] == t.duration_s


def test_a_sim_replaced_in_a_batch_row_gets_private_buffers_back() -> None:
    """``RescueSim.bind``: a world's new layout brings a new sim bound to the world's rows;
    the sim it replaced keeps its own copies (nothing aliases the batch any more)."""
    batch = BatchedRescue(1, "default", 2, num_layouts=3, max_cycles=3)
    batch.reset(seed=0)
    sims = {id(batch._cores[0].sim): batch._cores[0].sim}
    rng = np.random.default_rng(0)
    for _ in range(40):
        batch.step_arrays(rng.integers(0, 6, (1, 2)))
        sims[id(batch._cores[0].sim)] = batch._cores[0].sim
    assert len(sims) >= 2  # the world changed layout
    current = batch._cores[0].sim
    for sim in sims.values():
        stacked = sim.stacked_observations()
        shares = any(np.shares_memory(stacked[k], batch.observations[k]) for k in stacked)
        assert shares == (sim is current)
    for k, v in current.stacked_observations().items():
        assert np.array_equal(v, batch.observations[k][0])


def test_victim_lookup_kernel_matches_the_numpy_path_and_the_rule() -> None:
    """The tag lookup (kernel, numpy path) equals the rule over whole grids: each cell
    within TAG_RADIUS_CELLS of bodies takes the nearest victim, ties to the first."""
    from usarteam.envs.core import TAG_RADIUS_CELLS, _victim_lookup
    from usarteam.scene import builtin_scene
    from usarteam.scene.render import victim_cells

    def rule(scene) -> np.ndarray:
        h, w = scene.shape
        best = np.full((h, w), np.iinfo(np.int64).max, dtype=np.int64)
        out = np.full((h, w), -1, dtype=np.int64)
        rr, cc = np.mgrid[0:h, 0:w]
        for i, v in enumerate(scene.victims):
            d = np.full((h, w), np.iinfo(np.int64).max, dtype=np.int64)
            for br, bc in victim_cells(v):
                d = np.minimum(d, np.maximum(np.abs(rr - br), np.abs(cc - bc)))
            closer = (d <= TAG_RADIUS_CELLS) & (d < best)
            out[closer] = i
            best[closer] = d[closer]
        return out

    for name, seeds in (("default", range(12)), ("cluttered-96", range(6)), ("study-20", [3])):
        for seed in seeds:
            scene = builtin_scene(name, 4000 + seed)
            expected = rule(scene)
            np.testing.assert_array_equal(_victim_lookup(scene), expected)
            with jit.numpy_only():
                np.testing.assert_array_equal(_victim_lookup(scene), expected)
