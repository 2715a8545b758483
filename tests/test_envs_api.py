"""What a researcher training on the envs relies on: layouts per seed, vector autoreset,
action masks and busy flags, strict mode, comparable infos, the render modes, the reward."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test

from usarteam.envs import (
    GYM_ID,
    ExplorationReward,
    NoDisplayError,
    RescueEnv,
    Transition,
    parallel_env,
    rescue_team_v0,
    table_reward,
)
from usarteam.envs.core import BUSY_MASK
from usarteam.scene import builtin_scene
from usarteam.testing import (
    ConformanceError,
    check_action_masks,
    check_seed_variety,
    check_state_roundtrip,
)
from usarteam.world import WorldConfig
from usarteam.world.config import DepthSensorConfig
from usarteam.world.types import Primitive

SCENE = "cluttered-96"
_NOISELESS = WorldConfig(depth=DepthSensorConfig(range_noise_m=0.0))


@pytest.fixture(autouse=True)
def _offscreen(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MPLBACKEND", "Agg")
    warnings.filterwarnings("ignore", message="reset options", category=UserWarning)


def _terrain(env: RescueEnv) -> bytes:
    return np.asarray(env.sim.scene.terrain).tobytes()


# ---------------------------------------------------------------- seeds and layouts


def test_each_seed_gives_its_own_layout_and_the_same_seed_the_same_one() -> None:
    env = RescueEnv(SCENE)
    layouts = []
    for k in range(4):
        _, info = env.reset(seed=k)
        layouts.append((info["layout"], _terrain(env)))
    assert len({lay for lay, _ in layouts}) == 4
    assert len({t for _, t in layouts}) == 4  # different grids, not only different ids
    other = RescueEnv(SCENE)
    obs_a, info_a = env.reset(seed=2)
    obs_b, info_b = other.reset(seed=2)
    assert info_a == info_b and _terrain(env) == _terrain(other)
    assert all(np.array_equal(obs_a[k], obs_b[k]) for k in obs_a)
    # The layout is the one the scene generator makes for that layout seed.
    assert env.sim.scene.seed == info_a["layout"]
    # reset() without a seed continues the generator: a fresh layout each episode.
    seen = {env.reset()[1]["layout"] for _ in range(3)}
    assert len(seen) == 3 and info_a["layout"] not in seen


def test_pinned_layouts_and_a_finite_layout_set() -> None:
    pinned = RescueEnv(SCENE, scene_seed=7)
    assert {pinned.reset(seed=k)[1]["layout"] for k in range(3)} == {7}
    fixed = RescueEnv(SCENE, scene_seed="builtin")
    fixed.reset(seed=1)
    assert _terrain(fixed) == np.asarray(builtin_scene(SCENE).terrain).tobytes()
    pool = RescueEnv(SCENE, num_layouts=3)
    assert {pool.reset(seed=k)[1]["layout"] for k in range(20)} <= {0, 1, 2}
    once = RescueEnv(SCENE)
    assert once.reset(seed=0, options={"scene_seed": 11})[1]["layout"] == 11
    assert once.reset(seed=0)[1]["layout"] != 11
    with pytest.raises(ValueError, match="scene_seed must be"):
        RescueEnv(SCENE, scene_seed=-1)
    with pytest.raises(ValueError, match="num_layouts"):
        RescueEnv(SCENE, num_layouts=-2)
    with pytest.raises(ValueError, match='reset option "scene_seed"'):
        once.reset(options={"scene_seed": "seven"})


def test_team_seeds_change_the_layout_and_keep_pettingzoo_seeding() -> None:
    par = parallel_env(scenario=SCENE, n_robots=2)
    layouts = {par.reset(seed=k)[1]["robot_0"]["layout"] for k in range(3)}
    assert len(layouts) == 3
    parallel_seed_test(lambda: parallel_env(scenario=SCENE, n_robots=2, max_cycles=40))


def test_vector_env_autoreset_sees_fresh_layouts() -> None:
    def make() -> gymnasium.Env:
        return gymnasium.make(GYM_ID, scenario=SCENE, max_steps=4)

    vec = gymnasium.vector.SyncVectorEnv([make, make])
    _, info = vec.reset(seed=0)
    seen = {int(x) for x in info["layout"]}
    rng = np.random.default_rng(0)
    for _ in range(14):  # three episodes of 4 steps per env, with autoreset steps between
        _, _, _, _, info = vec.step(rng.integers(0, 4, size=2))
        seen.update(int(x) for x in info["layout"])
    assert len(seen) >= 6
    vec.close()


# ---------------------------------------------------------------- masks, busy, strict


def test_busy_agents_are_flagged_and_masked_to_standby() -> None:
    par = parallel_env(scenario=SCENE, n_robots=3)
    obs, _ = par.reset(seed=1)
    for a in par.agents:
        assert obs[a]["busy"] == 0 and obs[a]["action_mask"].tolist() == [1] * 6
        assert par.observation_space(a).contains(obs[a])
    acts = {"robot_0": 0, "robot_1": 2, "robot_2": 2}  # a 0.5 s rotation, two 1 s moves
    obs, _, _, _, info = par.step(acts)
    assert obs["robot_0"]["busy"] == 0 and not info["robot_0"]["busy"]
    for a in ("robot_1", "robot_2"):
        assert obs[a]["busy"] == 1 and info[a]["busy"]
        np.testing.assert_array_equal(obs[a]["action_mask"], BUSY_MASK)
        assert par.observation_space(a).contains(obs[a])


def test_strict_mode_makes_misuse_an_error() -> None:
    par = parallel_env(scenario=SCENE, n_robots=3, strict=True)
    par.reset(seed=1)
    with pytest.raises(ValueError, match="robot_2 is idle but has no action"):
        par.step({"robot_0": 0, "robot_1": 2})
    par.reset(seed=1)
    par.step({"robot_0": 0, "robot_1": 2, "robot_2": 2})
    with pytest.raises(ValueError, match="busy, so only STANDBY"):
        par.step({"robot_0": 0, "robot_1": 3})
    # Busy agents may be left out or sent STANDBY; a masked random policy never trips it.
    rng = np.random.default_rng(0)
    obs, _ = par.reset(seed=3)
    for _ in range(40):
        acts = {}
        for a in par.agents:
            allowed = np.flatnonzero(obs[a]["action_mask"])
            if obs[a]["busy"] and rng.random() < 0.5:
                continue
            acts[a] = int(rng.choice(allowed))
        obs, *_ = par.step(acts)
    # PettingZoo's API test samples from the masks: it passes under strict mode.
    parallel_api_test(parallel_env(scenario=SCENE, n_robots=3, strict=True), num_cycles=15)
    # Not strict: the same misuse is documented behaviour (STANDBY, ignored).
    loose = parallel_env(scenario=SCENE, n_robots=3)
    loose.reset(seed=1)
    loose.step({"robot_0": 0})
    assert loose.sim.world.current[2] == Primitive.STANDBY
    with pytest.raises(ValueError, match="unknown agent"):
        loose.step({"robot_0": 0, "robot_9": 0})


def test_known_obstacle_mask_and_gym_strict() -> None:
    env = RescueEnv(SCENE, mask_known_obstacles=True, strict=True, reward_fn=table_reward)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(150):
        mask = obs["action_mask"]
        np.testing.assert_array_equal(env.action_masks(), mask.astype(bool))
        ahead_blocked = obs["neighbours"][0] >= 3 or obs["robots_adjacent"][0]
        assert mask[int(Primitive.FORWARD)] == (not ahead_blocked)
        if not mask[int(Primitive.FORWARD)]:
            checked += 1
            with pytest.raises(ValueError, match="masked out"):
                env.step(int(Primitive.FORWARD))
        obs, _, term, trunc, _ = env.step(int(rng.choice(np.flatnonzero(mask))))
        if term or trunc:
            obs, _ = env.reset()
    assert checked > 0


# ---------------------------------------------------------------- infos and rendering


def test_checkers_pass_with_the_camera_in_the_info() -> None:
    check_env(RescueEnv(SCENE, camera_in_info=True), skip_render_check=True)
    parallel_seed_test(
        lambda: parallel_env(scenario=SCENE, n_robots=2, camera_in_info=True, max_cycles=12)
    )
    parallel_api_test(parallel_env(scenario=SCENE, n_robots=2, camera_in_info=True), 10)
    check_state_roundtrip(
        lambda: parallel_env(scenario=SCENE, n_robots=2, camera_in_info=True),
        seed=2,
        steps_before=5,
        steps_after=5,
    )


def test_render_test_and_human_mode() -> None:
    render_test(
        lambda render_mode=None: rescue_team_v0.env(
            scenario=SCENE, n_robots=2, render_mode=render_mode
        )
    )
    env = RescueEnv(SCENE, render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    env.step(0)
    env.close()


def test_human_mode_without_a_display_is_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("MPLBACKEND", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(NoDisplayError, match=r"needs a display.*rgb_array"):
        RescueEnv(SCENE, render_mode="human")
    with pytest.raises(NoDisplayError, match="needs a display"):
        parallel_env(scenario=SCENE, n_robots=2, render_mode="human")


def test_frame_has_robot_ids_colours_and_true_victims() -> None:
    from usarteam.envs.render import ROBOT_PALETTE, TRUE_VICTIM_RGB

    par = parallel_env(scenario=SCENE, n_robots=3, render_mode="rgb_array", render_victims=True)
    par.reset(seed=0)
    frame = par.render()
    bare = par.sim.picture(legend=False, victims=True)
    colours = {tuple(c) for c in bare.reshape(-1, 3)}
    assert {tuple(ROBOT_PALETTE[i]) for i in range(3)} <= colours
    assert tuple(TRUE_VICTIM_RGB) in colours
    plain = par.sim.picture(legend=False)
    assert tuple(TRUE_VICTIM_RGB) not in {tuple(c) for c in plain.reshape(-1, 3)}
    # Robot 1's body carries the ink of its id "1" (black or white pixels on its colour).
    w = par.sim.world
    y, x = int(w.rows[1]) * 12, int(w.cols[1]) * 12
    body = bare[y + 1 : y + 11, x + 1 : x + 11].reshape(-1, 3)
    ink = {tuple(c) for c in body} & {(0, 0, 0), (255, 255, 255)}
    assert ink
    assert frame.shape[1] == bare.shape[1] + 150


# ---------------------------------------------------------------- rewards


def _t(**kw: object) -> Transition:
    base: dict = dict(
        robot=0,
        primitive=int(Primitive.FORWARD),
        duration_s=1.0,
        heading_before=0,
        heading_after=0,
        desired_direction=0,
        collided=False,
        moved=True,
        moved_in_desired_direction=False,
        path_progress_cells=0.0,
        turn_progress_steps=0,
        entered_unvisited=False,
        front_blocked_before=False,
        faced_unvisited=False,
        bonus_used=False,
        tag_new_victim=False,
        tag_found_before=False,
        new_cells=0,
    )
    base.update(kw)
    return Transition(**base)


def test_exploration_reward_terms() -> None:
    r = ExplorationReward()
    assert r(_t(new_cells=12)) == pytest.approx(6 - 0.02)
    assert r(_t(collided=True, moved=False)) == pytest.approx(-0.52)
    tag = int(Primitive.TAG)
    assert r(_t(primitive=tag, tag_new_victim=True)) == pytest.approx(10 - 0.02)
    assert r(_t(primitive=tag)) == pytest.approx(-2.02)
    assert r(_t(primitive=tag, tag_found_before=True)) == pytest.approx(-0.02)
    custom = ExplorationReward(new_cell=1.0, per_second=0.0)
    assert custom(_t(new_cells=3)) == 3.0


def test_following_the_planner_earns_more_than_a_random_policy() -> None:
    """On unseen layouts the frontier follower's exploration return beats random's."""
    from usarteam.control.frontier import primitive_towards
    from usarteam.envs.core import NO_DIRECTION

    def run(policy: str, seed: int) -> tuple[float, float]:
        env = RescueEnv(SCENE, max_steps=150)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        total, done, info = 0.0, False, {}
        while not done:
            d = int(obs["direction"])
            if policy == "random":
                act = int(rng.integers(6))
            else:
                act = 5 if d == NO_DIRECTION else int(primitive_towards(0, d))
            obs, rew, term, trunc, info = env.step(act)
            total += rew
            done = term or trunc
        return total, info["coverage"]

    seeds = (9001, 9002)
    frontier = [run("frontier", s) for s in seeds]
    rand = [run("random", s) for s in seeds]
    assert sum(f[0] for f in frontier) > sum(r[0] for r in rand)
    assert all(f[0] > 0 for f in frontier)


# ---------------------------------------------------------------- the plan cache


def test_cached_plan_gives_the_episode_fresh_planning_gives() -> None:
    """The env replans only when the map, frontier or passable cells changed: the same
    observations and rewards as recomputing the explorer's plan on every advance."""
    from usarteam.envs.core import RescueSim
    from usarteam.mapping.grid import next_steps_towards

    class Fresh(RescueSim):
        def _refresh_plan(self) -> None:
            w, tm = self.world, self.team_map
            self._frontier = self._explorer.frontier_mask(self.view)
            passable = tm.traversable()
            passable[w.rows, w.cols] = True
            self._passable = passable
            self._dist = tm.distance_map(self._frontier, passable=passable)
            self._reachable = bool(np.isfinite(self._dist[w.rows, w.cols]).any())
            self._plan_version += 1  # a new plan every advance: no next cell is reused

        def _next_steps(self, rows: np.ndarray, cols: np.ndarray) -> tuple:
            return next_steps_towards(self._dist, rows, cols, self._passable)

    scene = builtin_scene(SCENE, seed=12)
    cached, fresh = (cls(scene, 3, WorldConfig()) for cls in (RescueSim, Fresh))
    for sim in (cached, fresh):
        sim.reset(5)
    rng = np.random.default_rng(1)
    for step in range(300):
        for r in cached.world.idle_robots():
            act = int(rng.integers(6))
            cached.command(int(r), act)
            fresh.command(int(r), act)
        a, b = cached.advance(), fresh.advance()
        assert np.array_equal(a.rewards, b.rewards), step
        for r in range(3):
            ob_a, ob_b = cached.observation(r), fresh.observation(r)
            assert all(np.array_equal(ob_a[k], ob_b[k]) for k in ob_a), (step, r)
        assert cached.mission_over == fresh.mission_over
        if cached.mission_over:
            break


