"""What the Gymnasium and PettingZoo envs share: scene resolution, reset options, save/restore."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from usarteam.envs.core import RescueSim
from usarteam.envs.rewards import RewardFn, table_reward
from usarteam.scene.builtins import resolve_scene
from usarteam.scene.types import Scene
from usarteam.world import WorldConfig

RESET_OPTIONS = ("scenario", "scene_seed", "n_robots")
"""Keys ``reset(options=...)`` understands; others are ignored with a warning."""
STATE_VERSION = 1
"""Version of the dict :meth:`SimEnvCore.get_state` returns."""


@dataclass(frozen=True)
class EnvSettings:
    """Constructor arguments common to both envs (see the env docstrings)."""

    scenario: str | Path = "default"
    """A built-in scene name (``usarteam.scene.BUILTIN_SCENES``) or a scenario YAML path."""
    scene_seed: int | None = None
    """Layout seed of a built-in scene; ``None``: the built-in's fixed layout."""
    n_robots: int = 5
    """Team size."""
    crop_size: int = 11
    """Side of the ``local_map`` crop (odd)."""
    max_steps: int = 5000
    """Env steps after which the episode is truncated."""
    max_time_s: float = math.inf
    """Simulated seconds after which the episode is truncated."""
    camera_in_info: bool = False
    """Render the camera of every robot that completed a primitive into ``info["camera"]``."""
    victim_check_interval: int = 0
    """Camera-based victim checks every ``k`` primitives per robot (``0``: never)."""
    world_config: WorldConfig = field(default_factory=WorldConfig)
    """Kinematics and sensors of the world."""
    reward_fn: RewardFn = table_reward
    """Scores each completed primitive."""

    def __post_init__(self) -> None:
        if isinstance(self.max_steps, bool) or int(self.max_steps) != self.max_steps:
            raise ValueError(f"max_steps must be a positive int, got {self.max_steps!r}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be a positive int, got {self.max_steps!r}")
        if not self.max_time_s > 0:
            raise ValueError(f"max_time_s must be > 0, got {self.max_time_s!r}")
        if not isinstance(self.world_config, WorldConfig):
            raise ValueError(f"world_config must be a WorldConfig, got {self.world_config!r}")
        if not callable(self.reward_fn):
            raise ValueError(f"reward_fn must be callable, got {self.reward_fn!r}")


def _check_n_robots(n_robots: Any, scene: Scene) -> int:
    if isinstance(n_robots, bool) or int(n_robots) != n_robots or n_robots < 1:
        raise ValueError(f"n_robots must be a positive int, got {n_robots!r}")
    if n_robots > len(scene.starts):
        raise ValueError(
            f"n_robots={n_robots} but scene {scene.name!r} has {len(scene.starts)} start poses; "
            "use fewer robots or a bigger scenario"
        )
    return int(n_robots)


class SimEnvCore:
    """Owns the :class:`RescueSim` of an env and rebuilds it when the reset options ask.

    Args:
        settings: The env's constructor arguments.
    """

    def __init__(self, settings: EnvSettings) -> None:
        self.settings = settings
        self._scenes: dict[tuple[str, int | None], Scene] = {}
        self.scenario = str(settings.scenario)
        self.scene_seed = settings.scene_seed
        self.n_robots = _check_n_robots(settings.n_robots, self._scene())
        self.sim = self._build()
        self.np_random, self.np_random_seed = seeding.np_random(None)
        self.steps = 0

    def _scene(self) -> Scene:
        key = (self.scenario, self.scene_seed)
        scene = self._scenes.get(key)
        if scene is None:
            scene = resolve_scene(self.scenario, self.scene_seed)
            self._scenes = {key: scene}  # keep one: scenes hold big heightmaps
        return scene

    def _build(self) -> RescueSim:
        s = self.settings
        return RescueSim(
            self._scene(),
            self.n_robots,
            s.world_config,
            crop_size=s.crop_size,
            victim_check_interval=s.victim_check_interval,
            reward_fn=s.reward_fn,
        )

    def reset(self, seed: int | None, options: dict[str, Any] | None) -> None:
        """Apply the reset options, re-seed if asked and start a mission."""
        if seed is not None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            warnings.warn(
                f"reset options {unknown} are not used (known: {', '.join(RESET_OPTIONS)})",
                stacklevel=3,
            )
        rebuild = False
        if "scenario" in options and str(options["scenario"]) != self.scenario:
            self.scenario = str(options["scenario"])
            rebuild = True
        if "scene_seed" in options and options["scene_seed"] != self.scene_seed:
            seed_value = options["scene_seed"]
            self.scene_seed = None if seed_value is None else int(seed_value)
            rebuild = True
        n = options.get("n_robots", self.n_robots)
        if rebuild or n != self.n_robots:
            self.n_robots = _check_n_robots(n, self._scene())
            self.sim = self._build()
        # One draw per reset gives the world its seed: the same reset seed, the same episode.
        world_seed = int(self.np_random.integers(0, 2**63 - 1))
        self.sim.reset(world_seed)
        self.steps = 0

    def truncated(self) -> bool:
        """Whether a step or time limit is reached."""
        s = self.settings
        return self.steps >= s.max_steps or self.sim.world.time_s >= s.max_time_s

    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue the episode, as plain data."""
        return {
            "version": STATE_VERSION,
            "scenario": self.scenario,
            "scene_seed": self.scene_seed,
            "n_robots": self.n_robots,
            "steps": self.steps,
            "np_random": _plain_copy(self.np_random.bit_generator.state),
            "sim": self.sim.get_state(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s result (rebuilding the scene if it differs)."""
        version = state.get("version")
        if version != STATE_VERSION:
            raise ValueError(
                f"env state version {version!r} is not supported (expected {STATE_VERSION})"
            )
        seed_value = state["scene_seed"]
        key = (str(state["scenario"]), None if seed_value is None else int(seed_value))
        if key != (self.scenario, self.scene_seed) or int(state["n_robots"]) != self.n_robots:
            self.scenario, self.scene_seed = key
            self.n_robots = _check_n_robots(int(state["n_robots"]), self._scene())
            self.sim = self._build()
        self.sim.set_state(state["sim"])
        self.steps = int(state["steps"])
        self.np_random = np.random.Generator(np.random.PCG64())
        self.np_random.bit_generator.state = _plain_copy(state["np_random"])


def _plain_copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain_copy(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.copy()
    return value
