"""The highly cluttered built-in (paper Table 3): ridges with narrow passages, dead ends."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.scene import CellClass, ObjectKind, builtin_scene, generate_scene
from usarteam.scene.generator import HIGHLY_CLUTTERED_LAYOUT
from usarteam.scene.traversability import traversable

SEEDS = (None, 5, 123)


@pytest.fixture(scope="module", params=SEEDS)
def scene(request):
    return builtin_scene("cluttered-96", request.param)


def _objects_in(scene, i, kind):
    sub = scene.subscenes[i]
    return [
        o
        for o in scene.objects
        if o.kind == kind
        and sub.row0 <= o.row0
        and o.row1 <= sub.row1
        and sub.col0 <= o.col0
        and o.col1 <= sub.col1
    ]


def test_solvable_and_as_cluttered_as_the_paper_says(scene) -> None:
    trav = traversable(scene.terrain) & (scene.region >= 0)
    assert (trav == scene.accessible).all()  # every traversable cell reachable from the starts
    area_m2 = scene.shape[0] * scene.shape[1] * 0.25
    assert abs(area_m2 - 96) <= 0.05 * 96
    for frac in scene.meta["clutter_fractions"]:
        assert 0.70 <= frac <= 0.75
    # Victims lie on accessible neighbours (the generator's check), at least one per sub-scene.
    assert len(scene.victims) >= len(scene.subscenes)


def test_every_subscene_has_a_ridge_with_one_narrow_climbable_passage(scene) -> None:
    for i, sub in enumerate(scene.subscenes):
        h, w = sub.row1 - sub.row0, sub.col1 - sub.col0
        nc = np.zeros((h, w), dtype=bool)
        for o in _objects_in(scene, i, ObjectKind.NON_CLIMBABLE_PILE):
            nc[o.row0 - sub.row0 : o.row1 - sub.row0, o.col0 - sub.col0 : o.col1 - sub.col0] = True
        climb_cells = {
            (o.row0 - sub.row0, o.col0 - sub.col0)
            for o in _objects_in(scene, i, ObjectKind.CLIMBABLE_PILE)
            if o.row1 - o.row0 == 1 and o.col1 - o.col0 == 1
        }
        terrain = scene.terrain[sub.row0 : sub.row1, sub.col0 : sub.col1]
        found = False
        for lines, length in ((nc, w), (nc.T, h)):
            for k, line in enumerate(lines):
                gaps = np.flatnonzero(~line)
                if gaps.size != 1 or length < 3:
                    continue
                g = int(gaps[0])
                cell = (k, g) if lines is nc else (g, k)
                if cell in climb_cells and terrain[cell] == CellClass.CLIMBABLE:
                    found = True
        assert found, f"sub-scene {i} has no ridge with a one-cell climbable passage"


def test_every_subscene_has_a_dead_end(scene) -> None:
    for i in range(len(scene.subscenes)):
        # A dead end is three WALL segments (other walls are single segments).
        assert len(_objects_in(scene, i, ObjectKind.WALL)) >= 3


def test_more_non_climbable_rubble_than_the_study_furnishing() -> None:
    shares = {"study": [], "cluttered": []}
    for seed in range(4):
        for key, layout in (("cluttered", HIGHLY_CLUTTERED_LAYOUT), ("study", None)):
            kw = {} if layout is None else {"layout": layout}
            s = generate_scene(96, 2, (0.70, 0.75), (1, 4), seed, **kw)
            sub = (s.region >= 0) & (s.region < len(s.subscenes))
            shares[key].append(float((s.terrain[sub] == CellClass.NON_CLIMBABLE).mean()))
    assert np.mean(shares["cluttered"]) > np.mean(shares["study"]) + 0.05


def test_fresh_layouts_of_the_same_kind() -> None:
    a, b = builtin_scene("cluttered-96", 7), builtin_scene("cluttered-96", 8)
    assert not np.array_equal(a.terrain, b.terrain)
    again = builtin_scene("cluttered-96", 7)
    assert np.array_equal(a.heightmap_m, again.heightmap_m)
    assert builtin_scene("cluttered-96").seed == 96
