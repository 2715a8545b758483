"""The Gymnasium single-robot env: check_env, registration, our conformance checks."""

from __future__ import annotations

import inspect
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from usarteam.control.frontier import primitive_towards
from usarteam.control.rewards import DEFAULT_REWARDS as TABLE
from usarteam.control.rewards import ng_reward
from usarteam.envs import GYM_ID, RescueEnv, RescueTeamEnv
from usarteam.envs.core import NO_DIRECTION
from usarteam.envs.rewards import Transition, earns_bonus, table_reward
from usarteam.scene import BUILTIN_SCENES
from usarteam.scene.cells import HEADING_DELTAS
from usarteam.testing import (
    ConformanceError,
    check_action_masks,
    check_env_determinism,
    check_no_shared_observations,
    check_spaces_cached,
    check_state_roundtrip,
)
from usarteam.world.types import Primitive

ROOT = Path(__file__).resolve().parents[1]
SMALL = str(ROOT / "scenarios" / "small-handmade.yaml")


@pytest.fixture(autouse=True)
def _offscreen_human_render(monkeypatch: pytest.MonkeyPatch) -> None:
    # check_env renders every mode in metadata, "human" too: draw it off-screen.
    monkeypatch.setenv("MPLBACKEND", "Agg")


def _layouts(scenario: str) -> dict:
    """Default options (a fresh layout per seed) on the small scene; one layout drawn from
    a set of one elsewhere, so that the big scenes build their world once."""
    return {} if scenario == "cluttered-96" else {"num_layouts": 1}


@pytest.mark.parametrize("scenario", BUILTIN_SCENES)
def test_check_env_and_conformance_on_every_builtin(scenario: str) -> None:
    # Through gymnasium.make, so that the env has a spec and check_env tests its render modes
    # (rgb_array and human, drawn off-screen here).
    check_env(gymnasium.make(GYM_ID, scenario=scenario, **_layouts(scenario)).unwrapped)

    def make() -> RescueEnv:
        return RescueEnv(scenario, **_layouts(scenario))

    check_env_determinism(make, seed=1, steps=60)
    check_no_shared_observations(make, seed=2, steps=25)
    check_spaces_cached(make)
    check_state_roundtrip(make, seed=3, steps_before=20, steps_after=40)
    check_action_masks(make, seed=4, steps=15)


def test_registered_under_a_versioned_id() -> None:
    env = gymnasium.make(GYM_ID, scenario="cluttered-96", max_steps=5)
    assert GYM_ID == "usarteam/Rescue-v0"
    assert isinstance(env.unwrapped, RescueEnv)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for i in range(5):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        assert not term and trunc == (i == 4)


def test_frontier_policy_explores_the_small_scene() -> None:
    env = RescueEnv(SMALL, max_steps=4000, reward_fn=table_reward)
    obs, info = env.reset(seed=0)
    total, term, trunc = 0.0, False, False
    while not (term or trunc):
        d = int(obs["direction"])
        act = Primitive.STANDBY if d == NO_DIRECTION else primitive_towards(0, d)
        obs, rew, term, trunc, info = env.step(int(act))
        total += rew
    assert term and not trunc
    assert info["coverage"] > 0.9
    assert total > 0  # the desired direction leads onto unvisited cells: +10 each


def test_observation_contents() -> None:
    env = RescueEnv("cluttered-96", crop_size=7)
    obs, _ = env.reset(seed=0)
    assert obs["local_map"].shape == (4, 7, 7)
    sim = env.sim
    r, c, h = int(sim.world.rows[0]), int(sim.world.cols[0]), int(sim.world.headings[0])
    merged = sim.team_map.merged
    # Centre of the crop is the robot's own cell (visited, robot present).
    assert obs["local_map"][0, 3, 3] == merged[r, c]
    assert obs["local_map"][1, 3, 3] == 1 and obs["local_map"][2, 3, 3] == 1
    # neighbours[0] is the cell ahead.
    dr, dc = HEADING_DELTAS[h]
    assert obs["neighbours"][0] == merged[r + dr, c + dc]
    assert obs["heading"] == h
    assert obs["victim_confidence"][0] == 0.0


def test_collision_reward_and_info() -> None:
    env = RescueEnv("cluttered-96", reward_fn=table_reward)
    env.reset(seed=0)
    # Drive forward until something is hit: -25 and info["collided"].
    for _ in range(200):
        _, rew, _, _, info = env.step(int(Primitive.FORWARD))
        if info["collided"]:
            assert rew == -25.0
            break
    else:
        pytest.fail("driving straight for 200 steps never collided")


def _transition(**kw: object) -> Transition:
    base: dict = dict(
        robot=0,
        primitive=2,
        duration_s=1.0,
        heading_before=0,
        heading_after=0,
        desired_direction=0,
        collided=False,
        moved=False,
        entered_unvisited=False,
        front_blocked_before=False,
        faced_unvisited=False,
        bonus_used=False,
        tag_new_victim=False,
        tag_found_before=False,
        moved_in_desired_direction=False,
        path_progress_cells=0.0,
        turn_progress_steps=0,
    )
    return Transition(**{**base, **kw})


