"""Many worlds of one scene family stepped in one process, as stacked arrays.

:class:`BatchedRescue` runs ``num_worlds`` teams of ``n_robots`` robots, each world exactly the
mission of one :class:`~usarteam.envs.rescue_team.RescueTeamEnv` (the same
:class:`~usarteam.envs.base.SimEnvCore` per world: layouts drawn from the reset seed, event-clock
rule, observations with ``action_mask`` and ``busy``, rewards), and hands the results out as
arrays with a leading ``[world, robot]`` batch: one ``step`` call advances every world by one
env step. The per-world work runs the pipeline's compiled kernels (``usarteam.world.jit``).

Two front ends, both with next-step autoreset (a world that ended is reset by the following
``step``, which ignores that world's actions and returns its first observation with reward 0,
as Gymnasium's ``AutoresetMode.NEXT_STEP``):

- :class:`RescueVectorEnv`: a ``gymnasium.vector.VectorEnv`` whose sub-environments are the
  agents (``num_envs = num_worlds * n_robots``, world-major: sub-env ``w * n_robots + r`` is
  robot ``r`` of world ``w``), the parameter-sharing convention of SuperSuit's Markov vector
  envs; observations are the per-agent ``Dict`` space batched, actions ``MultiDiscrete``.
- :class:`BatchedRescueTeam`: a batched PettingZoo-style parallel API (as VMAS's): the agents
  ``robot_0 .. robot_{n-1}``, ``step({agent: int [num_worlds]})`` returns per-agent dicts of
  ``[num_worlds, ...]`` arrays, plus :meth:`BatchedRescue.step_arrays` for ``[W, n]`` arrays.

Same seeds, same trajectories: ``reset(seed=s)`` seeds world ``w`` with ``s + w`` (a list
gives each world its seed), exactly as ``RescueTeamEnv.reset(seed=s + w)``; the autoresets
continue each world's own generator, as a single env's ``reset()`` without a seed does
(``tests/test_envs_batched.py`` checks both against single envs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from usarteam.envs.base import EnvSettings, SimEnvCore
from usarteam.envs.core import N_ACTIONS, observation_space
from usarteam.envs.rewards import RewardFn, exploration_reward
from usarteam.world import WorldConfig
from usarteam.world.types import Primitive

__all__ = ["BatchedRescue", "BatchedRescueTeam", "RescueVectorEnv"]

OBS_KEYS: tuple[str, ...] = (
    "neighbours",
    "robots_adjacent",
    "direction",
    "heading",
    "local_map",
    "victim_confidence",
    "action_mask",
    "busy",
)
"""Keys of an agent's observation (the single env's ``Dict`` space)."""
INFO_KEYS: tuple[str, ...] = ("primitive", "collided", "duration_s", "new_cells")
"""Per-agent info arrays ``[W, n]`` (``busy`` is an observation key and an info key)."""
WORLD_INFO_KEYS: tuple[str, ...] = ("time_s", "coverage", "victims_found", "layout", "steps")
"""Per-world info arrays ``[W]``."""

_STANDBY = int(Primitive.STANDBY)


def _world_seeds(seed: int | Sequence[int] | None, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed list has {len(seeds)} entries for {n} worlds: give one per world")
    out: list[int | None] = []
    for s in seeds:
        if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer))):
            raise ValueError(f"seeds must be ints >= 0 or None, got {s!r}")
        out.append(None if s is None else int(s))
    return out


class BatchedRescue:
    """``num_worlds`` rescue teams stepped together; stacked ``[world, robot, ...]`` arrays.

    Args:
        num_worlds: Worlds in the batch (>= 1).
        scenario: Built-in scene name or scenario YAML path (the scene family).
        n_robots: Robots per world.
        scene_seed: ``None`` draws a fresh layout of the family per reset from each world's
            seed; an int pins one layout for all worlds (see ``RescueTeamEnv``).
        num_layouts: Bound the layout seeds to ``0 .. N-1`` (0: unlimited).
        max_cycles: Env steps after which a world's episode is truncated.
        max_time_s: Simulated seconds after which a world's episode is truncated.
        crop_size: Side of the ``local_map`` crop.
        victim_check_interval: Camera-based victim checks every ``k`` primitives (0: never).
        world_config: Kinematics and sensors.
        reward_fn: Scores each completed primitive.
        strict: Raise on an action outside an agent's ``action_mask``, as the single env: a
            busy agent's mask allows only STANDBY (without ``strict`` its action is ignored).
        mask_known_obstacles: The single env's masking rule (off by default).

    Not offered (they are per-robot camera frames and pictures, not batch arrays): the single
    env's ``camera_in_info`` and ``render``; use a single env to look at one world.

    Raises:
        ValueError: On bad arguments (and whatever the single env rejects).
    """

    def __init__(
        self,
        num_worlds: int,
        scenario: str | Path = "default",
        n_robots: int = 5,
        *,
        scene_seed: int | str | None = None,
        num_layouts: int = 0,
        max_cycles: int = 5000,
        max_time_s: float = math.inf,
        crop_size: int = 11,
        victim_check_interval: int = 0,
        world_config: WorldConfig | None = None,
        reward_fn: RewardFn = exploration_reward,
        strict: bool = False,
        mask_known_obstacles: bool = False,
    ) -> None:
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)):
            raise ValueError(f"num_worlds must be a positive int, got {num_worlds!r}")
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be a positive int, got {num_worlds}")
        self.settings = EnvSettings(
            scenario=scenario,
            scene_seed=scene_seed,
            num_layouts=num_layouts,
            strict=strict,
            mask_known_obstacles=mask_known_obstacles,
            n_robots=n_robots,
            crop_size=crop_size,
            max_steps=max_cycles,
            max_time_s=max_time_s,
            victim_check_interval=victim_check_interval,
            world_config=WorldConfig() if world_config is None else world_config,
            reward_fn=reward_fn,
        )
        self.num_worlds = int(num_worlds)
        self._cores = [SimEnvCore(self.settings) for _ in range(self.num_worlds)]
        self.n_robots = int(self._cores[0].n_robots)
        self.agent_space = observation_space(self.settings.crop_size)
        """The ``Dict`` observation space of one agent (the single env's)."""
        w, n = self.num_worlds, self.n_robots
        self._obs = {
            k: np.zeros((w, n, *self.agent_space[k].shape), dtype=self.agent_space[k].dtype)
            for k in OBS_KEYS
        }
        self._rewards = np.zeros((w, n), dtype=np.float64)
        self._terminated = np.zeros(w, dtype=bool)
        self._truncated = np.zeros(w, dtype=bool)
        self._info = {
            "busy": np.zeros((w, n), dtype=bool),
            "primitive": np.full((w, n), -1, dtype=np.int64),
            "collided": np.zeros((w, n), dtype=bool),
            "duration_s": np.zeros((w, n), dtype=np.float64),
            "new_cells": np.zeros((w, n), dtype=np.int64),
            "time_s": np.zeros(w, dtype=np.float64),
            "coverage": np.zeros(w, dtype=np.float64),
            "victims_found": np.zeros(w, dtype=np.int64),
            "layout": np.full(w, -1, dtype=np.int64),
            "steps": np.zeros(w, dtype=np.int64),
            "reset": np.zeros(w, dtype=bool),
        }
        self._needs_reset = np.ones(w, dtype=bool)
        self._started = False
        # Each world's sim writes its observations and per-agent outcome straight into its
        # rows of the batch (RescueSim.bind): no copy per step.
        self._bound: list[Any] = [None] * w
        self._views = [
            ({k: self._obs[k][i] for k in OBS_KEYS}, self._outcome_rows(i)) for i in range(w)
        ]

    def _outcome_rows(self, w: int) -> dict[str, np.ndarray]:
        info = self._info
        return {
            "reward": self._rewards[w],
            "busy": info["busy"][w],
            "primitive": info["primitive"][w],
            "collided": info["collided"][w],
            "duration_s": info["duration_s"][w],
            "new_cells": info["new_cells"][w],
        }

    # ------------------------------------------------------------------ internals

    def _bind(self, w: int) -> None:
        """Bind world ``w``'s current sim to its rows of the batch (a new layout brings a new
        sim; the one it replaces gets private copies back)."""
        sim = self._cores[w].sim
        old = self._bound[w]
        if old is sim:
            return
        if old is not None:
            old.bind(None, None)
        sim.bind(*self._views[w])
        self._bound[w] = sim

    def _world_info(self, w: int) -> None:
        core = self._cores[w]
        sim = core.sim
        info = self._info
        info["coverage"][w] = sim.coverage()
        info["victims_found"][w] = sim.victims_found
        info["layout"][w] = -1 if core.scene_seed is None else core.scene_seed
        info["steps"][w] = core.steps

    def _reset_world(self, w: int, seed: int | None, options: dict[str, Any] | None) -> None:
        core = self._cores[w]
        core.reset(seed, options)
        if core.n_robots != self.n_robots:
            raise ValueError(
                f"reset options changed the team size to {core.n_robots}; a batch keeps "
                f"{self.n_robots} robots per world"
            )
        self._bind(w)
        info = self._info
        info["busy"][w] = False
        info["primitive"][w] = -1
        info["collided"][w] = False
        info["duration_s"][w] = 0.0
        info["new_cells"][w] = 0
        info["time_s"][w] = 0.0
        info["reset"][w] = True
        self._world_info(w)
        self._rewards[w] = 0.0
        self._terminated[w] = False
        self._truncated[w] = False
        self._needs_reset[w] = False

    # ------------------------------------------------------------------ API

    @property
    def observations(self) -> dict[str, np.ndarray]:
        """The current observations, ``{key: [W, n, ...]}`` (the env's buffers: copy to keep)."""
        return self._obs

    @property
    def infos(self) -> dict[str, np.ndarray]:
        """The last step's infos: per agent ``[W, n]`` (``busy``, ``primitive``,
        ``collided``, ``duration_s``, ``new_cells``), per world ``[W]`` (``time_s``,
        ``coverage``, ``victims_found``, ``layout``, ``steps``, ``reset``: the world was reset
        by that call)."""
        return self._info

    def reset(
        self,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Reset every world: world ``w`` as ``RescueTeamEnv.reset(seed=seed + w, options)``.

        Args:
            seed: One int (world ``w`` gets ``seed + w``), one per world, or ``None``
                (continue each world's generator).
            options: The single env's reset options, for every world.

        Returns:
            ``(observations, infos)``: the env's buffers (see :attr:`observations`).
        """
        seeds = _world_seeds(seed, self.num_worlds)
        if options and "n_robots" in options and options["n_robots"] != self.n_robots:
            raise ValueError(
                f"reset option n_robots={options['n_robots']!r}: a batch keeps its "
                f"{self.n_robots} robots per world (build another BatchedRescue)"
            )
        for w, s in enumerate(seeds):
            self._reset_world(w, s, options)
        self._started = True
        return self._obs, self._info

    def step_arrays(
        self, actions: np.ndarray
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """One env step of every world (next-step autoreset of the worlds that ended).

        Args:
            actions: ``int [W, n]`` one primitive per agent; busy agents' actions are ignored
                (their ``action_mask`` allows only STANDBY), as in the single env.

        Returns:
            ``(observations, rewards [W, n], terminated [W], truncated [W], infos)``; the
            arrays are the env's buffers, overwritten by the next call.

        Raises:
            ValueError: Bad action shape or values, ``reset()`` not called, or (``strict``) an
                agent's action outside its ``action_mask``.
        """
        if not self._started:
            raise ValueError("step() before reset(): call reset(seed=...) first")
        acts = np.asarray(actions)
        shape = (self.num_worlds, self.n_robots)
        if acts.shape != shape or acts.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be an int array of shape {shape} (world, robot), got shape "
                f"{acts.shape} dtype {acts.dtype}"
            )
        if acts.size and (int(acts.min()) < 0 or int(acts.max()) >= N_ACTIONS):
            bad = np.argwhere((acts < 0) | (acts >= N_ACTIONS))[0]
            raise ValueError(
                f"action of world {bad[0]} robot {bad[1]} must be in 0..{N_ACTIONS - 1}, got "
                f"{int(acts[tuple(bad)])}"
            )
        if self.settings.strict:
            allowed = np.take_along_axis(self._obs["action_mask"], acts[..., None], axis=2)[..., 0]
            bad_mask = (allowed == 0) & ~self._needs_reset[:, None]
            if bad_mask.any():
                w, r = (int(v) for v in np.argwhere(bad_mask)[0])
                raise ValueError(
                    f"action {int(acts[w, r])} ({Primitive(int(acts[w, r])).name}) for robot "
                    f"{r} of world {w} is masked out (action_mask "
                    f"{self._obs['action_mask'][w, r].tolist()}; strict=True)"
                )
        acts = np.ascontiguousarray(acts, dtype=np.int64)
        info = self._info
        info["reset"][:] = False
        time_s, coverage, found = info["time_s"], info["coverage"], info["victims_found"]
        steps = info["steps"]
        max_steps, max_time_s = self.settings.max_steps, self.settings.max_time_s
        term_out, trunc_out = self._terminated, self._truncated
        needs = self._needs_reset.tolist()
        try:
            for w, (core, row) in enumerate(zip(self._cores, acts, strict=True)):
                if needs[w]:
                    self._reset_world(w, None, None)
                    needs[w] = False
                    continue
                sim = core.sim
                # The sim writes observations, rewards and per-agent infos into the batch rows.
                t_s = sim.step_team(row)
                n_steps = core.steps = core.steps + 1
                terminated = sim.mission_over
                # SimEnvCore.truncated's limits
                truncated = not terminated and (n_steps >= max_steps or t_s >= max_time_s)
                time_s[w] = t_s
                coverage[w] = sim.coverage()
                found[w] = sim.victims_found
                steps[w] = n_steps
                term_out[w] = terminated
                trunc_out[w] = truncated
                needs[w] = terminated or truncated
        finally:
            self._needs_reset[:] = needs  # (also when a world raised)
        return self._obs, self._rewards, self._terminated, self._truncated, self._info

    def close(self) -> None:
        """Nothing to release."""


class RescueVectorEnv(VectorEnv):
    """The batch as a ``gymnasium.vector.VectorEnv``: one sub-environment per agent.

    ``num_envs = num_worlds * n_robots`` (sub-env ``w * n_robots + r`` is robot ``r`` of world
    ``w``); ``single_observation_space`` is the agent's ``Dict`` space (with ``action_mask``
    and ``busy``), ``single_action_space`` ``Discrete(6)``. Rewards, terminations and
    truncations are ``[num_envs]`` (an episode ends for all agents of a world at once);
    ``infos`` holds the per-agent arrays flattened to ``[num_envs]`` and the per-world ones
    repeated per agent. Next-step autoreset (``metadata["autoreset_mode"]``). Takes
    :class:`BatchedRescue`'s arguments.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_worlds: int, scenario: str | Path = "default", **kwargs: Any) -> None:
        self.batch = BatchedRescue(num_worlds, scenario, **kwargs)
        b = self.batch
        self.num_envs = b.num_worlds * b.n_robots
        self.single_observation_space = b.agent_space
        self.single_action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def _flat(
        self, obs: dict[str, np.ndarray], infos: dict[str, np.ndarray]
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        n = self.num_envs
        flat_obs = {k: v.reshape(n, *v.shape[2:]).copy() for k, v in obs.items()}
        flat_info: dict[str, np.ndarray] = {}
        for k, v in infos.items():
            flat = v.reshape(n) if v.ndim == 2 else np.repeat(v, self.batch.n_robots)
            flat_info[k] = flat.copy()
            flat_info[f"_{k}"] = np.ones(n, dtype=bool)
        return flat_obs, flat_info

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Reset every world (``seed``: one int, world ``w`` gets ``seed + w``; or one per
        world)."""
        obs, infos = self.batch.reset(seed, options)
        return self._flat(obs, infos)

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step every world; ``actions`` ``int [num_envs]``."""
        b = self.batch
        acts = np.asarray(actions)
        if acts.shape != (self.num_envs,):
            raise ValueError(
                f"actions must have shape ({self.num_envs},) (one per agent), got {acts.shape}"
            )
        obs, rew, term, trunc, infos = b.step_arrays(acts.reshape(b.num_worlds, b.n_robots))
        flat_obs, flat_info = self._flat(obs, infos)
        n = b.n_robots
        return (
            flat_obs,
            rew.reshape(-1).copy(),
            np.repeat(term, n),
            np.repeat(trunc, n),
            flat_info,
        )

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release."""


class BatchedRescueTeam:
    """The batch as a batched PettingZoo-style parallel env (as VMAS's dict API).

    Agents ``robot_0 .. robot_{n-1}``; :meth:`observation_space` and :meth:`action_space` are
    one agent's (unbatched) spaces. ``reset`` returns ``({agent: {key: [W, ...]}}, infos)``;
    ``step({agent: int [W]})`` returns per-agent dicts of ``[W]``-batched observations,
    rewards, terminations, truncations and infos (per-agent arrays, and the per-world infos
    under ``"world"``). Next-step autoreset. Takes :class:`BatchedRescue`'s arguments.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "rescue_team_batched_v0",
        "is_parallelizable": True,
    }

    def __init__(self, num_worlds: int, scenario: str | Path = "default", **kwargs: Any) -> None:
        self.batch = BatchedRescue(num_worlds, scenario, **kwargs)
        self.num_worlds = self.batch.num_worlds
        self.possible_agents = [f"robot_{i}" for i in range(self.batch.n_robots)]
        self.agents = list(self.possible_agents)
        self._action_space = spaces.Discrete(N_ACTIONS)

    def observation_space(self, agent: str) -> spaces.Dict:
        """One agent's observation space (unbatched)."""
        self._index(agent)
        return self.batch.agent_space

    def action_space(self, agent: str) -> spaces.Discrete:
        """``Discrete(6)`` (unbatched)."""
        self._index(agent)
        return self._action_space

    def _index(self, agent: str) -> int:
        try:
            return self.possible_agents.index(agent)
        except ValueError:
            last = len(self.possible_agents) - 1
            msg = f"unknown agent {agent!r}; agents are robot_0 .. robot_{last}"
            raise ValueError(msg) from None

    def _split(self, obs: dict[str, np.ndarray], infos: dict[str, np.ndarray]) -> tuple:
        per_obs = {
            a: {k: v[:, i].copy() for k, v in obs.items()} for i, a in enumerate(self.agents)
        }
        world = {k: v.copy() for k, v in infos.items() if v.ndim == 1}
        per_info = {
            a: {k: v[:, i].copy() for k, v in infos.items() if v.ndim == 2}
            for i, a in enumerate(self.agents)
        }
        for a in self.agents:
            per_info[a]["world"] = world
        return per_obs, per_info

    def reset(
        self, seed: int | Sequence[int | None] | None = None, options: dict | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        """Reset every world (``seed + w`` per world, or one seed per world)."""
        obs, infos = self.batch.reset(seed, options)
        return self._split(obs, infos)

    def step(self, actions: dict[str, Any]) -> tuple:
        """Step every world; ``actions[agent]`` is ``int [W]`` (missing agents: STANDBY)."""
        b = self.batch
        acts = np.full((b.num_worlds, b.n_robots), _STANDBY, dtype=np.int64)
        for agent, a in actions.items():
            i = self._index(agent)
            col = np.asarray(a)
            if col.shape != (b.num_worlds,) or col.dtype.kind not in "iu":
                raise ValueError(
                    f"actions[{agent!r}] must be ints of shape ({b.num_worlds},) (one per "
                    f"world), got shape {col.shape} dtype {col.dtype}"
                )
            acts[:, i] = col
        obs, rew, term, trunc, infos = b.step_arrays(acts)
        per_obs, per_info = self._split(obs, infos)
        rewards = {a: rew[:, i].copy() for i, a in enumerate(self.agents)}
        terms = {a: term.copy() for a in self.agents}
        truncs = {a: trunc.copy() for a in self.agents}
        return per_obs, rewards, terms, truncs, per_info

    def close(self) -> None:
        """Nothing to release."""
