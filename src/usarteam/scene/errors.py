"""The one error type a user sees for a bad scene."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario file or scene name is invalid.

    The message is one line naming the file, the field path and the offending value, e.g.
    ``scenarios/x.yaml: subscenes[2].row1: 400 is outside the scene (rows=60)``. Whitespace
    runs become one space and other control characters (from a file name, say) are escaped,
    so printing it never moves the cursor or changes the terminal's colours.
    """

    def __init__(self, message: str) -> None:
        text = " ".join(str(message).split())
        if not text.isprintable():
            text = repr(text)[1:-1]
        super().__init__(text)
