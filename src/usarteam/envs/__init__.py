"""Standard RL interfaces to the rescue world: Gymnasium (one robot) and PettingZoo (the team).

Importing this package registers the Gymnasium id ``usarteam/Rescue-v0``
(:class:`RescueEnv`); the team is the PettingZoo module :mod:`usarteam.envs.rescue_team_v0`
(``parallel_env`` / ``env``), re-exported here as :func:`parallel_env` and :func:`env`.
See ``docs/envs.md``.
"""

from __future__ import annotations

import gymnasium

from usarteam.envs.base import BUILTIN_LAYOUT
from usarteam.envs.render import NoDisplayError
from usarteam.envs.rescue import RescueEnv
from usarteam.envs.rescue_team import RescueTeamEnv
from usarteam.envs.rescue_team_v0 import env, parallel_env, raw_env
from usarteam.envs.rewards import (
    ExplorationReward,
    RewardFn,
    Transition,
    earns_bonus,
    exploration_reward,
    table_reward,
)
from usarteam.envs.state_io import StateFileError, load_state, save_state

__all__ = [
    "BUILTIN_LAYOUT",
    "GYM_ID",
    "ExplorationReward",
    "NoDisplayError",
    "RescueEnv",
    "RescueTeamEnv",
    "RewardFn",
    "StateFileError",
    "Transition",
    "earns_bonus",
    "env",
    "exploration_reward",
    "load_state",
    "parallel_env",
    "raw_env",
    "save_state",
    "table_reward",
]

GYM_ID = "usarteam/Rescue-v0"
"""Gymnasium id of :class:`RescueEnv`: ``gymnasium.make("usarteam/Rescue-v0")``."""

if GYM_ID not in gymnasium.registry:
    gymnasium.register(GYM_ID, entry_point="usarteam.envs.rescue:RescueEnv")
