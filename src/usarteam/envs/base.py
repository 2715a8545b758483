"""What the Gymnasium and PettingZoo envs share: scene resolution, reset options, save/restore."""

from __future__ import annotations

import math
import warnings
from collections import OrderedDict
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from usarteam.envs.core import RescueSim
from usarteam.envs.rewards import RewardFn, exploration_reward
from usarteam.envs.state_io import StateFileError, check_like
from usarteam.scene.builtins import BUILTIN_SPECS, resolve_scene
from usarteam.scene.types import Scene
from usarteam.world import WorldConfig

RESET_OPTIONS = ("scenario", "scene_seed", "n_robots")
"""Keys ``reset(options=...)`` understands; others are ignored with a warning."""
BUILTIN_LAYOUT = "builtin"
"""``scene_seed="builtin"`` pins the built-in scene's own fixed layout (the one
``usarteam.scene.builtin_scene(name)`` and the experiments use)."""
LAYOUT_CACHE_SIZE = 16
"""Layouts (scene + world) an env keeps built; replaying one of them resets in well under a
millisecond, a new one costs the scene generator and the world's ray tables."""
STATE_VERSION = 2
"""Version of the dict :meth:`SimEnvCore.get_state` returns."""


@dataclass(frozen=True)
class EnvSettings:
    """Constructor arguments common to both envs (see the env docstrings)."""

    scenario: str | Path = "default"
    """A built-in scene name (``usarteam.scene.BUILTIN_SCENES``) or a scenario YAML path."""
    scene_seed: int | str | None = None
    """Layout of a built-in scene: ``None`` draws a fresh layout on every reset from the
    env's seeded generator (``reset(seed=k)``: one layout per ``k``); an int pins that layout;
    ``"builtin"`` pins the built-in's own fixed layout. A scenario file has one layout."""
    num_layouts: int = 0
    """With ``scene_seed=None``: ``0`` draws from unlimited layouts; ``N > 0`` draws layout
    seeds ``0 .. N-1`` only (Procgen's ``num_levels``: a fixed training set of layouts)."""
    strict: bool = False
    """Make misuse an error: an action outside the agent's ``action_mask`` (e.g. for a busy
    agent) or an idle agent missing from the action dict raises ``ValueError``."""
    mask_known_obstacles: bool = False
    """The ``action_mask`` also rules out FORWARD / BACKWARD into a cell the team map knows
    as NON_CLIMBABLE or VICTIM, off the grid, or holding another robot (a hand-written rule,
    off by default)."""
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
    reward_fn: RewardFn = exploration_reward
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
        c = self.crop_size
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 3 or c % 2 == 0:
            raise ValueError(
                f"crop_size must be an odd int >= 3 (the robot is the centre), got {c!r}"
            )
        k = self.victim_check_interval
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise ValueError(f"victim_check_interval must be an int >= 0 (0 = never), got {k!r}")
        _check_scene_seed(self.scene_seed, "scene_seed")
        n = self.num_layouts
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"num_layouts must be an int >= 0 (0 = unlimited), got {n!r}")


