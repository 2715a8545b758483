"""The one error type a user sees for a bad scene."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario file or scene name is invalid.

    The message is one line naming the file, the field path and the offending value, e.g.
    ``scenarios/x.yaml: subscenes[2].row1: 400 is outside the scene (rows=60)``.
    """