def test_table_reward_uses_the_controllers_table() -> None:
    # NG primitives are the controller's ng_reward, fed with the transition's facts.
    fresh = _transition(moved=True, entered_unvisited=True, moved_in_desired_direction=True)
    assert table_reward(fresh) == ng_reward(
        2,
        heading_after=0,
        desired_direction=0,
        collided=False,
        front_blocked_before=False,
        entered_unvisited=True,
        moved_in_desired_direction=True,
        faced_unvisited=False,
        bonus_used=False,
    )
    assert table_reward(_transition(collided=True)) == TABLE.collision
    along = _transition(moved=True, moved_in_desired_direction=True)
    assert table_reward(fresh) > table_reward(along)  # new ground pays
    closer = _transition(moved=True, moved_in_desired_direction=True, path_progress_cells=1.0)
    assert table_reward(closer) > table_reward(along)  # shaping towards the frontier
    assert _transition(desired_direction=2, heading_before=7).desired_heading == 1
    assert _transition(desired_direction=8).desired_heading is None
    # TAG and STANDBY: the table's tag and wait values.
    assert table_reward(_transition(primitive=4, tag_new_victim=True)) == TABLE.tag_victim
    assert table_reward(_transition(primitive=4, tag_found_before=True)) == TABLE.wait
    assert table_reward(_transition(primitive=4)) == TABLE.tag_false
    assert table_reward(_transition(primitive=5)) == TABLE.wait
    # Turning away from a blocked front cell earns the avoidance bonus once per cell.
    turn = _transition(primitive=0, heading_after=1, desired_direction=1, front_blocked_before=True)
    used = _transition(
        primitive=0,
        heading_after=1,
        desired_direction=1,
        front_blocked_before=True,
        bonus_used=True,
    )
    assert table_reward(turn) == table_reward(used) + TABLE.avoid_obstacle
    assert earns_bonus(turn) and not earns_bonus(used)


def test_custom_reward_fn_and_camera_in_info() -> None:
    seen: list[Transition] = []

    def reward(t: Transition) -> float:
        seen.append(t)
        return t.duration_s

    env = RescueEnv("cluttered-96", reward_fn=reward, camera_in_info=True)
    _, info = env.reset(seed=0)
    assert info["camera"]["rgb"].shape == (240, 320, 3)
    _, rew, _, _, info = env.step(int(Primitive.ROTATE_LEFT))
    assert rew == pytest.approx(0.5) and seen[-1].primitive == Primitive.ROTATE_LEFT
    frame = env.sim.camera(0)
    np.testing.assert_array_equal(info["camera"]["rgb"], frame.rgb)
    np.testing.assert_array_equal(info["camera"]["depth_m"], frame.depth_m)


def test_bad_arguments_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="crop_size must be an odd int"):
        RescueEnv(crop_size=10)
    with pytest.raises(ValueError, match="max_steps"):
        RescueEnv(max_steps=0)
    with pytest.raises(ValueError, match="one robot"):
        RescueEnv().reset(options={"n_robots": 3})
    env = RescueEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="int primitive"):
        env.step("forward")
    with pytest.warns(UserWarning, match="not used"):
        env.reset(options={"scenaro": "default"})


def test_checkers_catch_a_broken_env() -> None:
    """The conformance checks fail on an env that reuses its observation buffer."""

    class Reusing(RescueEnv):
        def reset(self, **kw):  # type: ignore[no-untyped-def]
            obs, info = super().reset(**kw)
            self._buf = obs
            return obs, info

        def step(self, action):  # type: ignore[no-untyped-def]
            obs, *rest = super().step(action)
            self._buf["local_map"][...] = obs["local_map"]
            return (self._buf, *rest)

    with pytest.raises(ConformanceError, match="shares memory"):
        check_no_shared_observations(lambda: Reusing("cluttered-96"), seed=0, steps=5)

    class Forgetful(RescueEnv):
        def set_state(self, state):  # type: ignore[no-untyped-def]
            super().set_state(state)
            self.sim.world.reset(seed=99)

    with pytest.raises(ConformanceError, match="differs"):
        check_state_roundtrip(
            lambda: Forgetful("cluttered-96"), seed=0, steps_before=5, steps_after=10
        )


def test_docs_carry_the_class_docstrings() -> None:
    text = (ROOT / "docs" / "envs.md").read_text(encoding="utf-8")
    for cls in (RescueEnv, RescueTeamEnv):
        doc = inspect.cleandoc(cls.__doc__ or "")
        # The page nests the docstring's "## Section" headings one level deeper.
        doc = "\n".join("#" + ln if ln.startswith("## ") else ln for ln in doc.splitlines())
        assert doc in text, f"docs/envs.md does not hold {cls.__name__}'s docstring verbatim"
    for section in (
        "Action Space",
        "Observation Space",
        "Rewards",
        "Starting State",
        "Episode End",
        "Arguments",
        "Version History",
    ):
        assert f"## {section}" in inspect.cleandoc(RescueEnv.__doc__ or "")