def _check_scene_seed(value: Any, where: str) -> int | str | None:
    if value is None or value == BUILTIN_LAYOUT:
        return value
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(
            f"{where} must be None (a fresh layout per reset), an int >= 0 (that layout) or "
            f"{BUILTIN_LAYOUT!r} (the built-in's fixed layout), got {value!r}"
        )
    return int(value)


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
    """Owns the :class:`RescueSim` of an env: draws each episode's layout and keeps the
    recently used layouts built.

    Args:
        settings: The env's constructor arguments.
    """

    def __init__(self, settings: EnvSettings) -> None:
        self.settings = settings
        self._sims: OrderedDict[tuple[str, int | None, int], RescueSim] = OrderedDict()
        self._scene_key: tuple[str, int | None] | None = None
        self._scene: Scene | None = None
        self.scenario = str(settings.scenario)
        if self.scenario not in BUILTIN_SPECS and not Path(self.scenario).exists():
            resolve_scene(self.scenario)  # one clear ScenarioError naming the bad scenario
        layout = _layout_of(self.scenario, settings.scene_seed)
        if layout is None and self.scenario in BUILTIN_SPECS:
            # Before the first reset: the built-in's fixed layout.
            layout = BUILTIN_SPECS[self.scenario].default_seed
        n = settings.n_robots
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n_robots must be a positive int, got {n!r}")
        self.scene_seed, self.n_robots = layout, int(n)
        # Built on first use: a fresh-layout env builds only the layouts it resets to.
        self._sim: RescueSim | None = None
        self.np_random, self.np_random_seed = seeding.np_random(None)
        self.steps = 0

    @property
    def sim(self) -> RescueSim:
        """The current layout's sim (before the first reset: the pinned or fixed layout)."""
        if self._sim is None:
            scene = self._scene_for(self.scenario, self.scene_seed)
            n = _check_n_robots(self.n_robots, scene)
            self._sim = self._sim_for(self.scenario, self.scene_seed, n, scene=scene)
        return self._sim

    def _scene_for(self, scenario: str, layout: int | None) -> Scene:
        """The scene of ``layout`` (from a cached sim, or generated / loaded)."""
        key = (scenario, layout)
        for (name, lay, _), sim in self._sims.items():
            if (name, lay) == key:
                return sim.scene
        if self._scene_key != key or self._scene is None:
            self._scene = _shared_scene(scenario, layout)
            self._scene_key = key
        return self._scene

    def _sim_for(
        self,
        scenario: str,
        layout: int | None,
        n_robots: int,
        seed: int | None = None,
        *,
        scene: Scene | None = None,
    ) -> RescueSim:
        """The sim of ``layout`` and team size (built on first use, then cached); with
        ``seed``, reset with it (a sim built here is built started: :meth:`RescueSim.started`).
        ``scene``: :meth:`_scene_for`'s scene of ``layout``, if the caller has it."""
        key = (scenario, layout, n_robots)
        sim = self._sims.get(key)
        if sim is not None:
            self._sims.move_to_end(key)
            if seed is not None:
                sim.reset(seed)
            return sim
        s = self.settings
        if scene is None:
            scene = self._scene_for(scenario, layout)
        options: dict[str, Any] = {
            "crop_size": s.crop_size,
            "victim_check_interval": s.victim_check_interval,
            "reward_fn": s.reward_fn,
            "mask_known_obstacles": s.mask_known_obstacles,
        }
        if seed is None:
            sim = RescueSim(scene, n_robots, s.world_config, **options)
        else:
            sim = RescueSim.started(scene, n_robots, s.world_config, seed, **options)
        self._sims[key] = sim
        while len(self._sims) > LAYOUT_CACHE_SIZE:
            self._sims.popitem(last=False)
        return sim

    def reset(self, seed: int | None, options: dict[str, Any] | None) -> None:
        """Apply the reset options, re-seed if asked, draw the layout and start a mission.

        ``scenario`` and ``n_robots`` in ``options`` reconfigure the env (this and the
        following episodes); ``scene_seed`` picks this episode's layout only.
        """
        if seed is not None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        options = dict(options or {})
        if options:
            unknown = sorted(set(options) - set(RESET_OPTIONS))
            if unknown:
                warnings.warn(
                    f"reset options {unknown} are not used (known: {', '.join(RESET_OPTIONS)})",
                    stacklevel=3,
                )
        scenario = str(options.get("scenario", self.scenario))
        pinned = self.settings.scene_seed
        if "scene_seed" in options:
            pinned = _check_scene_seed(options["scene_seed"], 'reset option "scene_seed"')
        layout = _layout_of(scenario, pinned)
        if layout is None and pinned is None and scenario in BUILTIN_SPECS:
            n_layouts = int(self.settings.num_layouts)
            layout = int(self.np_random.integers(n_layouts if n_layouts else 2**31 - 1))
        scene = self._scene_for(scenario, layout)
        n = _check_n_robots(options.get("n_robots", self.n_robots), scene)
        # One draw per reset gives the world its seed: the same reset seed, the same episode.
        world_seed = int(self.np_random.integers(0, 2**63 - 1))
        self._sim = self._sim_for(scenario, layout, n, world_seed, scene=scene)
        self.scenario, self.scene_seed, self.n_robots = scenario, layout, n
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

    def set_state(self, state: dict[str, Any], extra: Collection[str] = ()) -> None:
        """Restore :meth:`get_state`'s result (rebuilding the scene if it differs).

        Every entry is checked before the episode is touched (:func:`check_env_state`: keys,
        dtypes, shapes, no NaN, ranges, the random generators' states); a bad state raises
        :class:`usarteam.envs.StateFileError` (a ``ValueError``) naming the entry, and the env
        is left as it was.

        Args:
            state: A :meth:`get_state` result.
            extra: Top-level keys the calling env checks itself (e.g. ``agents``).
        """
        if not isinstance(state, dict):
            raise StateFileError(f"state is a {type(state).__name__}, expected a mapping")
        version = state.get("version")
        if version != STATE_VERSION or isinstance(version, bool):
            raise StateFileError(
                f"env state version {version!r} is not supported (expected {STATE_VERSION})"
            )
        scenario, layout, n = state.get("scenario"), state.get("scene_seed"), state.get("n_robots")
        if not isinstance(scenario, str):
            raise StateFileError(f"state: scenario is {scenario!r}, expected a scene name or file")
        if layout is not None and (
            isinstance(layout, bool) or not isinstance(layout, int) or layout < 0
        ):
            raise StateFileError(f"state: scene_seed is {layout!r}, expected null or a seed")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise StateFileError(f"state: n_robots is {n!r}, expected a positive integer")
        try:
            scene = self._scene_for(scenario, layout)
            n = _check_n_robots(n, scene)
            sim = self._sim_for(scenario, layout, n, scene=scene)
        except (ValueError, OSError) as exc:  # a bad scenario, too many robots: untouched
            raise StateFileError(f"state: {exc}") from None
        template = {
            "version": STATE_VERSION,
            "scenario": scenario,
            "scene_seed": layout,
            "n_robots": n,
            "steps": 0,
            "np_random": _plain_copy(self.np_random.bit_generator.state),
            "sim": sim.get_state(),
        }
        body = {k: v for k, v in state.items() if k not in extra}
        check_env_state(body, template, scene.shape, n, self.settings.crop_size)
        old = (self.scenario, self.scene_seed, self.n_robots, self._sim, self.steps)
        snapshot = template["sim"]
        try:
            self._sim = sim
            self.scenario, self.scene_seed, self.n_robots = scenario, layout, n
            sim.set_state(state["sim"])
            self.steps = int(state["steps"])
            rng = np.random.Generator(np.random.PCG64())
            rng.bit_generator.state = _plain_copy(state["np_random"])
            self.np_random = rng
        except Exception as exc:  # checked above: a failure here is a gap in the checks
            self.scenario, self.scene_seed, self.n_robots, self._sim, self.steps = old
            sim.set_state(snapshot)
            raise StateFileError(
                f"state cannot be restored (the env is unchanged): {type(exc).__name__}: {exc}"
            ) from exc


