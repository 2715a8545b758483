"""The PettingZoo ``ParallelEnv`` of the rescue team at the primitive level."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from usarteam.envs.base import EnvSettings, SimEnvCore
from usarteam.envs.core import observation_space
from usarteam.envs.rewards import RewardFn, table_reward
from usarteam.envs.state_io import StateFileError
from usarteam.scene.cells import CellClass
from usarteam.world import WorldConfig
from usarteam.world.types import Primitive

__all__ = ["RescueTeamEnv"]

_N_ACTIONS = len(Primitive)


def _check_action(agent: str, action: Any) -> int:
    if isinstance(action, np.ndarray) and action.shape == ():
        action = action.item()
    if isinstance(action, bool) or not isinstance(action, (int, np.integer)):
        raise ValueError(
            f"action of {agent} must be an int primitive 0..{_N_ACTIONS - 1}, got {action!r}"
        )
    if not 0 <= int(action) < _N_ACTIONS:
        raise ValueError(f"action of {agent} must be in 0..{_N_ACTIONS - 1}, got {int(action)}")
    return int(action)


class RescueTeamEnv(ParallelEnv):
    """A team of rescue robots exploring a USAR scene, one agent per robot (PettingZoo).

    Agents ``"robot_0"`` .. ``"robot_{n-1}"`` share one merged team map, built from their
    depth scans by plane-fit terrain classification (the mission loop's pipeline). Robots act
    concurrently on the world's discrete-event clock.

    ## Event-clock rule

    ``step(actions)`` starts the action of every idle agent (an idle agent missing from
    ``actions`` gets STANDBY), then advances the clock to the next completion: every agent
    whose primitive completes at that instant (one batch) gets a fresh observation and its
    reward. Agents still executing a primitive keep their previous observation (a copy),
    receive reward 0 and have ``info["busy"] = True``: their action in the next ``step`` is
    ignored. So every step returns at least one completed agent, and each agent's reward
    arrives in the step its primitive completes (``info["duration_s"]`` says how long it ran,
    for semi-Markov discounting).

    ## Action Space

    ``Discrete(6)``, the world's primitives: 0 ROTATE_LEFT (45 deg, 0.5 s), 1 ROTATE_RIGHT,
    2 FORWARD (one cell, 1 s; diagonal x sqrt 2; climbable rubble x 2), 3 BACKWARD, 4 TAG (1 s),
    5 STANDBY (1 s). Durations are rounded to the world's clock quantum.
    TAG marks the most confident untagged victim candidate inside the ``local_map`` crop, or,
    with none there, the cell in front. A tag confirms a victim on the team map: the cell reads
    VICTIM (not traversable for the planner) from then on, so a false tag also blocks that cell
    for the desired direction.

    ## Observation Space

    ``Dict`` per agent. Directions are relative to the robot's heading: index ``k`` is ``k`` x
    45 deg counter-clockwise from straight ahead (0 ahead, 2 left, 4 behind, 6 right).

    - ``neighbours``: ``MultiDiscrete([5] * 8)``, the merged-map class (0 UNKNOWN, 1 OPEN,
      2 CLIMBABLE, 3 NON_CLIMBABLE, 4 VICTIM) of the 8 surrounding cells; beyond the grid reads
      NON_CLIMBABLE.
    - ``robots_adjacent``: ``MultiBinary(8)``, another robot stands on that neighbour.
    - ``direction``: ``Discrete(9)``, the desired exploration direction: the first step of the
      shortest known path to the nearest frontier (one multi-source distance map over the
      merged map, as the nearest-frontier explorer plans); 8 = no reachable frontier.
    - ``heading``: ``Discrete(8)``, the absolute heading (0 east, 2 north), to read the map crop.
    - ``local_map``: ``Box(0, [4, 1, 1, 1], (4, crop_size, crop_size), uint8)``, north-up (not
      rotated) crop of the merged map centred on the robot; channels: class, visited by any
      robot, robot present (the agent itself at the centre), untagged victim candidate.
    - ``victim_confidence``: ``Box(0, 1, (1,), float32)``, the highest confidence of an
      untagged victim candidate inside the crop (0 when none). Candidates come from camera
      frames (skin detection, ``usarteam.perception.detect_victims``), which cost about 1 ms
      each: a robot's camera is rendered only with ``victim_check_interval=k > 0``, at the
      start and after every ``k``-th primitive it completes; with the default 0 no camera is
      rendered and the confidence reads 0.

    ## Rewards

    Each completed primitive is scored by ``reward_fn``, by default
    ``usarteam.envs.rewards.table_reward``: the controller's reward table
    (``usarteam.control.rewards``, ``docs/rewards.md``), the same one the MAXQ controller
    trains on. Rotations and moves get the paper's NG rewards (+10 avoiding an obstacle, +10
    into an unvisited cell in the desired direction, -1 a rotation or a move within visited
    cells, -25 a collision; bonuses paid once per robot and cell) plus the table's shaping
    terms (path cost gained towards the nearest frontier, turning towards the desired
    direction, moves off it; see ``docs/rewards.md``); TAG +20 when it finds a new victim
    (ground truth: a victim's body within one cell of the tagged cell), -1 on a victim found
    before, -20 otherwise; STANDBY -1.
    Busy agents get 0.

    ## Starting State

    The first ``n_robots`` start poses of the scene (the start hall), clock at 0 s, the map
    holding only the robots' first depth scans. The world's sensor noise is seeded from the
    reset seed.

    ## Episode End

    Terminated for all agents when no robot can reach a frontier (the nearest-frontier
    explorer's end rule: the mission is over). Truncated for all when ``max_cycles`` steps or
    ``max_time_s`` simulated seconds are reached. ``agents`` is then empty.

    ## Arguments

    ``RescueTeamEnv(scenario="default", n_robots=5, scene_seed=None, max_cycles=5000,
    max_time_s=inf, crop_size=11, camera_in_info=False, victim_check_interval=0,
    world_config=WorldConfig(), reward_fn=table_reward, render_mode=None)``. ``scenario`` is a
    built-in name (default, study-5, study-10, study-15, study-20, cluttered-96) or a scenario
    YAML path; ``scene_seed=None`` keeps the built-in's fixed layout. ``reset(seed=...,
    options={"scenario": ..., "scene_seed": ..., "n_robots": ...})`` switches scene or team size
    for the following episodes. ``victim_check_interval=k`` turns the camera-based victim checks
    on (see ``victim_confidence``). ``camera_in_info=True`` renders the camera of each completed
    agent into ``info["camera"]`` (a ``CameraFrame``; costly). ``render_mode="rgb_array"``:
    ``render()`` returns the merged map (8 px per cell) with trails, frontiers and robots.
    ``get_state()`` / ``set_state(state)`` save and restore the whole episode as plain data
    (numpy arrays, dicts). ``state()`` is the global state for centralised training: ``uint8
    [3, rows, cols]``, the merged map's classes, visited cells and the robots' cells.

    ## Version History

    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "name": "rescue_team_v0",
        "render_fps": 4,
    }

    def __init__(
        self,
        scenario: str | Path = "default",
        n_robots: int = 5,
        *,
        scene_seed: int | None = None,
        max_cycles: int = 5000,
        max_time_s: float = math.inf,
        crop_size: int = 11,
        camera_in_info: bool = False,
        victim_check_interval: int = 0,
        world_config: WorldConfig | None = None,
        reward_fn: RewardFn = table_reward,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got "
                f"{render_mode!r}"
            )
        self.render_mode = render_mode
        self._core = SimEnvCore(
            EnvSettings(
                scenario=scenario,
                scene_seed=scene_seed,
                n_robots=n_robots,
                crop_size=crop_size,
                max_steps=max_cycles,
                max_time_s=max_time_s,
                camera_in_info=camera_in_info,
                victim_check_interval=victim_check_interval,
                world_config=WorldConfig() if world_config is None else world_config,
                reward_fn=reward_fn,
            )
        )
        self.max_cycles = int(max_cycles)
        self._obs_spaces: dict[str, spaces.Dict] = {}
        self._act_spaces: dict[str, spaces.Discrete] = {}
        self._state_space: spaces.Box | None = None
        self._name_agents()
        self.agents: list[str] = []

    def _name_agents(self) -> None:
        self.possible_agents = [f"robot_{i}" for i in range(self._core.n_robots)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}

    # ------------------------------------------------------------------ spaces

    def observation_space(self, agent: str) -> spaces.Dict:
        """The agent's observation space (the same object on every call)."""
        space = self._obs_spaces.get(agent)
        if space is None:
            self._check_agent(agent)
            space = observation_space(self._core.settings.crop_size)
            self._obs_spaces[agent] = space
        return space

    def action_space(self, agent: str) -> spaces.Discrete:
        """``Discrete(6)``, the primitives (the same object on every call)."""
        space = self._act_spaces.get(agent)
        if space is None:
            self._check_agent(agent)
            space = spaces.Discrete(_N_ACTIONS)
            self._act_spaces[agent] = space
        return space

    def _check_agent(self, agent: str) -> int:
        i = self._index.get(agent)
        if i is None:
            raise ValueError(
                f"unknown agent {agent!r}; agents are robot_0 .. robot_{len(self._index) - 1}"
            )
        return i

    # ------------------------------------------------------------------ API

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
        """Start an episode; see the class docstring for ``options``."""
        core = self._core
        self.max_cycles = int(self.max_cycles)
        if self.max_cycles != core.settings.max_steps:
            # PettingZoo's tests set ``max_cycles`` on the instance: honour it.
            core.settings = _replace_steps(core.settings, self.max_cycles)
        core.reset(seed, options)
        if len(self.possible_agents) != core.n_robots:
            self._name_agents()
        self.agents = list(self.possible_agents)
        sim = core.sim
        obs = {a: sim.observation(i) for i, a in enumerate(self.agents)}
        cover = sim.coverage()
        infos = {
            a: {
                "busy": False,
                "primitive": -1,
                "collided": False,
                "duration_s": 0.0,
                "time_s": 0.0,
                "coverage": cover,
                "victims_found": sim.victims_found,
            }
            for a in self.agents
        }
        return obs, infos

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, dict[str, Any]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Command the idle agents, advance the clock to the next completion(s).

        Raises:
            ValueError: An unknown agent or a bad action, or a step after the episode ended.
        """
        if not self.agents:
            raise ValueError("step() called with no live agents: the episode ended, call reset()")
        core = self._core
        sim = core.sim
        for agent in actions:
            self._check_agent(agent)
        for r in sim.world.idle_robots():
            agent = self.possible_agents[int(r)]
            act = actions.get(agent, int(Primitive.STANDBY))
            sim.command(int(r), _check_action(agent, act))
        out = sim.advance()
        core.steps += 1
        completed = {int(r): i for i, r in enumerate(out.robots)}
        terminated = sim.mission_over
        truncated = not terminated and core.truncated()
        cover = sim.coverage()
        camera = core.settings.camera_in_info
        obs: dict[str, dict[str, Any]] = {}
        rewards: dict[str, float] = {}
        infos: dict[str, dict[str, Any]] = {}
        for r, agent in enumerate(self.agents):
            obs[agent] = sim.observation(r)
            i = completed.get(r)
            done = i is not None
            rewards[agent] = float(out.rewards[i]) if done else 0.0
            info: dict[str, Any] = {
                "busy": not done,
                "primitive": int(out.primitives[i]) if done else -1,
                "collided": bool(out.collided[i]) if done else False,
                "duration_s": float(out.durations_s[i]) if done else 0.0,
                "time_s": out.time_s,
                "coverage": cover,
                "victims_found": sim.victims_found,
            }
            if camera and done:
                info["camera"] = sim.camera(r)
            infos[agent] = info
        terminations = dict.fromkeys(self.agents, terminated)
        truncations = dict.fromkeys(self.agents, truncated)
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    @property
    def state_space(self) -> spaces.Box:
        """Space of :meth:`state`: ``Box(0, [4, 1, 1], (3, rows, cols), uint8)``."""
        shape = self._core.sim.scene.shape
        if self._state_space is None or self._state_space.shape[1:] != shape:
            high = np.empty((3, *shape), dtype=np.uint8)
            high[0] = max(CellClass)
            high[1:] = 1
            self._state_space = spaces.Box(0, high, dtype=np.uint8)
        return self._state_space

    def state(self) -> np.ndarray:
        """The global state for centralised training (e.g. QMIX, MAPPO critics).

        ``uint8 [3, rows, cols]``: the merged map's classes, cells visited by any robot, and
        the robots' cells (1 where a robot stands).
        """
        sim = self._core.sim
        out = np.zeros(self.state_space.shape, dtype=np.uint8)
        out[0] = sim.team_map.merged
        out[1] = sim.team_map.visited_any
        out[2, sim.world.rows, sim.world.cols] = 1
        return out

    def render(self) -> np.ndarray | None:
        """The merged map as ``uint8 [H * 8, W * 8, 3]`` (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        return self._core.sim.picture()

    def close(self) -> None:
        """Nothing to release (no windows, no files)."""

    # ------------------------------------------------------------------ save / restore

    def get_state(self) -> dict[str, Any]:
        """The whole episode as plain data (numpy arrays, dicts, ints, strings)."""
        state = self._core.get_state()
        state["agents"] = list(self.agents)
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s result; stepping on reproduces the original episode.

        Raises:
            usarteam.envs.StateFileError: A malformed state (checked before the env changes;
                see :meth:`usarteam.envs.base.SimEnvCore.set_state`).
        """
        agents = state.get("agents") if isinstance(state, dict) else None
        n = state.get("n_robots") if isinstance(state, dict) else None
        valid_n = isinstance(n, int) and not isinstance(n, bool) and 0 < n <= 10**4
        names = {f"robot_{i}" for i in range(n)} if valid_n else set()  # type: ignore[arg-type]
        if valid_n and (
            not isinstance(agents, list)
            or not all(isinstance(a, str) and a in names for a in agents)
            or len(set(agents)) != len(agents)
        ):
            raise StateFileError(
                f"state: agents is {str(agents)[:60]}, expected distinct robot_k names"
            )
        self._core.set_state(state, extra=("agents",))
        if len(self.possible_agents) != self._core.n_robots:
            self._name_agents()
        self.agents = list(agents)

    @property
    def unwrapped(self) -> RescueTeamEnv:
        return self

    @property
    def sim(self) -> Any:
        """The underlying :class:`usarteam.envs.core.RescueSim` (world, team map)."""
        return self._core.sim


def _replace_steps(settings: EnvSettings, max_steps: int) -> EnvSettings:
    from dataclasses import replace

    return replace(settings, max_steps=max_steps)
