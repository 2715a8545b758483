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
from usarteam.envs.render import HumanWindow
from usarteam.envs.rescue_team import _check_action
from usarteam.envs.rewards import RewardFn, exploration_reward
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
    for the desired direction. The observation's ``action_mask`` (and ``action_masks()``, the
    sb3-contrib ``MaskablePPO`` hook) says which actions are allowed: all six, unless
    ``mask_known_obstacles=True`` rules out moves into known obstacles. With ``strict=True`` a
    masked-out action raises ``ValueError``; otherwise it is executed.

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
    - ``action_mask``: ``MultiBinary(6)``, 1 for each allowed action (see Action Space).
    - ``busy``: ``Discrete(2)``, always 0 here (one robot is never busy between steps; the
      field keeps the team env's observation space).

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

    ## Starting State

    A layout of the scene family drawn from the reset seed (``scene_seed=None``, the default:
    ``reset(seed=k)`` gives layout ``k``'s episode, ``reset()`` continues the generator, so
    vector envs with autoreset see fresh layouts), the robot at the layout's first start pose
    (the start hall), clock at 0 s, the map holding only the first depth scan. The world's
    sensor noise is seeded from the reset seed.

    ## Episode End

    Terminated when no frontier is reachable (the nearest-frontier explorer's end rule: the
    scene is explored). Truncated after ``max_steps`` steps or ``max_time_s`` simulated seconds.

    ## Arguments

    ``gymnasium.make("usarteam/Rescue-v0", scenario="default", scene_seed=None, num_layouts=0,
    max_steps=5000, max_time_s=inf, crop_size=11, camera_in_info=False,
    victim_check_interval=0, strict=False, mask_known_obstacles=False, world_config=WorldConfig(),
    reward_fn=exploration_reward, render_mode=None, render_victims=False)``. ``scenario`` is
    a built-in name (default, study-5, study-10, study-15, study-20, cluttered-96: the family;
    its area and number of sub-scenes stay fixed, the grid's rows x cols vary by layout) or a
    scenario YAML path (one layout). ``scene_seed``: ``None`` a fresh layout per reset; an int
    pins that layout; ``"builtin"`` pins the built-in's fixed layout (the experiments').
    ``num_layouts=N > 0`` draws layouts ``0 .. N-1`` only (Procgen's ``num_levels``).
    ``reset(options={"scene_seed": k})`` plays layout ``k`` in that episode only;
    ``options={"scenario": name}`` switches the scene family from then on. The last 16
    layouts stay built: replaying one resets fast, a new one costs its generation.
    ``victim_check_interval=k`` turns the camera-based victim checks on (see
    ``victim_confidence``). ``camera_in_info=True`` renders the camera after every step into
    ``info["camera"]``: ``{"rgb": uint8 [240, 320, 3], "depth_m": float32 [240, 320]}``
    (plain arrays; costly). ``render_mode="rgb_array"``: ``render()`` returns the map (12 px
    per cell; palette in ``usarteam.envs.render``) with the trail, frontiers and the robot
    (id on it, a white bar on its front), a legend panel on the right, and with
    ``render_victims=True`` the ground-truth victims outlined in magenta.
    ``render_mode="human"`` shows that frame in a matplotlib window after every step (it
    raises ``NoDisplayError`` where no display exists; ``MPLBACKEND=Agg`` draws off-screen).
    ``get_state()`` / ``set_state(state)`` save and restore the episode as plain data.

    ## Info

    ``primitive`` (the completed one, ``-1`` after reset), ``collided``, ``duration_s``,
    ``time_s`` (the clock), ``new_cells`` (cells the scan newly classified), ``coverage``
    (fraction of the layout's accessible cells observed) and ``victims_found`` (victims
    found by tags so far), ``layout`` (the layout seed, ``-1`` for a scenario file); the
    last three are ground truth, for logging. All plain Python scalars or numpy arrays.

    ## Version History

    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: str | Path = "default",
        *,
        scene_seed: int | str | None = None,
        num_layouts: int = 0,
        max_steps: int = 5000,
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
        self._window = HumanWindow("usarteam/Rescue-v0", 4) if render_mode == "human" else None
        self._core = SimEnvCore(
            EnvSettings(
                scenario=scenario,
                scene_seed=scene_seed,
                num_layouts=num_layouts,
                n_robots=1,
                crop_size=crop_size,
                max_steps=max_steps,
                max_time_s=max_time_s,
                camera_in_info=camera_in_info,
                victim_check_interval=victim_check_interval,
                strict=strict,
                mask_known_obstacles=mask_known_obstacles,
                world_config=WorldConfig() if world_config is None else world_config,
                reward_fn=reward_fn,
            )
        )
        self.observation_space = observation_space(crop_size)
        self.action_space = spaces.Discrete(len(Primitive))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode on a layout drawn from the seed (see Starting State, Arguments)."""
        super().reset(seed=seed)
        options = dict(options or {})
        if options.get("n_robots", 1) != 1:
            raise ValueError(
                f"RescueEnv drives one robot, got options n_robots={options['n_robots']!r}; "
                "use usarteam.envs.parallel_env for teams"
            )
        core = self._core
        # Gymnasium's reset seeded self.np_random; the layout and the world's seed come from it.
        core.np_random = self.np_random
        core.reset(None, options)
        sim = core.sim
        info = self._info(-1, False, 0.0, 0.0, 0)
        if self._window is not None:
            self.render()
        return sim.observation(0), info

    def _info(
        self, primitive: int, collided: bool, duration_s: float, time_s: float, new_cells: int
    ) -> dict[str, Any]:
        core = self._core
        sim = core.sim
        info: dict[str, Any] = {
            "primitive": primitive,
            "collided": collided,
            "duration_s": duration_s,
            "time_s": time_s,
            "new_cells": new_cells,
            "coverage": sim.coverage(),
            "victims_found": sim.victims_found,
            "layout": -1 if core.scene_seed is None else core.scene_seed,
        }
        if core.settings.camera_in_info:
            info["camera"] = sim.camera_info(0)
        return info

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Run one primitive to completion.

        Raises:
            ValueError: On an action outside ``Discrete(6)``, or (``strict=True``) outside the
                ``action_mask``.
        """
        core = self._core
        sim = core.sim
        act = _check_action("the robot", action)
        if core.settings.strict and not sim.action_mask(0)[act]:
            raise ValueError(
                f"action {act} ({Primitive(act).name}) is masked out (action_mask "
                f"{sim.action_mask(0).tolist()}; strict=True)"
            )
        sim.command(0, act)
        out = sim.advance()
        core.steps += 1
        terminated = sim.mission_over
        truncated = not terminated and core.truncated()
        info = self._info(
            int(out.primitives[0]),
            bool(out.collided[0]),
            float(out.durations_s[0]),
            out.time_s,
            int(out.new_cells[0]),
        )
        if self._window is not None:
            self.render()
        return sim.observation(0), float(out.rewards[0]), terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """``bool [6]`` the allowed actions now (sb3-contrib ``MaskablePPO``'s hook)."""
        return self._core.sim.action_mask(0).astype(bool)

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

    def get_state(self) -> dict[str, Any]:
        """The whole episode as plain data (numpy arrays, dicts, ints, strings)."""
        return self._core.get_state()

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s result; stepping on reproduces the original episode.

        Raises:
            ValueError: The state is a team's (more than one robot) or of another version.
        """
        if int(state.get("n_robots", 1)) != 1:
            raise ValueError(
                f"state holds {state['n_robots']} robots; RescueEnv drives one (restore team "
                "states into usarteam.envs.parallel_env)"
            )
        self._core.set_state(state)
        self._np_random = self._core.np_random

    @property
    def sim(self) -> Any:
        """The current layout's :class:`usarteam.envs.core.RescueSim` (world, team map); a
        new layout brings a new one."""
        return self._core.sim