_FREE_LENGTH = ("sim/world/events_heap", "sim/world/tags", "sim/world/events", "sim/map/tags")
_ALLOW_INF = ("sim/cmd/cost", "sim/cmd/cost_to", "sim/cmd/start_s")
_N_PRIMITIVES = 6


def _in_range(state: dict[str, Any], path: str, lo: float, hi: float, column: int | None = None):
    value: Any = state
    for part in path.split("/"):
        value = value[part]
    arr = np.asarray(value)
    if column is not None:
        arr = arr[:, column] if arr.ndim == 2 else arr
    if arr.size == 0:
        return
    bad = (arr < lo) | (arr >= hi)
    if np.any(bad):
        what = f"{path}[:, {column}]" if column is not None else path
        shown = arr[bad].flat[0]
        raise StateFileError(f"state: {what} holds {shown}, outside [{lo:g}, {hi:g})")


def _check_rng(state: dict[str, Any], path: str) -> None:
    value: Any = state
    for part in path.split("/"):
        value = value[part]
    if not isinstance(value, dict) or value.get("bit_generator") != "PCG64":
        raise StateFileError(f"state: {path} is not a PCG64 generator state")
    try:
        np.random.Generator(np.random.PCG64()).bit_generator.state = _plain_copy(value)
    except (ValueError, TypeError, OverflowError, KeyError) as exc:
        raise StateFileError(f"state: {path} is not a valid generator state ({exc})") from None


