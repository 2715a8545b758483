"""The batched env gives the same trajectories as N single envs for the same seeds.

Worlds of one small layout family (``default`` with 4 layouts, short episodes so that
autoresets happen), random actions; every observation key, reward, busy flag, termination
and truncation is compared with ``RescueTeamEnv`` (and, with one robot, ``Rescue-v0``), and
the Gymnasium ``VectorEnv`` and the batched PettingZoo-style front end with the array core.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

from usarteam.envs import GYM_ID
from usarteam.envs.batched import BatchedRescue, BatchedRescueTeam, RescueVectorEnv
from usarteam.envs.rescue_team import RescueTeamEnv

KW = {"num_layouts": 4, "max_cycles": 25}


def _assert_obs_equal(single: dict, batch: dict, w: int, r: int, where: str) -> None:
    for k, v in single.items():
        assert np.array_equal(np.asarray(v), batch[k][w, r]), f"{where}: {k} differs"


def test_batched_equals_single_team_envs_across_autoresets() -> None:
    n_worlds, n = 3, 3
    batch = BatchedRescue(n_worlds, "default", n, **KW)
    batch.reset(seed=7)
    singles = [RescueTeamEnv("default", n, **KW) for _ in range(n_worlds)]
    s_obs = [env.reset(seed=7 + w)[0] for w, env in enumerate(singles)]
    rng = np.random.default_rng(0)
    resets = 0
    for t in range(70):
        for w, env in enumerate(singles):
            for r, agent in enumerate(env.possible_agents):
                _assert_obs_equal(s_obs[w][agent], batch.observations, w, r, f"step {t} w{w}")
        acts = rng.integers(0, 6, (n_worlds, n))
        _, rew, term, trunc, info = batch.step_arrays(acts)
        for w, env in enumerate(singles):
            if not env.agents:  # next-step autoreset: the single env's reset() without a seed
                s_obs[w] = env.reset()[0]
                assert info["reset"][w] and not term[w] and not trunc[w]
                assert (rew[w] == 0).all()
                resets += 1
                continue
            o, r_, te, tr, inf = env.step({a: int(acts[w, i]) for i, a in enumerate(env.agents)})
            s_obs[w] = o
            for i, a in enumerate(env.possible_agents):
                assert r_[a] == rew[w, i]
                assert inf[a]["busy"] == info["busy"][w, i]
                assert inf[a]["primitive"] == info["primitive"][w, i]
                assert inf[a]["new_cells"] == info["new_cells"][w, i]
            assert te["robot_0"] == term[w] and tr["robot_0"] == trunc[w]
            assert inf["robot_0"]["coverage"] == info["coverage"][w]
    assert resets >= n_worlds  # every world went through an autoreset


def test_one_robot_batch_equals_rescue_v0() -> None:
    batch = BatchedRescue(2, "default", 1, **KW)
    batch.reset(seed=[3, 11])
    singles = [gymnasium.make(GYM_ID, num_layouts=4, max_steps=25) for _ in range(2)]
    s_obs = [env.reset(seed=s)[0] for env, s in zip(singles, (3, 11), strict=True)]
    done = [False, False]
    rng = np.random.default_rng(1)
    for t in range(40):
        for w in range(2):
            _assert_obs_equal(s_obs[w], batch.observations, w, 0, f"step {t} w{w}")
        acts = rng.integers(0, 6, (2, 1))
        _, rew, term, trunc, _ = batch.step_arrays(acts)
        for w, env in enumerate(singles):
            if done[w]:
                s_obs[w], done[w] = env.reset()[0], False
                continue
            o, r, te, tr, _ = env.step(int(acts[w, 0]))
            s_obs[w] = o
            assert r == rew[w, 0] and te == term[w] and tr == trunc[w]
            done[w] = te or tr


def test_vector_env_and_parallel_front_ends_follow_the_core() -> None:
    vec = RescueVectorEnv(2, "default", n_robots=3, **KW)
    par = BatchedRescueTeam(2, "default", n_robots=3, **KW)
    core = BatchedRescue(2, "default", 3, **KW)
    assert vec.num_envs == 6 and vec.single_action_space.n == 6
    assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    v_obs, v_info = vec.reset(seed=5)
    p_obs, _ = par.reset(seed=5)
    c_obs, _ = core.reset(seed=5)
    assert vec.observation_space.contains(v_obs)
    rng = np.random.default_rng(2)
    for _ in range(30):
        for k in c_obs:
            assert np.array_equal(v_obs[k], c_obs[k].reshape(6, *c_obs[k].shape[2:]))
            for i, a in enumerate(par.possible_agents):
                assert np.array_equal(p_obs[a][k], c_obs[k][:, i])
        acts = rng.integers(0, 6, (2, 3))
        v_obs, v_rew, v_term, v_trunc, v_info = vec.step(acts.reshape(6))
        p_obs, p_rew, p_term, _, p_info = par.step(
            {a: acts[:, i] for i, a in enumerate(par.possible_agents)}
        )
        c_obs, c_rew, c_term, c_trunc, c_info = core.step_arrays(acts)
        assert np.array_equal(v_rew, c_rew.reshape(6))
        assert np.array_equal(v_term, np.repeat(c_term, 3))
        assert np.array_equal(v_trunc, np.repeat(c_trunc, 3))
        assert np.array_equal(v_info["busy"], c_info["busy"].reshape(6))
        for i, a in enumerate(par.possible_agents):
            assert np.array_equal(p_rew[a], c_rew[:, i])
            assert np.array_equal(p_term[a], c_term)
            assert np.array_equal(p_info[a]["busy"], c_info["busy"][:, i])


def test_bad_input_is_one_clear_error() -> None:
    batch = BatchedRescue(2, "default", 2, **KW)
    with pytest.raises(ValueError, match="before reset"):
        batch.step_arrays(np.zeros((2, 2), dtype=np.int64))
    batch.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        batch.step_arrays(np.zeros((3, 2), dtype=np.int64))
    with pytest.raises(ValueError, match=r"must be in 0\.\.5"):
        batch.step_arrays(np.full((2, 2), 9))
    with pytest.raises(ValueError, match="one per world"):
        batch.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="num_worlds"):
        BatchedRescue(0)
    with pytest.raises(ValueError, match="robots per world"):
        batch.reset(seed=0, options={"n_robots": 3})
    team = BatchedRescueTeam(2, "default", n_robots=2, **KW)
    team.reset(seed=0)
    with pytest.raises(ValueError, match="ints of shape"):
        team.step({"robot_0": np.array([0.5, 1.0])})
    with pytest.raises(ValueError, match="unknown agent"):
        team.step({"robot_9": np.array([0, 1])})
    strict = BatchedRescue(1, "default", 2, strict=True, **KW)
    strict.reset(seed=0)
    strict.step_arrays(np.array([[2, 0]]))  # FORWARD (1 s) and a 0.5 s turn: both idle
    assert strict.observations["busy"][0].tolist() == [1, 0]  # robot 0 still driving
    with pytest.raises(ValueError, match="masked out"):
        strict.step_arrays(np.array([[2, 5]]))  # a busy agent allows only STANDBY
    strict.step_arrays(np.array([[5, 5]]))
