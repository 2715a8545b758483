"""Reusable conformance checks for RL envs (see :mod:`usarteam.testing.conformance`).

Example:
    >>> from usarteam.envs import parallel_env
    >>> from usarteam.testing import check_env_determinism
    >>> check_env_determinism(lambda: parallel_env(n_robots=2), seed=0, steps=50)
"""

from usarteam.testing.conformance import (
    ConformanceError,
    check_action_masks,
    check_env_determinism,
    check_no_shared_observations,
    check_plain_data,
    check_seed_variety,
    check_spaces_cached,
    check_state_roundtrip,
    rollout,
)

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
