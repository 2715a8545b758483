"""Reusable conformance checks for the usarteam envs (and any Gymnasium / PettingZoo env).

In the spirit of ``pettingzoo.test``: each check takes an env constructor (a callable
returning a fresh env), runs it, and raises :class:`ConformanceError` saying what differed.
They work on a Gymnasium ``Env`` and on a PettingZoo ``ParallelEnv`` alike; actions are drawn
from a generator seeded with ``seed`` (a random policy), so a check is itself deterministic.

- :func:`check_env_determinism`: the same seed and actions give the same episode, in two
  fresh envs and after a second reset of one env.
- :func:`check_no_shared_observations`: no returned observation shares memory with another
  (successive steps, other agents), and mutating one changes nothing the env returns later.
- :func:`check_spaces_cached`: ``observation_space(agent)`` / ``action_space(agent)`` return
  the same object on every call, across resets.
- :func:`check_state_roundtrip`: ``get_state()`` is plain data, and restoring it (in the same
  env and in a fresh one) reproduces the original trajectory.
- :func:`check_seed_variety`: different reset seeds start different episodes, the same seed
  the same one, and a reset without a seed starts yet another.
- :func:`check_action_masks`: every observation's ``action_mask`` is in its space and allows
  some action, a ``busy`` flag agrees with ``info["busy"]``, and a policy that samples from
  the masks runs (under ``strict=True`` it would raise on anything else).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from gymnasium.utils.env_checker import data_equivalence

__all__ = [
    "ConformanceError",
    "check_action_masks",
    "check_env_determinism",
    "check_no_shared_observations",
    "check_plain_data",
    "check_seed_variety",
    "check_spaces_cached",
    "check_state_roundtrip",
    "rollout",
]

EnvFn = Callable[[], Any]
"""Returns a fresh env (Gymnasium ``Env`` or PettingZoo ``ParallelEnv``)."""


class ConformanceError(AssertionError):
    """An env broke a conformance rule (the message says which and where)."""


def _is_parallel(env: Any) -> bool:
    return hasattr(env, "possible_agents")


def _sample(space: Any, rng: np.random.Generator) -> Any:
    n = getattr(space, "n", None)
    if n is not None and not hasattr(space, "nvec"):
        return int(space.start + rng.integers(n))
    space.seed(int(rng.integers(2**31)))
    return space.sample()


def rollout(env: Any, seed: int, steps: int, *, reset: bool = True) -> Iterator[tuple]:
    """Step ``env`` with random actions from a generator seeded by ``seed``.

    Yields ``("reset", obs, info)`` first (if ``reset``), then one ``("step", actions, obs,
    reward, terminated, truncated, info)`` per step, for at most ``steps`` steps or until the
    episode ends. Parallel envs get a dict of actions for their live agents.
    """
    rng = np.random.default_rng(seed)
    if reset:
        obs, info = env.reset(seed=seed)
        yield ("reset", obs, info)
    parallel = _is_parallel(env)
    for _ in range(steps):
        if parallel:
            if not env.agents:
                return
            actions = {a: _sample(env.action_space(a), rng) for a in env.agents}
        else:
            actions = _sample(env.action_space, rng)
        obs, rew, term, trunc, info = env.step(actions)
        yield ("step", actions, obs, rew, term, trunc, info)
        if not parallel and (term or trunc):
            return


def _strip(record: tuple, drop_info: tuple[str, ...]) -> tuple:
    """Drop info keys that hold objects without value equality (e.g. camera frames)."""

    def clean(info: Any) -> Any:
        if isinstance(info, dict):
            return {k: clean(v) for k, v in info.items() if k not in drop_info}
        return info

    return tuple(clean(x) if i == len(record) - 1 else x for i, x in enumerate(record))


def _compare(a: list[tuple], b: list[tuple], what: str, drop_info: tuple[str, ...]) -> None:
    if len(a) != len(b):
        raise ConformanceError(f"{what}: episodes of different lengths ({len(a)} vs {len(b)})")
    for i, (ra, rb) in enumerate(zip(a, b, strict=True)):
        ra, rb = _strip(ra, drop_info), _strip(rb, drop_info)
        if not data_equivalence(ra, rb, exact=True):
            fields = (
                ("kind", "obs", "info")
                if ra[0] == "reset"
                else ("kind", "actions", "obs", "reward", "terminated", "truncated", "info")
            )
            bad = [
                f
                for f, x, y in zip(fields, ra, rb, strict=True)
                if not data_equivalence(x, y, exact=True)
            ]
            raise ConformanceError(f"{what}: record {i} differs in {bad}")


def check_env_determinism(
    env_fn: EnvFn, seed: int = 0, steps: int = 100, *, drop_info: tuple[str, ...] = ("camera",)
) -> None:
    """Same seed, same actions -> the same observations, rewards, ends and infos.

    Compares two fresh envs, and a second seeded reset of the first env with its first run.

    Args:
        env_fn: Returns a fresh env.
        seed: Reset seed (also seeds the random actions).
        steps: Steps per run.
        drop_info: Info keys not compared (objects without value equality).

    Raises:
        ConformanceError: Where the runs differ.
    """
    env_a, env_b = env_fn(), env_fn()
    try:
        run_a = list(rollout(env_a, seed, steps))
        run_b = list(rollout(env_b, seed, steps))
        _compare(run_a, run_b, "two fresh envs, same seed", drop_info)
        run_c = list(rollout(env_a, seed, steps))
        _compare(run_a, run_c, "one env reset twice with the same seed", drop_info)
    finally:
        env_a.close()
        env_b.close()


def _arrays(obj: Any) -> Iterator[np.ndarray]:
    if isinstance(obj, np.ndarray):
        yield obj
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _arrays(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _arrays(v)


def _observations(record: tuple, parallel: bool) -> list[Any]:
    obs = record[1] if record[0] == "reset" else record[2]
    return list(obs.values()) if parallel else [obs]


def check_no_shared_observations(env_fn: EnvFn, seed: int = 0, steps: int = 50) -> None:
    """No observation returned shares memory with another one, and none is reused.

    Within a step, the agents' observations are distinct objects; between successive steps,
    no array of the new observations shares memory with an array of the previous ones. Then
    every returned array is overwritten with garbage, and a second run with the same seed
    must still return exactly the first run's observations (the env kept nothing it handed
    out).

    Raises:
        ConformanceError: On shared memory or an observation changed by mutating another.
    """
    env = env_fn()
    parallel = _is_parallel(env)
    try:
        previous: list[np.ndarray] = []
        first: list[Any] = []
        for record in rollout(env, seed, steps):
            current = [a for o in _observations(record, parallel) for a in _arrays(o)]
            for i, x in enumerate(current):
                for y in current[i + 1 :] + previous:
                    if np.shares_memory(x, y):
                        raise ConformanceError(
                            f"an observation array of shape {x.shape} shares memory with "
                            "another observation (same step or the step before)"
                        )
            first.append([_deep_copy(o) for o in _observations(record, parallel)])
            for x in current:
                if x.flags.writeable:
                    _garble(x)
            previous = current
        second = [list(_observations(r, parallel)) for r in rollout(env, seed, steps)]
        if not data_equivalence(first, second, exact=True):
            raise ConformanceError(
                "mutating returned observations changed what a second seeded run returned"
            )
    finally:
        env.close()


def _garble(x: np.ndarray) -> None:
    """Overwrite every element of ``x`` with a different value."""
    if x.dtype == bool:
        np.logical_not(x, out=x)
    else:
        np.copyto(x, (x + 1).astype(x.dtype), casting="unsafe")


def _deep_copy(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.copy()
    if isinstance(obj, dict):
        return {k: _deep_copy(v) for k, v in obj.items()}
    return obj


def check_spaces_cached(env_fn: EnvFn, seed: int = 0) -> None:
    """``observation_space`` / ``action_space`` return the same object on every call.

    For a parallel env, per agent and across a reset; for a Gymnasium env, the attributes
    stay the same objects across a reset.

    Raises:
        ConformanceError: A space was rebuilt.
    """
    env = env_fn()
    try:
        if _is_parallel(env):
            env.reset(seed=seed)
            before = {a: (env.observation_space(a), env.action_space(a)) for a in env.agents}
            env.reset(seed=seed + 1)
            for agent, (obs_space, act_space) in before.items():
                if env.observation_space(agent) is not obs_space:
                    raise ConformanceError(f"observation_space({agent!r}) is a new object")
                if env.action_space(agent) is not act_space:
                    raise ConformanceError(f"action_space({agent!r}) is a new object")
        else:
            obs_space, act_space = env.observation_space, env.action_space
            env.reset(seed=seed)
            env.reset(seed=seed + 1)
            if env.observation_space is not obs_space or env.action_space is not act_space:
                raise ConformanceError("reset() replaced the observation or action space")
    finally:
        env.close()


_PLAIN_SCALARS = (str, int, float, bool, type(None), np.generic)


def check_plain_data(value: Any, where: str = "state") -> None:
    """Raise :class:`ConformanceError` unless ``value`` is dicts / lists / arrays / scalars."""
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, (str, int)):
                raise ConformanceError(f"{where} has a non-str/int key {k!r}")
            check_plain_data(v, f"{where}[{k!r}]")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            check_plain_data(v, f"{where}[{i}]")
    elif isinstance(value, np.ndarray):
        if value.dtype == object:
            raise ConformanceError(f"{where} is an object array")
    elif not isinstance(value, _PLAIN_SCALARS):
        raise ConformanceError(f"{where} is a {type(value).__name__}, not plain data")


def check_state_roundtrip(
    env_fn: EnvFn,
    seed: int = 0,
    steps_before: int = 30,
    steps_after: int = 60,
    *,
    drop_info: tuple[str, ...] = ("camera",),
) -> None:
    """``get_state()`` then ``set_state()`` reproduces the trajectory, in place and elsewhere.

    Runs ``steps_before`` random steps, saves the state, runs ``steps_after`` more; then
    restores the state into the same env and into a fresh one and replays the same actions:
    all three continuations must match exactly.

    Raises:
        ConformanceError: The state is not plain data, or a continuation differs.
    """
    env = env_fn()
    other = env_fn()
    try:
        records = list(rollout(env, seed, steps_before))
        last = records[-1]
        ended = (
            (not env.agents)
            if _is_parallel(env)
            else bool(last[0] == "step" and (last[4] or last[5]))
        )
        if ended:
            raise ConformanceError(
                f"the episode ended within steps_before={steps_before}; pick fewer steps"
            )
        state = env.get_state()
        check_plain_data(state)
        original = list(rollout(env, seed + 1, steps_after, reset=False))
        actions = [r[1] for r in original]
        env.set_state(state)
        again = _replay(env, actions)
        _compare(original, again, "restored into the same env", drop_info)
        other.reset(seed=seed + 12345)
        other.set_state(state)
        elsewhere = _replay(other, actions)
        _compare(original, elsewhere, "restored into a fresh env", drop_info)
    finally:
        env.close()
        other.close()


def _replay(env: Any, actions: list[Any]) -> list[tuple]:
    out = []
    for a in actions:
        obs, rew, term, trunc, info = env.step(a)
        out.append(("step", a, obs, rew, term, trunc, info))
    return out


def _digest(obj: Any) -> str:
    import hashlib

    h = hashlib.sha256()

    def feed(o: Any) -> None:
        if isinstance(o, dict):
            for k in sorted(o, key=str):
                h.update(str(k).encode())
                feed(o[k])
        elif isinstance(o, (list, tuple)):
            for v in o:
                feed(v)
        elif isinstance(o, np.ndarray):
            h.update(str(o.dtype).encode() + str(o.shape).encode() + o.tobytes())
        else:
            h.update(repr(o).encode())

    feed(obj)
    return h.hexdigest()


def check_seed_variety(
    env_fn: EnvFn, seeds: tuple[int, ...] = (0, 1, 2), *, steps: int = 5, min_distinct: int = 3
) -> None:
    """Reset seeds make different episodes (the Gymnasium / PettingZoo seeding contract).

    Each seed's reset and first ``steps`` steps under one fixed action sequence (the same
    for every seed, so only the env's seeding can tell the runs apart) must give at least
    ``min_distinct`` distinct runs; a second run of a seed must repeat it, and a reset
    without a seed after a seeded one must start a run unlike that seed's.

    Raises:
        ConformanceError: Too few distinct episodes, or a seed that does not repeat.
    """
    env = env_fn()
    try:

        def run(seed: int) -> str:
            first = env.reset(seed=seed)
            return _digest([first, *rollout(env, 12345, steps, reset=False)])

        runs = {s: run(s) for s in seeds}
        if len(set(runs.values())) < min_distinct:
            raise ConformanceError(
                f"reset seeds {list(seeds)} gave {len(set(runs.values()))} distinct episodes, "
                f"expected at least {min_distinct}: the seed changes too little"
            )
        again = run(seeds[0])
        if again != runs[seeds[0]]:
            raise ConformanceError(f"reset(seed={seeds[0]}) did not repeat its episode")
        env.reset(seed=seeds[0])
        first = env.reset()
        if _digest(first) == _digest(env.reset(seed=seeds[0])):
            raise ConformanceError(
                "reset() without a seed repeated the previous seed's episode: it must continue "
                "the generator"
            )
    finally:
        env.close()


def check_action_masks(env_fn: EnvFn, seed: int = 0, steps: int = 50) -> None:
    """``action_mask`` (and ``busy``) observations are consistent and usable.

    Runs a policy that samples each agent's action from its mask. Every observation that
    holds an ``action_mask`` must have it inside its space with at least one allowed action;
    where the observation has ``busy`` and the info ``busy``, they agree.

    Raises:
        ConformanceError: A mask outside its space or allowing nothing, or busy flags that
            disagree.
    """
    env = env_fn()
    parallel = _is_parallel(env)
    rng = np.random.default_rng(seed)

    def check(agent: str, obs: Any, info: Any, space: Any) -> None:
        if not isinstance(obs, dict) or "action_mask" not in obs:
            raise ConformanceError(f"{agent}: the observation has no action_mask")
        mask = obs["action_mask"]
        if not space["action_mask"].contains(mask):
            raise ConformanceError(f"{agent}: action_mask {mask!r} is outside its space")
        if not np.any(mask):
            raise ConformanceError(f"{agent}: action_mask allows no action")
        has_busy = "busy" in obs and isinstance(info, dict) and "busy" in info
        if has_busy and bool(obs["busy"]) != bool(info["busy"]):
            raise ConformanceError(
                f"{agent}: observation busy={obs['busy']} but info busy={info['busy']}"
            )

    def pick(obs: Any) -> int:
        return int(rng.choice(np.flatnonzero(obs["action_mask"])))

    try:
        obs, info = env.reset(seed=seed)
        for _ in range(steps):
            if parallel:
                if not env.agents:
                    break
                for a in env.agents:
                    check(a, obs[a], info.get(a), env.observation_space(a))
                obs, _, _, _, info = env.step({a: pick(obs[a]) for a in env.agents})
            else:
                check("the agent", obs, info, env.observation_space)
                obs, _, term, trunc, info = env.step(pick(obs))
                if term or trunc:
                    obs, info = env.reset()
    finally:
        env.close()
