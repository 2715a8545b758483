"""The PettingZoo team env: official API tests, our conformance checks, the event-clock rule."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    state_test,
)

from usarteam.control.frontier import primitive_towards
from usarteam.envs import (
    RescueTeamEnv,
    StateFileError,
    env,
    load_state,
    parallel_env,
    rescue_team_v0,
    save_state,
)
from usarteam.envs.core import NO_DIRECTION
from usarteam.scene import BUILTIN_SCENES
from usarteam.testing import (
    check_action_masks,
    check_env_determinism,
    check_no_shared_observations,
    check_spaces_cached,
    check_state_roundtrip,
)
from usarteam.world.types import Primitive

SMALL = str(Path(__file__).resolve().parents[1] / "scenarios" / "small-handmade.yaml")
# Small teams keep the big scenes fast; every built-in scene is covered.
TEAM = {"cluttered-96": 2, "default": 3}


def _team(name: str) -> int:
    return TEAM.get(name, 2)


@pytest.fixture(autouse=True)
def _quiet_unknown_option() -> None:
    # parallel_api_test resets with options={"options": 1}, which the env warns about.
    warnings.filterwarnings("ignore", message="reset options", category=UserWarning)


@pytest.mark.parametrize("scenario", BUILTIN_SCENES)
def test_parallel_api_and_conformance_on_every_builtin(scenario: str) -> None:
    n = _team(scenario)

    # Default options (a fresh layout per seed) on the small scene; one layout elsewhere.
    layouts = {} if scenario == "cluttered-96" else {"num_layouts": 1}

    def make() -> RescueTeamEnv:
        return parallel_env(scenario=scenario, n_robots=n, **layouts)

    parallel_api_test(make(), num_cycles=60)
    parallel_seed_test(make, num_cycles=20)
    check_env_determinism(make, seed=3, steps=60)
    check_no_shared_observations(make, seed=4, steps=25)
    check_spaces_cached(make)
    check_state_roundtrip(make, seed=5, steps_before=20, steps_after=40)
    check_action_masks(make, seed=6, steps=15)


def test_aec_api_and_max_cycles() -> None:
    api_test(env(n_robots=2), num_cycles=30)
    max_cycles_test(rescue_team_v0)
    assert rescue_team_v0.env is env
    assert rescue_team_v0.parallel_env is parallel_env


def test_global_state_for_centralised_training() -> None:
    state_test(env(n_robots=2, scenario="cluttered-96"), parallel_env(n_robots=2), num_cycles=10)
    par = parallel_env(scenario="cluttered-96", n_robots=2)
    par.reset(seed=0)
    st = par.state()
    assert par.state_space.contains(st)
    np.testing.assert_array_equal(st[0], par.sim.team_map.merged)
    assert st[2].sum() == 2


def test_metadata_agents_and_spaces() -> None:
    par = parallel_env(n_robots=4)
    assert par.metadata["name"] == "rescue_team_v0"
    assert "rgb_array" in par.metadata["render_modes"]
    assert par.possible_agents == ["robot_0", "robot_1", "robot_2", "robot_3"]
    obs, infos = par.reset(seed=0)
    assert par.agents == par.possible_agents
    for agent in par.agents:
        assert par.observation_space(agent).contains(obs[agent])
        assert par.action_space(agent).n == len(Primitive)
        assert infos[agent]["busy"] is False
    assert par.observation_space("robot_0") is not par.observation_space("robot_1")
    with pytest.raises(ValueError, match="unknown agent"):
        par.observation_space("robot_9")


def test_event_clock_rule_busy_agents() -> None:
    """Busy agents keep their observation, get 0 reward and have their action ignored."""
    par = parallel_env(n_robots=3)
    par.reset(seed=1)
    # FORWARD takes 1 s, a rotation 0.5 s: after one step only the rotating robot completed.
    acts = {
        "robot_0": Primitive.ROTATE_LEFT,
        "robot_1": Primitive.FORWARD,
        "robot_2": Primitive.FORWARD,
    }
    obs0, _ = par.reset(seed=1)
    obs, rew, _, _, info = par.step({a: int(p) for a, p in acts.items()})
    assert info["robot_0"]["busy"] is False and info["robot_0"]["primitive"] == 0
    assert info["robot_0"]["duration_s"] == pytest.approx(0.5)
    for busy in ("robot_1", "robot_2"):
        assert info[busy]["busy"] is True
        assert rew[busy] == 0.0
        assert info[busy]["primitive"] == -1
        np.testing.assert_array_equal(obs[busy]["local_map"], obs0[busy]["local_map"])
    assert obs["robot_0"]["heading"] == (obs0["robot_0"]["heading"] + 1) % 8

    # Whatever the busy robots are sent now is ignored: two runs that differ only there match.
    def run(busy_action: int) -> list:
        p = parallel_env(n_robots=3)
        p.reset(seed=1)
        p.step({a: int(x) for a, x in acts.items()})
        out = p.step({"robot_0": 5, "robot_1": busy_action, "robot_2": busy_action})
        return [p.sim.world.get_state()["rows"].tolist(), out[1], p.sim.world.current.tolist()]

    assert run(Primitive.BACKWARD) == run(Primitive.TAG)


def test_missing_idle_agent_gets_standby_and_bad_actions_raise() -> None:
    par = parallel_env(n_robots=2)
    par.reset(seed=0)
    par.step({"robot_0": int(Primitive.ROTATE_LEFT)})
    assert par.sim.world.current[1] == Primitive.STANDBY
    with pytest.raises(ValueError, match="unknown agent"):
        par.step({"robot_7": 0})
    par.reset(seed=0)
    with pytest.raises(ValueError, match=r"must be in 0\.\.5"):
        par.step({"robot_0": 6, "robot_1": 0})


def test_frontier_policy_terminates_the_mission() -> None:
    """Following ``direction`` explores the small scene: terminated for all, agents empty."""
    par = parallel_env(scenario=SMALL, n_robots=2, max_cycles=3000)
    obs, _ = par.reset(seed=0)
    info: dict = {}
    term: dict = {}
    steps = 0
    while par.agents:
        actions = {}
        for a in par.agents:
            d = int(obs[a]["direction"])
            actions[a] = (
                int(Primitive.STANDBY) if d == NO_DIRECTION else int(primitive_towards(0, d))
            )
        obs, _, term, trunc, info = par.step(actions)
        steps += 1
        assert not any(trunc.values())
    assert all(term.values()) and len(term) == 2
    assert par.agents == []
    assert info["robot_0"]["coverage"] > 0.9
    with pytest.raises(ValueError, match="episode ended"):
        par.step({})


def test_truncation_at_max_cycles() -> None:
    par = parallel_env(n_robots=2, max_cycles=7)
    par.reset(seed=0)
    for i in range(7):
        _, _, term, trunc, _ = par.step({a: 5 for a in par.agents})
        assert not any(term.values())
        assert all(trunc.values()) == (i == 6)
    assert par.agents == []


def test_reset_options_switch_scenario_and_team_size() -> None:
    par = parallel_env(n_robots=2)
    obs, _ = par.reset(seed=0, options={"scenario": "cluttered-96", "n_robots": 4})
    assert par.possible_agents == [f"robot_{i}" for i in range(4)]
    assert set(obs) == set(par.possible_agents)
    assert par.sim.scene.name == "cluttered-96"
    with pytest.raises(ValueError, match="start poses"):
        par.reset(options={"n_robots": 10_000})


def test_render_rgb_array_and_camera_in_info() -> None:
    par = parallel_env(
        scenario="cluttered-96", n_robots=2, render_mode="rgb_array", camera_in_info=True
    )
    par.reset(seed=0)
    img = par.render()
    rows, cols = par.sim.scene.shape
    assert img.dtype == np.uint8 and img.shape[:2] == (max(rows * 12, 150), cols * 12 + 150)
    _, _, _, _, info = par.step({"robot_0": 0, "robot_1": 2})
    assert info["robot_0"]["camera"]["rgb"].shape == (240, 320, 3)
    assert "camera" not in info["robot_1"]  # still busy: nothing rendered
    assert parallel_env(n_robots=1).render() is None
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(render_mode="window")


def test_state_restores_into_another_scenario_env() -> None:
    a = parallel_env(scenario="cluttered-96", n_robots=2)
    a.reset(seed=2)
    for _ in range(10):
        a.step({x: 2 for x in a.agents})
    state = a.get_state()
    b = parallel_env(n_robots=5)
    b.set_state(state)
    assert b.possible_agents == ["robot_0", "robot_1"] and b.sim.scene.name == "cluttered-96"
    oa = a.step({"robot_0": 1, "robot_1": 0})
    ob = b.step({"robot_0": 1, "robot_1": 0})
    np.testing.assert_array_equal(oa[0]["robot_1"]["local_map"], ob[0]["robot_1"]["local_map"])
    assert oa[1] == ob[1]
    with pytest.raises(ValueError, match="version"):
        b.set_state({**state, "version": 99})


def test_state_file_roundtrip_and_bad_files(tmp_path: Path) -> None:
    a = parallel_env(scenario="cluttered-96", n_robots=2)
    a.reset(seed=4)
    for _ in range(8):
        a.step({x: 2 for x in a.agents})
    path = save_state(tmp_path / "episode.npz", a.get_state())
    b = parallel_env(n_robots=3)
    b.set_state(load_state(path))
    for _ in range(10):
        acts = {"robot_0": 1, "robot_1": 2}
        oa, ra, *_ = a.step(acts)
        ob, rb, *_ = b.step(acts)
        assert ra == rb
        np.testing.assert_array_equal(oa["robot_0"]["local_map"], ob["robot_0"]["local_map"])
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(StateFileError, match=r"cut\.npz"):
        load_state(tmp_path / "cut.npz")
    with pytest.raises(StateFileError, match="no such state file"):
        load_state(tmp_path / "missing.npz")
