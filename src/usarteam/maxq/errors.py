"""Error types of the MAXQ engine. All subclass :class:`ValueError`."""

from __future__ import annotations


class MaxQError(ValueError):
    """Base class of every error raised by :mod:`usarteam.maxq`."""


class HierarchyError(MaxQError):
    """A task hierarchy is malformed (raised when it is built); the message names the task."""


class StackError(MaxQError):
    """An agent's task stack was driven in a way its state does not allow.

    Examples: ``act()`` while suspended, ``observe()`` with no pending primitive, or a subtask
    that has no available child in the current state.
    """


class CheckpointError(MaxQError):
    """A checkpoint file cannot be loaded: truncated, corrupted, wrong version or hierarchy.

    The message names the file and what is wrong with it.
    """


class ConfigError(MaxQError):
    """A learner's configuration is malformed (raised when it is made), e.g. a number given
    where a schedule is expected."""