# ---------------------------------------------------------------- reusable checkers


@pytest.mark.parametrize("scenario", ["cluttered-96", "default"])
def test_seed_variety_checker(scenario: str) -> None:
    check_seed_variety(lambda: RescueEnv(scenario), steps=5)
    check_seed_variety(lambda: parallel_env(scenario=scenario, n_robots=2), steps=5)


def test_seed_variety_checker_catches_a_seed_that_changes_nothing() -> None:
    with pytest.raises(ConformanceError, match="distinct episodes"):
        # A pinned layout on a noiseless world: the seed changes nothing the robot sees.
        check_seed_variety(lambda: RescueEnv(SCENE, scene_seed=3, world_config=_NOISELESS))


def test_action_mask_checker() -> None:
    check_action_masks(lambda: RescueEnv(SCENE, mask_known_obstacles=True, strict=True))
    check_action_masks(lambda: parallel_env(scenario=SCENE, n_robots=3, strict=True))


@pytest.mark.parametrize("kernels", [True, False])
def test_a_started_sim_is_the_sim_built_then_reset(kernels: bool) -> None:
    from contextlib import nullcontext

    from usarteam.envs.core import RescueSim
    from usarteam.world import jit

    def assert_states_equal(a: object, b: object) -> None:
        if isinstance(a, dict):
            assert isinstance(b, dict) and a.keys() == b.keys()
            for k in a:
                assert_states_equal(a[k], b[k])
        elif isinstance(a, (list, tuple)):
            assert type(a) is type(b) and len(a) == len(b)
            for x, y in zip(a, b, strict=True):
                assert_states_equal(x, y)
        elif isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
            assert a.dtype == b.dtype
        else:
            assert a == b

    options = {"crop_size": 7, "victim_check_interval": 3}
    with nullcontext() if kernels else jit.numpy_only():
        for n, layout in ((1, 12001), (3, 12002)):
            scene = builtin_scene("default", layout)
            built = RescueSim(scene, n, WorldConfig(), **options)
            built.reset(12345 + n)
            started = RescueSim.started(scene, n, WorldConfig(), 12345 + n, **options)
            rng = np.random.default_rng(n)
            for _ in range(40):
                assert_states_equal(started.get_state(), built.get_state())
                assert_states_equal(started.stacked_observations(), built.stacked_observations())
                actions = rng.integers(0, 6, size=n)
                assert started.step_team(actions) == built.step_team(actions)
            # A reset later re-seeds both the same way.
            built.reset(7)
            started.reset(7)
            assert_states_equal(started.get_state(), built.get_state())