def test_render_picture() -> None:
    env = RescueEnv("cluttered-96", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    rows, cols = env.sim.scene.shape
    bare = env.sim.picture(legend=False)
    assert bare.shape == (rows * 12, cols * 12, 3) and img.dtype == np.uint8
    assert img.shape[1] == cols * 12 + 150 and img.shape[0] >= rows * 12
    np.testing.assert_array_equal(img[: rows * 12, : cols * 12], bare)
    assert len(np.unique(bare.reshape(-1, 3), axis=0)) >= 4  # classes, robot, heading bar


def test_victim_checks_feed_the_confidence_observation() -> None:
    env = RescueEnv("cluttered-96", victim_check_interval=4, max_steps=400)
    obs, _ = env.reset(seed=0)
    best, done = 0.0, False
    while not done:
        d = int(obs["direction"])
        act = Primitive.STANDBY if d == NO_DIRECTION else primitive_towards(0, d)
        obs, _, term, trunc, _ = env.step(int(act))
        best = max(best, float(obs["victim_confidence"][0]))
        if obs["victim_confidence"][0] > 0:
            assert obs["local_map"][3].any()  # the candidate shows in the crop
        done = term or trunc
    assert best > 0.5
    assert (env.sim.team_map.candidate_conf > 0).any()
    # Off by default: no camera, confidence 0.
    plain = RescueEnv("cluttered-96")
    plain.reset(seed=0)
    assert plain.step(2)[0]["victim_confidence"][0] == 0.0


def test_state_roundtrip_with_victim_checks() -> None:
    check_state_roundtrip(
        lambda: RescueEnv("cluttered-96", victim_check_interval=3),
        seed=0,
        steps_before=15,
        steps_after=30,
    )


def test_tag_targets_the_best_candidate_and_finds_each_victim_once() -> None:
    env = RescueEnv(SMALL, reward_fn=table_reward)
    env.reset(seed=0)
    sim = env.sim
    r, c = int(sim.world.rows[0]), int(sim.world.cols[0])
    # Without candidates, TAG marks the cell in front.
    dr, dc = (int(x) for x in HEADING_DELTAS[int(sim.world.headings[0])])
    _, rew, *_ = env.step(int(Primitive.TAG))
    assert (sim.world.tags[-1].row, sim.world.tags[-1].col) == (r + dr, c + dc)
    assert rew == TABLE.tag_false
    # A candidate in the crop is what TAG marks (the most confident untagged one).
    sim.team_map.mark_candidate(r - 2, c + 1, 0.4)
    sim.team_map.mark_candidate(r - 3, c - 2, 0.9)
    env.step(int(Primitive.TAG))
    assert (sim.world.tags[-1].row, sim.world.tags[-1].col) == (r - 3, c - 2)
    assert sim.team_map.tagged[r - 3, c - 2]
    env.step(int(Primitive.TAG))
    assert (sim.world.tags[-1].row, sim.world.tags[-1].col) == (r - 2, c + 1)


def test_a_victim_is_found_once() -> None:
    env = RescueEnv(SMALL, reward_fn=table_reward)
    env.reset(seed=0)
    sim = env.sim
    victim = sim.scene.victims[0]
    # Put the robot's candidate on the victim's head: it lies outside the crop of the start
    # pose, so move the robot there through the state (a plain-data edit).
    state = env.get_state()
    world = state["sim"]["world"]
    world["rows"][0], world["cols"][0] = victim.row + 2, victim.col
    env.set_state(state)
    sim.team_map.mark_candidate(victim.row, victim.col, 0.9)
    _, first, *_ = env.step(int(Primitive.TAG))
    sim.team_map.mark_candidate(victim.row + 1, victim.col, 0.9)  # the feet: same victim
    _, second, *_ = env.step(int(Primitive.TAG))
    assert (first, second) == (TABLE.tag_victim, TABLE.wait)


def test_reset_options_and_team_states() -> None:
    env = RescueEnv()
    env.reset(seed=0, options={"scenario": "cluttered-96", "scene_seed": 3})
    assert env.sim.scene.name == "cluttered-96" and env.sim.scene.seed == 3
    env.reset(seed=0)  # the layout option held for that episode only; the family stays
    assert env.sim.scene.name == "cluttered-96" and env.sim.scene.seed != 3
    team = RescueTeamEnv(scenario="cluttered-96", n_robots=2)
    team.reset(seed=0)
    with pytest.raises(ValueError, match="drives one"):
        env.set_state(team.get_state())