def check_env_state(
    state: dict[str, Any],
    template: dict[str, Any],
    shape: tuple[int, int],
    n_robots: int,
    crop_size: int,
) -> None:
    """Check an env state against the env's own (``template``) and the scene's ranges.

    Structure, dtypes and shapes as :func:`usarteam.envs.state_io.check_like`; then poses on
    the grid, headings 0..7, primitives 0..5 (or -1: none), robots 0..n-1, counters and times
    non-negative, map classes and votes in range, the observations inside the observation
    space, the generators' states valid.

    Raises:
        StateFileError: The first problem, naming the entry.
    """
    from usarteam.envs.core import observation_space

    check_like(
        state,
        template,
        free_length=_FREE_LENGTH,
        allow_inf=_ALLOW_INF,
    )
    h, w = shape
    n = n_robots
    big = float(2**62)
    for path, lo, hi in (
        ("steps", 0, big),
        ("sim/world/n_robots", n, n + 1),
        ("sim/world/rows", 0, h),
        ("sim/world/cols", 0, w),
        ("sim/world/headings", 0, 8),
        ("sim/world/current", -1, _N_PRIMITIVES),
        ("sim/world/until", 0, big),
        ("sim/world/collisions", 0, big),
        ("sim/world/robot_collisions", 0, big),
        ("sim/world/env_collisions", 0, big),
        ("sim/world/tick", 0, big),
        ("sim/world/n_steps", 0, big),
        ("sim/map/robot_cls", 0, 5),
        ("sim/map/merged", 0, 5),
        ("sim/map/votes", 0, 2**31 - 1),
        ("sim/map/candidate_conf", 0.0, 1.0 + 1e-9),
        ("sim/map/n_updates", 0, big),
        ("sim/cmd/direction", -1, 9),
        ("sim/cmd/heading", 0, 8),
        ("sim/cmd/row", -1, h + 1),
        ("sim/cmd/col", -1, w + 1),
        ("sim/n_done", 0, big),
    ):
        _in_range(state, path, lo, hi)
    if "noise_seed" in state["sim"]["world"]:
        _in_range(state, "sim/world/noise_seed", 0, float(2**63))
    for col, (lo, hi) in enumerate(((0, h), (0, w))):
        _in_range(state, "sim/world/target", lo, hi, col)
    for col, (lo, hi) in enumerate(((0, big), (0, n))):
        _in_range(state, "sim/world/events_heap", lo, hi, col)
    for col, (lo, hi) in enumerate(((0, n), (0, h), (0, w), (0, big))):
        _in_range(state, "sim/world/tags", lo, hi, col)
    for col, (lo, hi) in enumerate(
        ((0, big), (0, n), (0, _N_PRIMITIVES), (0, 2), (0, h), (0, w), (0, 8))
    ):
        _in_range(state, "sim/world/events", lo, hi, col)
    for col, (lo, hi) in enumerate(((0, h), (0, w), (0, n))):
        _in_range(state, "sim/map/tags", lo, hi, col)
    if "ins_err" in state["sim"]["world"]:
        _in_range(state, "sim/world/ins_err", -big, big)
    space = observation_space(crop_size)
    obs = state["sim"]["obs"]
    for r in range(n):
        one = {k: obs[k][r] for k in obs}
        if not space.contains(one):
            bad = next(k for k in obs if not space[k].contains(obs[k][r]))
            raise StateFileError(f"state: sim/obs/{bad}[{r}] is outside the observation space")
    _check_rng(state, "np_random")
    _check_rng(state, "sim/world/rng_state")


_SCENE_CACHE: OrderedDict[tuple[str, int], Scene] = OrderedDict()
_SCENE_CACHE_SIZE = 64


def _shared_scene(scenario: str, layout: int | None) -> Scene:
    """A built-in layout, generated once per process (envs only read scenes); scenario files
    are loaded anew."""
    if layout is None or scenario not in BUILTIN_SPECS:
        return resolve_scene(scenario, layout)
    key = (scenario, layout)
    scene = _SCENE_CACHE.get(key)
    if scene is None:
        scene = resolve_scene(scenario, layout)
        _SCENE_CACHE[key] = scene
        while len(_SCENE_CACHE) > _SCENE_CACHE_SIZE:
            _SCENE_CACHE.popitem(last=False)
    else:
        _SCENE_CACHE.move_to_end(key)
    return scene


def _layout_of(scenario: str, scene_seed: int | str | None) -> int | None:
    """The layout seed ``scene_seed`` pins for ``scenario`` (``None``: not pinned, or a
    scenario file, which has one layout)."""
    spec = BUILTIN_SPECS.get(scenario)
    if spec is None:
        return None
    if scene_seed == BUILTIN_LAYOUT:
        return spec.default_seed
    return None if scene_seed is None else int(scene_seed)


def _plain_copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain_copy(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.copy()
    return value
