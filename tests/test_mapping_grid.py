"""Frontiers and distance maps on small hand-made grids."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from usarteam.mapping import (
    distance_map,
    frontier_clusters,
    frontiers,
    next_step_towards,
    next_steps_towards,
)
from usarteam.scene.cells import CellClass

U, O, C, N = 0, 1, 2, 3  # noqa: E741 (grid letters)


def _grid(rows: list[str]) -> np.ndarray:
    """'.' open, 'c' climbable, '#' non-climbable, '?' unknown."""
    code = {".": O, "c": C, "#": N, "?": U}
    return np.array([[code[ch] for ch in row] for row in rows], dtype=np.uint8)


def test_frontiers_are_traversable_cells_next_to_unknown() -> None:
    g = _grid(
        [
            "....?",
            ".#..?",
            "c...?",
            "#???#",
        ]
    )
    f = frontiers(g)
    expect = np.array(
        [
            [0, 0, 0, 1, 0],
            [0, 0, 0, 1, 0],
            [1, 1, 1, 1, 0],  # (2, 0) climbable touches (3, 1) diagonally
            [0, 0, 0, 0, 0],
        ],
        dtype=bool,
    )
    np.testing.assert_array_equal(f, expect)
    # Non-traversable cells next to unknown are never frontiers; the grid edge is not unknown.
    assert not frontiers(_grid(["#?", "##"])).any()
    assert not frontiers(_grid(["..", ".."])).any()


def test_frontier_clusters_label_8_connected_groups() -> None:
    f = np.zeros((5, 6), dtype=bool)
    f[0, 0] = f[1, 1] = True  # diagonal neighbours: one cluster
    f[4, 3:6] = True
    labels, sizes, cent = frontier_clusters(f)
    assert sorted(sizes.tolist()) == [2, 3]
    assert labels[0, 0] == labels[1, 1] != labels[4, 4]
    i = labels[4, 4] - 1
    np.testing.assert_allclose(cent[i], [4.0, 4.0])
    labels2, sizes2, _ = frontier_clusters(f, min_size=3)
    assert sizes2.tolist() == [3] and labels2[0, 0] == 0


def test_distance_map_open_grid_and_multi_source() -> None:
    passable = np.ones((5, 5), dtype=bool)
    d = distance_map(np.array([[0, 0]]), passable)
    assert d[0, 0] == 0
    assert d[0, 4] == pytest.approx(4.0)
    assert d[4, 4] == pytest.approx(4 * np.sqrt(2))
    two = distance_map(np.array([[0, 0], [4, 4]]), passable)
    np.testing.assert_allclose(two, np.minimum(d, d[::-1, ::-1]))
    mask = np.zeros((5, 5), dtype=bool)
    mask[0, 0] = mask[4, 4] = True
    np.testing.assert_allclose(distance_map(mask, passable), two)


def test_distance_map_walls_and_no_corner_cutting() -> None:
    g = _grid(
        [
            "..#..",
            "..#..",
            "..#..",
            ".....",
        ]
    )
    passable = (g == O) | (g == C)
    d = distance_map(np.array([[0, 0]]), passable)
    assert np.isinf(d[0, 2])  # the wall itself
    # Around the wall's end at (3, 2): (0,0) -> (3,2) is 1 + 2*sqrt2 (3 rows, 2 cols).
    assert d[3, 2] == pytest.approx(1 + 2 * np.sqrt(2))
    # Two diagonal obstacles: moving between them is corner cutting.
    g2 = _grid([".#", "#."])
    p2 = g2 == O
    assert np.isinf(distance_map(np.array([[0, 0]]), p2)[1, 1])
    # One obstacle at the corner: the world allows the diagonal, strict mode does not.
    p3 = _grid([".#", ".."]) == O
    assert distance_map(np.array([[0, 0]]), p3)[1, 1] == pytest.approx(np.sqrt(2))
    assert distance_map(np.array([[0, 0]]), p3, strict_corners=True)[1, 1] == pytest.approx(2.0)


def test_distance_map_climbable_costs_more_and_unreachable_is_inf() -> None:
    g = _grid(
        [
            ".c.",
            ".#.",
            "...",
        ]
    )
    passable = (g == O) | (g == C)
    cost = np.where(g == C, 3.0, 1.0)
    d = distance_map(np.array([[0, 0]]), passable, cost)
    # Through the climbable cell: 2 * (1 + 3) / 2 = 4; around it: 2 + 2 sqrt2 ~ 4.83.
    assert d[0, 2] == pytest.approx(4.0)
    d_cheap = distance_map(np.array([[0, 0]]), passable)
    assert d_cheap[0, 2] == pytest.approx(2.0)
    island = np.zeros((3, 3), dtype=bool)
    island[0, 0] = island[2, 2] = True
    d2 = distance_map(np.array([[0, 0]]), island)
    assert np.isinf(d2[2, 2]) and d2[0, 0] == 0
    assert np.isinf(distance_map(np.zeros((3, 3), bool), passable)).all()


def test_next_step_descends_to_source() -> None:
    g = _grid(
        [
            ".....",
            ".###.",
            ".....",
        ]
    )
    passable = g == O
    d = distance_map(np.array([[0, 4]]), passable)
    path = [(2, 0)]
    while (step := next_step_towards(d, *path[-1], passable)) is not None:
        path.append(step)
        assert len(path) < 20
    assert path[-1] == (0, 4)
    # Every step is to an 8-neighbour on passable ground, and the cost strictly falls.
    for (r0, c0), (r1, c1) in itertools.pairwise(path):
        assert max(abs(r1 - r0), abs(c1 - c0)) == 1 and passable[r1, c1]
        assert d[r1, c1] < d[r0, c0]
    rows, cols = next_steps_towards(d, np.array([2, 0, 1]), np.array([0, 4, 0]), passable)
    assert (rows[1], cols[1]) == (0, 4)  # the source stays put
    assert d[rows[0], cols[0]] < d[2, 0] and d[rows[2], cols[2]] < d[1, 0]


def test_next_step_respects_corner_rule() -> None:
    passable = _grid([".#", "#."]) == O
    # A fake distance map that would lure the robot across the blocked corner.
    d = np.array([[1.0, np.inf], [np.inf, 0.0]])
    assert next_step_towards(d, 0, 0, passable) is None


def test_distance_map_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="cost shape"):
        distance_map(np.array([[0, 0]]), np.ones((2, 2), bool), np.ones((3, 3)))
    with pytest.raises(ValueError, match="sources mask"):
        distance_map(np.ones((3, 3), bool), np.ones((2, 2), bool))
    assert CellClass.OPEN == O
