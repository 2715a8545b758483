"""A general MAXQ-Q hierarchical reinforcement-learning engine (Dietterich 2000).

- :mod:`~usarteam.maxq.hierarchy`: declarative hierarchies (:class:`Primitive`,
  :class:`Subtask`, :class:`Call` for parameterised children), validated into a
  :class:`Hierarchy`.
- :mod:`~usarteam.maxq.agent`: :class:`MaxQAgent`, MAXQ-Q learning on an explicit resumable
  stack (``act`` / ``observe`` / ``suspend`` / ``resume`` / ``observe_external``).
- :mod:`~usarteam.maxq.team`: the cooperative extension (others' choices in the state, shared
  rewards r/k, sub-team Q as the sum of members' Q).
- :mod:`~usarteam.maxq.checkpoint`: tables saved as versioned, checksummed JSON.
- :mod:`~usarteam.maxq.flat`: a flat Q-learning baseline.
- :mod:`~usarteam.maxq.examples.taxi`: Dietterich's Taxi hierarchy and exact evaluation.

See ``docs/maxq.md``. The package depends on no other part of the project.
"""

from usarteam.maxq.agent import AgentConfig, MaxQAgent
from usarteam.maxq.checkpoint import Checkpoint, load_checkpoint, load_tables, save_tables
from usarteam.maxq.errors import (
    CheckpointError,
    ConfigError,
    HierarchyError,
    MaxQError,
    StackError,
)
from usarteam.maxq.flat import FlatQConfig, FlatQLearner
from usarteam.maxq.hierarchy import (
    Call,
    Hierarchy,
    Node,
    Param,
    Primitive,
    StateKey,
    Subtask,
    constant_key,
    identity_key,
)
from usarteam.maxq.schedules import (
    Boltzmann,
    Constant,
    EpsilonGreedy,
    Exploration,
    ExponentialDecay,
    Greedy,
    LinearDecay,
    Schedule,
    UniformStream,
)
from usarteam.maxq.tables import MaxQTables
from usarteam.maxq.team import Team

__all__ = [
    "AgentConfig",
    "Boltzmann",
    "Call",
    "Checkpoint",
    "CheckpointError",
    "ConfigError",
    "Constant",
    "EpsilonGreedy",
    "Exploration",
    "ExponentialDecay",
    "FlatQConfig",
    "FlatQLearner",
    "Greedy",
    "Hierarchy",
    "HierarchyError",
    "LinearDecay",
    "MaxQAgent",
    "MaxQError",
    "MaxQTables",
    "Node",
    "Param",
    "Primitive",
    "Schedule",
    "StackError",
    "StateKey",
    "Subtask",
    "Team",
    "UniformStream",
    "constant_key",
    "identity_key",
    "load_checkpoint",
    "load_tables",
    "save_tables",
]
