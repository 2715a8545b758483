"""``rescue_team_v0``: the rescue team as a PettingZoo module (``parallel_env``, ``env``).

PettingZoo has no registry; like its bundled environments, this versioned module exposes the
constructors::

    from usarteam.envs import rescue_team_v0

    par = rescue_team_v0.parallel_env(scenario="default", n_robots=5)
    aec = rescue_team_v0.env(n_robots=5)  # the AEC version (pettingzoo.utils.parallel_to_aec)
"""

from __future__ import annotations

from typing import Any

from pettingzoo import AECEnv
from pettingzoo.utils import parallel_to_aec

from usarteam.envs.rescue_team import RescueTeamEnv

__all__ = ["RescueTeamEnv", "env", "parallel_env", "raw_env"]


def parallel_env(**kwargs: Any) -> RescueTeamEnv:
    """The team as a PettingZoo ``ParallelEnv``; ``kwargs`` go to :class:`RescueTeamEnv`."""
    return RescueTeamEnv(**kwargs)


def raw_env(**kwargs: Any) -> AECEnv:
    """The AEC version without extra wrappers (same as :func:`env`)."""
    return parallel_to_aec(RescueTeamEnv(**kwargs))


def env(**kwargs: Any) -> AECEnv:
    """The team as a PettingZoo ``AECEnv`` (agents take turns; the clock advances once all
    live agents have acted), via ``pettingzoo.utils.parallel_to_aec``."""
    return raw_env(**kwargs)
