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
from usarteam.envs.render import HumanWindow
from usarteam.envs.rewards import RewardFn, exploration_reward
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

    ``step(actions)`` starts the action of every idle agent, then advances the clock to the
    next completion: every agent whose primitive completes at that instant (one batch) gets a
    fresh observation and its reward. Agents still executing a primitive are **busy**: they
    keep their previous observation (a copy) with ``busy = 1`` and an ``action_mask`` that
    allows STANDBY only, receive reward 0 and have ``info["busy"] = True``; their action in
    the next ``step`` is ignored. So every step returns at least one completed agent, and
    each agent's reward arrives in the step its primitive completes (``info["duration_s"]``
    says how long it ran, for semi-Markov discounting).

    Missing and busy agents: an idle agent missing from ``actions`` gets STANDBY, a busy
    agent may be left out (or sent anything: it is ignored). With ``strict=True`` both kinds
    of misuse raise ``ValueError``: an idle agent missing from ``actions``, and an action
    outside the agent's ``action_mask`` (anything but STANDBY for a busy agent). Actions for
    unknown agents, or after the episode ended, always raise.

    ## Action Space

    ``Discrete(6)``, the world's primitives: 0 ROTATE_LEFT (45 deg, 0.5 s), 1 ROTATE_RIGHT,
    2 FORWARD (one cell, 1 s; diagonal x sqrt 2; climbable rubble x 2), 3 BACKWARD, 4 TAG (1 s),
    5 STANDBY (1 s). Durations are rounded to the world's clock quantum.
    TAG marks the most confident untagged victim candidate inside the ``local_map`` crop, or,
    with none there, the cell in front. A tag confirms a victim on the team map: the cell reads
    VICTIM (not traversable for the planner) from then on, so a false tag also blocks that cell
    for the desired direction. Each agent's ``action_mask`` says what it may do: an idle agent
    all six (unless ``mask_known_obstacles=True`` rules out moves into known obstacles or
    robots), a busy agent STANDBY only. ``pettingzoo``'s tests and
    ``action_space(a).sample(obs[a]["action_mask"])`` honour it.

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
    - ``action_mask``: ``MultiBinary(6)``, 1 for each allowed action (see Action Space).
    - ``busy``: ``Discrete(2)``, 1 while the agent executes a primitive (see the event-clock
      rule).

    ## Rewards

    Each completed primitive is scored by ``reward_fn``, by default
    ``usarteam.envs.rewards.exploration_reward`` (``ExplorationReward()``): +0.5 per map cell
    the robot's scan newly classified, +10 for a tag that finds a new victim (ground truth: a
    victim's body within one cell of the tagged cell), -2 for a tag that finds none, -0.5 for
    a collision, -0.02 per simulated second. Exploring pays, and the penalties do not swamp
    it. The paper's reward table, which the MAXQ controller trains on, is
    ``reward_fn=usarteam.envs.rewards.table_reward`` (``docs/rewards.md``: +10 avoiding an
    obstacle, +10 into an unvisited cell in the desired direction, -1 a rotation or a move
    within visited cells, -25 a collision, TAG +20 / -20, STANDBY -1, plus shaping terms).
    Busy agents get 0.

    ## Starting State

    A layout of the scene family drawn from the reset seed (``scene_seed=None``, the default:
    ``reset(seed=k)`` gives layout ``k``'s episode, ``reset()`` continues the generator), the
    first ``n_robots`` start poses of the layout (the start hall), clock at 0 s, the map
    holding only the robots' first depth scans. The world's sensor noise is seeded from the
    reset seed.

    ## Episode End

    Terminated for all agents when no robot can reach a frontier (the nearest-frontier
    explorer's end rule: the mission is over). Truncated for all when ``max_cycles`` steps or
    ``max_time_s`` simulated seconds are reached. ``agents`` is then empty.

    ## Arguments

    ``RescueTeamEnv(scenario="default", n_robots=5, scene_seed=None, num_layouts=0,
    max_cycles=5000, max_time_s=inf, crop_size=11, camera_in_info=False,
    victim_check_interval=0, strict=False, mask_known_obstacles=False, world_config=WorldConfig(),
    reward_fn=exploration_reward, render_mode=None, render_victims=False)``. ``scenario`` is
    a built-in name (default, study-5, study-10, study-15, study-20, cluttered-96: the family;
    its area and number of sub-scenes stay fixed, the grid's rows x cols vary by layout) or a
    scenario YAML path (one layout). ``scene_seed``: ``None`` a fresh layout per reset; an int
    pins that layout; ``"builtin"`` pins the built-in's fixed layout (the experiments').
    ``num_layouts=N > 0`` draws layouts ``0 .. N-1`` only (Procgen's ``num_levels``).
    ``reset(options={"scene_seed": k})`` plays layout ``k`` in that episode only;
    ``options={"scenario": ..., "n_robots": ...}`` switch the scene family or team size from
    then on. The last 16 layouts stay built: replaying one resets fast, a new one costs its
    generation. ``victim_check_interval=k`` turns the camera-based victim checks on (see
    ``victim_confidence``). ``camera_in_info=True`` renders the camera of each completed agent
    into ``info["camera"]``: ``{"rgb": uint8 [240, 320, 3], "depth_m": float32 [240, 320]}``
    (plain arrays; costly). ``render_mode="rgb_array"``: ``render()`` returns the merged map
    (12 px per cell; palette in ``usarteam.envs.render``) with trails, frontiers and robots
    (each in its own colour with its id on it and a white bar on its front), a legend panel on
    the right, and with ``render_victims=True`` the ground-truth victims outlined in magenta.
    ``render_mode="human"`` shows that frame in a matplotlib window after every step (it
    raises ``NoDisplayError`` where no display exists; ``MPLBACKEND=Agg`` draws off-screen).
    ``get_state()`` / ``set_state(state)`` save and restore the whole episode as plain data
    (numpy arrays, dicts). ``state()`` is the global state for centralised training: ``uint8
    [3, rows, cols]``, the merged map's classes, visited cells and the robots' cells
    (``state_space`` follows the layout's grid size; pin ``scene_seed`` for a fixed one).

    ## Info

    Per agent: ``busy``, ``primitive`` (the completed one, ``-1`` if none), ``collided``,
    ``duration_s``, ``time_s`` (the clock), ``new_cells`` (cells its scan newly classified),
    ``coverage`` (fraction of the layout's accessible cells the team has observed),
    ``victims_found`` (victims found by tags so far), ``layout`` (the layout seed, ``-1``
    for a scenario file); the last three are ground truth, for logging. All plain Python
    scalars or numpy arrays.

    ## Version History

    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["human", "rgb_array"],
        "name": "rescue_team_v0",
        "render_fps": 4,
    }

    def __init__(
        self,
        scenario: str | Path = "default",
        n_robots: int = 5,
        *,
        scene_seed: int | str | None = None,
        num_layouts: int = 0,
        max_cycles: int = 5000,
        max_time_s: float = math.inf,
        crop_size: int = 11,
        camera_in_info: bool = False,
        victim_check_interval: int = 0,
        strict: bool = False,
        mask_known_obstacles: bool = False,
        world_config: WorldConfig | None = None,
        reward_fn: RewardFn = exploration_reward,
        render_mode: str | None = None,
        render_victims: bool = False,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got "
                f"{render_mode!r}"
            )
        self.render_mode = render_mode
        self.render_victims = bool(render_victims)
        self._window = HumanWindow("rescue_team_v0", 4) if render_mode == "human" else None
        self._core = SimEnvCore(
            EnvSettings(
                scenario=scenario,
                scene_seed=scene_seed,
                num_layouts=num_layouts,
                n_robots=n_robots,
                crop_size=crop_size,
                max_steps=max_cycles,
                max_time_s=max_time_s,
                camera_in_info=camera_in_info,
                victim_check_interval=victim_check_interval,
                strict=strict,
                mask_known_obstacles=mask_known_obstacles,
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
        """Start an episode on a layout drawn from the seed (see Starting State, Arguments)."""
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
        base = self._shared_info(0.0)
        infos = {}
        for i, a in enumerate(self.agents):
            info = {"busy": False, "primitive": -1, "collided": False, "duration_s": 0.0}
            info.update(base)
            info["new_cells"] = 0
            if core.settings.camera_in_info:
                info["camera"] = sim.camera_info(i)
            infos[a] = info
        if self._window is not None:
            self.render()
        return obs, infos

    def _shared_info(self, time_s: float) -> dict[str, Any]:
        core = self._core
        return {
            "time_s": time_s,
            "coverage": core.sim.coverage(),
            "victims_found": core.sim.victims_found,
            "layout": -1 if core.scene_seed is None else core.scene_seed,
        }

    def _command(self, actions: dict[str, Any]) -> None:
        """Start the idle agents' actions (the event-clock rule; ``strict`` checks)."""
        sim = self._core.sim
        strict = self._core.settings.strict
        live = set(self.agents)
        for agent, act in actions.items():
            i = self._check_agent(agent)
            if agent not in live:
                raise ValueError(f"action for {agent!r}, which is not live (agents: {self.agents})")
            if strict:
                a = _check_action(agent, act)
                if not sim.action_mask(i)[a]:
                    state = "busy, so only STANDBY" if sim.is_busy(i) else "masked out"
                    raise ValueError(
                        f"action {a} ({Primitive(a).name}) for {agent} is not allowed: the agent "
                        f"is {state} (action_mask {sim.action_mask(i).tolist()}; strict=True)"
                    )
        for r in sim.world.idle_robots():
            agent = self.possible_agents[int(r)]
            if agent in actions:
                act = actions[agent]
            elif strict:
                raise ValueError(
                    f"{agent} is idle but has no action (strict=True: send every idle agent an "
                    "action, e.g. STANDBY = 5)"
                )
            else:
                act = int(Primitive.STANDBY)
            sim.command(int(r), _check_action(agent, act))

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
            ValueError: An unknown or not-live agent, a bad action, a step after the episode
                ended, or (``strict=True``) an idle agent without an action or an action
                outside an agent's ``action_mask``.
        """
        if not self.agents:
            raise ValueError("step() called with no live agents: the episode ended, call reset()")
        core = self._core
        sim = core.sim
        self._command(actions)
        out = sim.advance()
        core.steps += 1
        completed = {int(r): i for i, r in enumerate(out.robots)}
        terminated = sim.mission_over
        truncated = not terminated and core.truncated()
        base = self._shared_info(out.time_s)
        camera = core.settings.camera_in_info
        obs: dict[str, dict[str, Any]] = {}
        rewards: dict[str, float] = {}
        infos: dict[str, dict[str, Any]] = {}
        for r, agent in enumerate(self.agents):
            obs[agent] = sim.observation(r)
            i = completed.get(r)
            if i is None:
                rewards[agent] = 0.0
                info: dict[str, Any] = {
                    "busy": True,
                    "primitive": -1,
                    "collided": False,
                    "duration_s": 0.0,
                }
                info.update(base)
                info["new_cells"] = 0
            else:
                rewards[agent] = float(out.rewards[i])
                info = {
                    "busy": False,
                    "primitive": int(out.primitives[i]),
                    "collided": bool(out.collided[i]),
                    "duration_s": float(out.durations_s[i]),
                }
                info.update(base)
                info["new_cells"] = int(out.new_cells[i])
                if camera:
                    info["camera"] = sim.camera_info(r)
            infos[agent] = info
        terminations = dict.fromkeys(self.agents, terminated)
        truncations = dict.fromkeys(self.agents, truncated)
        if terminated or truncated:
            self.agents = []
        if self._window is not None:
            self.render()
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
        """``rgb_array``: the frame ``uint8 [H, W, 3]``; ``human``: draw it in the window."""
        if self.render_mode is None:
            return None
        frame = self._core.sim.picture(victims=self.render_victims)
        if self._window is not None:
            self._window.show(frame)
            return None
        return frame

    def close(self) -> None:
        """Close the ``human`` window, if any."""
        if self._window is not None:
            self._window.close()

    # ------------------------------------------------------------------ save / restore

    def get_state(self) -> dict[str, Any]:
        """The whole episode as plain data (numpy arrays, dicts, ints, strings)."""
        state = self._core.get_state()
        state["agents"] = list(self.agents)
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s result; stepping on reproduces the original episode."""
        self._core.set_state(state)
        if len(self.possible_agents) != self._core.n_robots:
            self._name_agents()
        self.agents = [str(a) for a in state["agents"]]

    @property
    def unwrapped(self) -> RescueTeamEnv:
        return self

    @property
    def sim(self) -> Any:
        """The current layout's :class:`usarteam.envs.core.RescueSim` (world, team map); a
        new layout brings a new one."""
        return self._core.sim


def _replace_steps(settings: EnvSettings, max_steps: int) -> EnvSettings:
    from dataclasses import replace

    return replace(settings, max_steps=max_steps)
