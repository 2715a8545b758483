"""Small integer enums shared by every layer: cell classes, rubble kinds, headings."""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class CellClass(IntEnum):
    """Class of one 0.5 m map cell. Stored in ``uint8`` grids indexed ``[row, col]``."""

    UNKNOWN = 0
    OPEN = 1
    CLIMBABLE = 2
    NON_CLIMBABLE = 3
    VICTIM = 4


class ObjectKind(IntEnum):
    """Kinds of rubble object a scene is built from."""

    CLIMBABLE_PILE = 0
    """Concrete pile with a gentle slope and low steps: slow to cross, but traversable."""
    NON_CLIMBABLE_PILE = 1
    """Steep concrete pile: an obstacle."""
    WALL = 2
    """Wall segment (structural walls between sub-scenes are walls too)."""
    FURNITURE = 3
    """Overturned furniture: flat top, vertical sides, an obstacle."""


class DistractorKind(IntEnum):
    """Skin-coloured objects that are not victims."""

    WOOD = 0
    CARDBOARD = 1


class Heading(IntEnum):
    """One of 8 headings, 45 deg apart, counter-clockwise with north (row - 1) up.

    ``Heading.E`` points along ``+col``; rotating left adds one, rotating right subtracts one.
    """

    E = 0
    NE = 1
    N = 2
    NW = 3
    W = 4
    SW = 5
    S = 6
    SE = 7


HEADING_DELTAS: np.ndarray = np.array(
    [(0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1)], dtype=np.int64
)
"""``HEADING_DELTAS[h] = (d_row, d_col)`` of one forward step on heading ``h``."""

HEADING_ANGLES_RAD: np.ndarray = np.arange(8) * (np.pi / 4.0)
"""Heading angle in the map frame (x = east = +col, y = north = -row)."""


def rotate_heading(heading: int, steps: int) -> int:
    """Return ``heading`` rotated by ``steps`` x 45 deg (positive = left / counter-clockwise)."""
    return (int(heading) + int(steps)) % 8
