"""Settings of the semi-autonomous controller."""

from __future__ import annotations

from dataclasses import dataclass, field

from usarteam.control.features import FeatureConfig
from usarteam.control.hierarchy import HierarchyConfig
from usarteam.control.rewards import RewardTable

__all__ = ["SemiConfig"]


@dataclass(frozen=True)
class SemiConfig:
    """Settings of the semi-autonomous controller."""

    hierarchy: HierarchyConfig = field(default_factory=HierarchyConfig)
    """Shape of the hierarchy (must match the model's)."""
    features: FeatureConfig = field(default_factory=FeatureConfig)
    """Feature extraction."""
    rewards: RewardTable | None = None
    """The reward table; ``None``: the hierarchy configuration's (``HierarchyConfig.rewards``,
    the one its model was trained with)."""
    learning_rate: float = 0.2
    """alpha of the online MAXQ-Q updates (with ``sample_average``, its upper bound)."""
    sample_average: bool = True
    """Online updates are sample averages (step ``min(alpha, 1 / n)`` over an entry's ``n``
    updates, training's included; see ``AgentConfig.sample_average``): missions fine-tune the
    shipped tables without one unlucky outcome (a bump where the map showed free floor)
    flipping a well-known greedy choice, which no greedy robot would then try again for the
    rest of the mission. Training runs with ``False`` (a constant alpha)."""
    gamma_per_s: float = 0.98
    """Discount per simulated second (rewards sooner are worth more: exploration time)."""
    epsilon: float = 0.0
    """Exploration probability of every choice (0: greedy, as in missions)."""
    learn_online: bool = True
    """Keep learning during missions (and from the operator's primitives)."""
    shared_tables: bool = True
    """One table set for the whole team (each robot still has its own stack and A_o); else
    every robot starts from a copy of the model and learns on its own."""
    joint_exit: bool = True
    """The sub-team decides ESS versus NUR by the sum of its members' Q values (eq. 12)."""
    help_timeout_s: float = 10.0
    """A request nobody serves within this time is withdrawn and the robot carries on."""
    defer_uncertain_s: float = 300.0
    """How long an unserved uncertain candidate's request stays in the queue after its robot
    carried on (the operator works through it when free); then the confidence decides. ``0``,
    or nobody at the console (``operator_present`` false): decide at once."""
    avoid_s: float = 60.0
    """How long a robot leaves a target it gave up on (and the cells around it) alone."""
    revisit_given_up: int = 1
    """The ``revisit_given_up`` end rule: when no robot can reach a live frontier any more
    but some robot can reach a frontier the whole team gave up on (a help request about it
    timed out unserved), those frontiers are opened again instead of ending the mission, at
    most this many times per mission. ``0``: the mission ends with them unexplored."""
    join_gain_fraction: float = 0.5
    """With the ``join_gain`` shield on: of the sub-scenes Root may be offered, only those
    where the robot saves at least this fraction of the best saving of the search (see
    :meth:`SemiAutonomousController.join_gains`), nearest first."""
    stall_primitives: int = 10
    """Primitives without progress along the path after which NG gives its target up."""
    collisions_for_stuck: int = 3
    """Collisions within ``collision_window`` primitives that make a robot ask for help."""
    collision_window: int = 8
    """Window of the collision rule, in primitives."""
    failures_for_stuck: int = 2
    """Consecutive failed targets that make a robot ask for help."""
    camera: bool = True
    """Look for victims with the camera (rendered only when it can show something new)."""
    camera_looks: int = 2
    """Close looks (frames) after which a cell counts as seen (see ``CameraCoverage``); with
    ``look_sides``, looks from that many different sides of the cell."""
    camera_attempts: int = 4
    """Cone looks after which a cell counts as covered even if too few pixels saw it (see
    ``CameraCoverage``); with ``look_sides``, tries from that many different sides (at
    most 4)."""
    look_sides: bool = True
    """The ``look_sides`` rule (``CameraCoverage(by_side=True)``): looks and tries of the
    camera coverage count per side of a cell, so that a body whose skin shows on one side
    only, or that rubble hides from one side, is looked at again from another side."""
    tag_range_cells: float = 8.0
    """Farthest candidate (in cells) a robot tags from where it stands."""
    high_confidence: float | None = None
    """Confidence from which a candidate is tagged without asking; ``None``: the detector's."""
    low_confidence: float | None = None
    """Confidence below which a candidate is ignored; ``None``: the detector's."""

    def __post_init__(self) -> None:
        for name in ("camera_looks", "camera_attempts"):
            value = getattr(self, name)
            if value < 1:
                raise ValueError(f"SemiConfig.{name} must be >= 1, actual value: {value!r}")
        revisits = self.revisit_given_up
        if revisits < 0:
            raise ValueError(
                f"SemiConfig.revisit_given_up must be >= 0, actual value: {revisits!r}"
            )
        frac = self.join_gain_fraction
        if not 0.0 <= frac <= 1.0:
            raise ValueError(
                f"SemiConfig.join_gain_fraction must be in [0, 1], actual value: {frac!r}"
            )
