"""The camera coverage's ``look_sides`` rule: looks and tries count per side of a cell."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.control.features import CameraCoverage
from usarteam.control.semi import SemiConfig


def _hits_on(cov: CameraCoverage, row: int, col: int, cells: list[tuple[int, int]], px: int):
    """A window of pixel counts around ``(row, col)`` with ``px`` pixels on each cell."""
    rad = cov._win_rad
    side = 2 * rad + 1
    hits = np.zeros(side * side)
    for r, c in cells:
        hits[(r - row + rad) * side + (c - col + rad)] = px
    return hits


def _look(cov, interesting, row, col, heading, cells, px=1000):
    cov._mark(interesting, row, col, heading, _hits_on(cov, row, col, cells, px))


def test_looks_from_one_side_do_not_cover_a_cell_with_the_rule() -> None:
    shape = (20, 20)
    interesting = np.zeros(shape, dtype=bool)
    interesting[10, 10] = True
    plain = CameraCoverage(shape, 0.5, looks=2)
    sided = CameraCoverage(shape, 0.5, looks=2, by_side=True)
    for cov in (plain, sided):
        # Two frames from the east (heading 4 points west, at the cell).
        _look(cov, interesting, 10, 13, 4, [(10, 10)])
        _look(cov, interesting, 11, 13, 4, [(10, 10)])
    assert plain.covered[10, 10]
    assert not sided.covered[10, 10]
    assert sided.worth_rendering(interesting, 10, 13, 4)
    # A look from the north (heading 6 points south) is a second side.
    _look(sided, interesting, 7, 10, 6, [(10, 10)])
    assert sided.covered[10, 10]


def test_tries_count_per_side_with_the_rule() -> None:
    shape = (20, 20)
    interesting = np.zeros(shape, dtype=bool)
    interesting[10, 10] = True
    sided = CameraCoverage(shape, 0.5, attempts=2, looks=2, by_side=True)
    for row in (9, 10, 11):  # three hidden tries, all from the east
        _look(sided, interesting, row, 13, 4, [], px=0)
    assert not sided.covered[10, 10]
    _look(sided, interesting, 13, 10, 2, [], px=0)  # from the south (heading 2: north)
    assert sided.covered[10, 10]


def test_a_faint_blob_clears_the_sides_around_it() -> None:
    shape = (20, 20)
    interesting = np.zeros(shape, dtype=bool)
    interesting[10, 10] = True
    sided = CameraCoverage(shape, 0.5, looks=1, by_side=True)
    _look(sided, interesting, 10, 13, 4, [(10, 10)])
    assert sided.covered[10, 10]
    sided.revisit(10, 10)
    assert not sided.covered[10, 10]
    assert sided._look_sides[10, 10] == 0


@pytest.mark.parametrize("field", ["camera_looks", "camera_attempts"])
def test_semi_config_refuses_counts_below_one(field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SemiConfig(**{field: 0})
