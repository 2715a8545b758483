"""The Gymnasium ``Env`` of one rescue robot: navigation and exploration."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from usarteam.envs.base import EnvSettings, SimEnvCore
from usarteam.envs.core import observation_space
from usarteam.envs.rescue_team import _check_action
from usarteam.envs.rewards import RewardFn, table_reward
from usarteam.envs.state_io import StateFileError
from usarteam.world import WorldConfig
from usarteam.world.types import Primitive

__all__ = ["RescueEnv"]


class RescueEnv(gymnasium.Env):
    """One rescue robot exploring a USAR scene alone (Gymnasium, ``usarteam/Rescue-v0``).

    The robot maps the scene from its depth scans by plane-fit terrain classification (the
    mission loop's pipeline) and should explore every reachable cell without colliding. One
    ``step`` is one primitive: the clock advances until it completes.

    ## Action Space

    ``Discrete(6)``, the world's primitives: 0 ROTATE_LEFT (45 deg, 0.5 s), 1 ROTATE_RIGHT,
    2 FORWARD (one cell, 1 s; diagonal x sqrt 2; climbable rubble x 2), 3 BACKWARD, 4 TAG (1 s),
    5 STANDBY (1 s). Durations are rounded to the world's clock quantum.
    TAG marks the most confident untagged victim candidate inside the ``local_map`` crop, or,
    with none there, the cell in front. A tag confirms a victim on the team map: the cell reads
    VICTIM (not traversable for the planner) from then on, so a false tag also blocks that cell
    for the desired direction.

    ## Observation Space

    ``Dict``. Directions are relative to the robot's heading: index ``k`` is ``k`` x 45 deg
    counter-clockwise from straight ahead (0 ahead, 2 left, 4 behind, 6 right).

    - ``neighbours``: ``MultiDiscrete([5] * 8)``, the map class (0 UNKNOWN, 1 OPEN,
      2 CLIMBABLE, 3 NON_CLIMBABLE, 4 VICTIM) of the 8 surrounding cells; beyond the grid reads
      NON_CLIMBABLE.
    - ``robots_adjacent``: ``MultiBinary(8)``, another robot on that neighbour (always 0 alone).
    - ``direction``: ``Discrete(9)``, the desired exploration direction: the first step of the
      shortest known path to the nearest frontier; 8 = no reachable frontier.
    - ``heading``: ``Discrete(8)``, the absolute heading (0 east, 2 north), to read the map crop.
    - ``local_map``: ``Box(0, [4, 1, 1, 1], (4, crop_size, crop_size), uint8)``, north-up (not
      rotated) crop of the map centred on the robot; channels: class, visited, robot present
      (the robot itself at the centre), untagged victim candidate.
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

    ## Starting State

    The scene's first start pose (the start hall), clock at 0 s, the map holding only the
    first depth scan. The world's sensor noise is seeded from the reset seed.

    ## Episode End

    Terminated when no frontier is reachable (the nearest-frontier explorer's end rule: the
    scene is explored). Truncated after ``max_steps`` steps or ``max_time_s`` simulated seconds.

    ## Arguments

    ``gymnasium.make("usarteam/Rescue-v0", scenario="default", scene_seed=None, max_steps=5000,
    max_time_s=inf, crop_size=11, camera_in_info=False, victim_check_interval=0,
    world_config=WorldConfig(), reward_fn=table_reward, render_mode=None)``. ``scenario`` is a
    built-in name (default, study-5, study-10, study-15, study-20, cluttered-96) or a scenario
    YAML path; ``scene_seed=None`` keeps the built-in's fixed layout. ``reset(seed=...,
    options={"scenario": ..., "scene_seed": ...})`` switches the scene for the following
    episodes. ``victim_check_interval=k`` turns the camera-based victim checks on (see
    ``victim_confidence``). ``camera_in_info=True`` renders the camera after every step into
    ``info["camera"]`` (a ``CameraFrame``; costly). ``render_mode="rgb_array"``: ``render()``
    returns the map (8 px per cell) with the trail, frontiers and the robot. ``get_state()`` /
    ``set_state(state)`` save and restore the episode as plain data.

    ## Version History

    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: str | Path = "default",
        *,
        scene_seed: int | None = None,
        max_steps: int = 5000,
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
                n_robots=1,
                crop_size=crop_size,
                max_steps=max_steps,
                max_time_s=max_time_s,
                camera_in_info=camera_in_info,
                victim_check_interval=victim_check_interval,
                world_config=WorldConfig() if world_config is None else world_config,
                reward_fn=reward_fn,
            )
        )
        self.observation_space = observation_space(crop_size)
        self.action_space = spaces.Discrete(len(Primitive))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode; ``options`` may set ``scenario`` and ``scene_seed``."""
        super().reset(seed=seed)
        options = dict(options or {})
        if options.get("n_robots", 1) != 1:
            raise ValueError(
                f"RescueEnv drives one robot, got options n_robots={options['n_robots']!r}; "
                "use usarteam.envs.parallel_env for teams"
            )
        core = self._core
        # Gymnasium's reset seeded self.np_random; one draw from it seeds the world.
        core.np_random = self.np_random
        core.reset(None, options)
        sim = core.sim
        info = {
            "primitive": -1,
            "collided": False,
            "duration_s": 0.0,
            "time_s": 0.0,
            "coverage": sim.coverage(),
            "victims_found": sim.victims_found,
        }
        if core.settings.camera_in_info:
            info["camera"] = sim.camera(0)
        return sim.observation(0), info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Run one primitive to completion.

        Raises:
            ValueError: On an action outside ``Discrete(6)``.
        """
        core = self._core
        sim = core.sim
        sim.command(0, _check_action("the robot", action))
        out = sim.advance()
        core.steps += 1
        terminated = sim.mission_over
        truncated = not terminated and core.truncated()
        info: dict[str, Any] = {
            "primitive": int(out.primitives[0]),
            "collided": bool(out.collided[0]),
            "duration_s": float(out.durations_s[0]),
            "time_s": out.time_s,
            "coverage": sim.coverage(),
            "victims_found": sim.victims_found,
        }
        if core.settings.camera_in_info:
            info["camera"] = sim.camera(0)
        return sim.observation(0), float(out.rewards[0]), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The map as ``uint8 [H * 8, W * 8, 3]`` (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        return self._core.sim.picture()

    def get_state(self) -> dict[str, Any]:
        """The whole episode as plain data (numpy arrays, dicts, ints, strings)."""
        return self._core.get_state()

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s result; stepping on reproduces the original episode.

        Raises:
            ValueError: The state is a team's (more than one robot) or of another version.
        """
        if not isinstance(state, dict):
            raise StateFileError(f"state is a {type(state).__name__}, expected a mapping")
        if state.get("n_robots", 1) != 1:
            raise StateFileError(
                f"state holds {state['n_robots']} robots; RescueEnv drives one (restore team "
                "states into usarteam.envs.parallel_env)"
            )
        self._core.set_state(state)
        self._np_random = self._core.np_random

    @property
    def sim(self) -> Any:
        """The underlying :class:`usarteam.envs.core.RescueSim` (world, team map)."""
        return self._core.sim
