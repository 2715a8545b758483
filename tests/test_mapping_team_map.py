"""TeamMap: per-robot grids, vote merging, visited, victims and sub-scene views."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.mapping import TeamMap, TeamMapConfig
from usarteam.perception import TerrainObservation
from usarteam.scene.cells import CellClass

O, C, N, U, V = (  # noqa: E741 (grid letters)
    CellClass.OPEN,
    CellClass.CLIMBABLE,
    CellClass.NON_CLIMBABLE,
    CellClass.UNKNOWN,
    CellClass.VICTIM,
)


def _obs(entries: list[tuple[int, int, int, int]]) -> TerrainObservation:
    """``(robot, row, col, cls)`` entries as an observation."""
    a = np.array(entries, dtype=np.int64).reshape(-1, 4)
    m = a.shape[0]
    f = np.zeros(m, np.float32)
    return TerrainObservation(
        robot=a[:, 0].astype(np.int32),
        row=a[:, 1].astype(np.int32),
        col=a[:, 2].astype(np.int32),
        cls=a[:, 3].astype(np.uint8),
        n_points=np.full(m, 6, np.int32),
        slope_deg=f,
        step_m=f,
        height_m=f,
    )


def test_unobserved_is_unknown_and_update_sets_robot_and_merged() -> None:
    tm = TeamMap((4, 5), 2)
    assert (tm.merged == U).all()
    tm.update(_obs([(0, 1, 1, O), (1, 2, 3, C), (1, 0, 0, N)]))
    assert tm.merged[1, 1] == O and tm.merged[2, 3] == C and tm.merged[0, 0] == N
    assert tm.robot_cls[0, 1, 1] == O and tm.robot_cls[1, 1, 1] == U
    assert tm.robot_cls[1, 2, 3] == C
    assert int(tm.known.sum()) == 3


def test_votes_outvote_noise_and_obstacles_weigh_more() -> None:
    tm = TeamMap((3, 3), 3, config=TeamMapConfig(vote_weights=(1, 1, 1)))
    # Nine OPEN observations and one noisy CLIMBABLE of the same cell.
    tm.update(_obs([(i % 3, 1, 1, O) for i in range(9)]))
    tm.update(_obs([(2, 1, 1, C)]))
    assert tm.merged[1, 1] == O
    assert tm.robot_cls[2, 1, 1] == C  # that robot's own latest view
    np.testing.assert_array_equal(tm.votes[:, 1, 1], [9, 1, 0])
    # Ties go to the cautious class.
    tm.update(_obs([(0, 0, 0, O), (1, 0, 0, N)]))
    assert tm.merged[0, 0] == N
    # Default weights: one NON_CLIMBABLE view outweighs three OPEN ones.
    tm2 = TeamMap((3, 3), 1)
    tm2.update(_obs([(0, 2, 2, O)] * 3 + [(0, 2, 2, N)]))
    assert tm2.merged[2, 2] == N


def test_duplicate_entries_in_one_batch_all_count() -> None:
    tm = TeamMap((2, 2), 2, config=TeamMapConfig(vote_weights=(1, 1, 1)))
    tm.update(_obs([(0, 0, 1, C), (1, 0, 1, C), (0, 0, 1, O)]))
    np.testing.assert_array_equal(tm.votes[:, 0, 1], [1, 2, 0])
    assert tm.merged[0, 1] == C


def test_visited_victims_and_tags() -> None:
    tm = TeamMap((4, 4), 2)
    tm.update(_obs([(0, 1, 1, O), (0, 1, 2, O)]))
    tm.mark_visited(np.array([0, 1]), np.array([1, 3]), np.array([1, 0]))
    assert tm.visited[0, 1, 1] and not tm.visited[1, 1, 1] and tm.visited[1, 3, 0]
    assert tm.visited_any[3, 0]
    tm.mark_candidate(1, 2, 0.4)
    tm.mark_candidate(1, 2, 0.3)
    assert tm.candidate_conf[1, 2] == pytest.approx(0.4)
    tm.tag(1, 2, robot=1)
    tm.tag(1, 2, robot=0)
    assert tm.merged[1, 2] == V and tm.tagged[1, 2]
    assert [(t.row, t.col, t.robot) for t in tm.tags] == [(1, 2, 1)]
    # Later terrain votes do not erase a confirmed victim.
    tm.update(_obs([(0, 1, 2, O)]))
    assert tm.merged[1, 2] == V
    assert tm.robot_map(0)[1, 2] == V


def test_subscene_view_is_its_region_of_the_merged_map() -> None:
    region = np.array(
        [
            [0, 0, -1, 1, 1],
            [0, 0, -1, 1, 1],
            [2, 2, 2, 2, 2],
        ]
    )
    tm = TeamMap((3, 5), 1, region)
    assert tm.n_regions == 3
    tm.update(_obs([(0, r, c, O) for r in range(3) for c in range(5)]))
    grid, (rs, cs) = tm.subscene_view(1)
    # Box of region 1 plus a one-cell border, other regions blanked, walls kept.
    assert (rs.start, rs.stop, cs.start, cs.stop) == (0, 3, 2, 5)
    assert grid[0, 0] == O  # the wall column (region -1) is kept
    assert (grid[:2, 1:] == O).all()
    assert (grid[2] == U).all()  # the hall (region 2) is not part of sub-scene 1
    with pytest.raises(ValueError, match="region index"):
        tm.subscene_view(3)


def test_bad_observations_are_rejected() -> None:
    tm = TeamMap((3, 3), 2)
    with pytest.raises(ValueError, match="out of range"):
        tm.update(_obs([(2, 0, 0, O)]))
    with pytest.raises(ValueError, match="out of range"):
        tm.update(_obs([(0, 3, 0, O)]))
    with pytest.raises(ValueError, match="classes"):
        tm.update(_obs([(0, 0, 0, V)]))
    with pytest.raises(ValueError, match="region shape"):
        TeamMap((3, 3), 1, np.zeros((2, 2), np.int16))


def test_digest_is_deterministic_and_sensitive() -> None:
    a, b = TeamMap((3, 3), 1), TeamMap((3, 3), 1)
    for tm in (a, b):
        tm.update(_obs([(0, 1, 1, O)]))
    assert a.digest() == b.digest()
    b.update(_obs([(0, 1, 2, C)]))
    assert a.digest() != b.digest()
