"""Generator guarantees, over many seeds (hypothesis), and the built-in scenes."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usarteam.scene import (
    BUILTIN_SCENES,
    CellClass,
    ScenarioError,
    Scene,
    builtin_scene,
    generate_scene,
    resolve_scene,
)
from usarteam.scene.render import victim_cells
from usarteam.scene.traversability import FOUR_CONNECTIVITY, reachable_from, traversable
from usarteam.scene.visibility import skin_visible

# Small layouts that always fit: (n_subscenes, smallest area, largest area) in m2.
_FITS = {1: (60, 130), 2: (96, 220), 3: (140, 300)}

_CLUTTER = st.sampled_from([(0.60, 0.75), (0.40, 0.50), (0.70, 0.75), (0.20, 0.30)])
_VICTIMS = st.sampled_from([(1, 4), (1, 1), (2, 3), (0, 2)])


@st.composite
def scene_args(draw: st.DrawFn) -> tuple[float, int, tuple[float, float], tuple[int, int], int]:
    n = draw(st.integers(1, 3))
    lo, hi = _FITS[n]
    area = draw(st.integers(lo, hi))
    return float(area), n, draw(_CLUTTER), draw(_VICTIMS), draw(st.integers(0, 2**31 - 1))


@lru_cache(maxsize=256)
def _make(args: tuple[float, int, tuple[float, float], tuple[int, int], int]) -> Scene:
    area, n, clutter, victims, seed = args
    return generate_scene(area, n, clutter, victims, seed)


def _skin_like(rgb: np.ndarray) -> np.ndarray:
    """YCrCb skin test (Chai & Ngan thresholds), as a skin detector would use it."""
    r, g, b = (rgb[..., i].astype(np.float64) for i in range(3))
    y = 0.299 * r + 0.587 * g + 0.114 * b
    cr = (r - y) * 0.713 + 128
    cb = (b - y) * 0.564 + 128
    return (cr >= 133) & (cr <= 173) & (cb >= 77) & (cb <= 127)


SETTINGS = settings(max_examples=30, deadline=None)


@SETTINGS
@given(scene_args())
def test_every_traversable_cell_is_accessible(args) -> None:
    scene = _make(args)
    trav = traversable(scene.terrain)
    # accessible is exactly the traversable cells 4-connected to the starts ...
    seeds = np.zeros(scene.shape, dtype=bool)
    for s in scene.starts:
        seeds[s.row, s.col] = True
    np.testing.assert_array_equal(scene.accessible, reachable_from(trav, seeds))
    # ... and no traversable cell of the hall or of a sub-scene is cut off by rubble.
    inside = scene.region >= 0
    assert not (trav & inside & ~scene.accessible).any()
    assert not (scene.accessible & ~trav).any()
    for s in scene.starts:
        assert scene.accessible[s.row, s.col]
        assert scene.region[s.row, s.col] == scene.hall_region


@SETTINGS
@given(scene_args())
def test_clutter_fraction_inside_range(args) -> None:
    scene = _make(args)
    lo, hi = args[2]
    for sub in scene.subscenes:
        covered = np.zeros(sub.shape, dtype=bool)
        for o in scene.objects:
            if (
                sub.row0 <= o.row0
                and o.row1 <= sub.row1
                and sub.col0 <= o.col0
                and o.col1 <= sub.col1
            ):
                covered[
                    o.row0 - sub.row0 : o.row1 - sub.row0, o.col0 - sub.col0 : o.col1 - sub.col0
                ] = True
        frac = covered.mean()
        assert lo - 1e-9 <= frac <= hi + 1e-9, (sub.index, frac)
        assert frac == pytest.approx(scene.meta["clutter_fractions"][sub.index])


@SETTINGS
@given(scene_args())
def test_victims_reachable_visible_and_on_cells_of_their_subscene(args) -> None:
    scene = _make(args)
    vlo, vhi = args[3]
    counts = np.bincount([v.subscene for v in scene.victims], minlength=len(scene.subscenes))
    assert ((counts >= vlo) & (counts <= vhi)).all()
    rows, cols = scene.shape
    for v in scene.victims:
        body = victim_cells(v)
        assert all(scene.region[r, c] == v.subscene for r, c in body)
        assert 0.0 <= v.covered_fraction <= 0.6
        nbrs = [
            (r + dr, c + dc)
            for r, c in body
            for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0))
            if (r + dr, c + dc) not in body
        ]
        assert any(scene.accessible[r, c] for r, c in nbrs if 0 <= r < rows and 0 <= c < cols)
        # Skin found in the albedo by a colour test must be visible from an accessible cell.
        p = scene.px_per_cell
        skin = np.zeros(scene.heightmap_m.shape, dtype=bool)
        for r, c in body:
            sl = (slice(r * p, (r + 1) * p), slice(c * p, (c + 1) * p))
            skin[sl] = _skin_like(scene.albedo[sl]) & (scene.heightmap_m[sl] > 0.05)
        skin_px = np.argwhere(skin)
        assert len(skin_px) > 0
        assert skin_visible(scene.heightmap_m, p, scene.cell_size_m, scene.accessible, skin_px)


@SETTINGS
@given(scene_args())
def test_only_victims_and_distractors_look_like_skin(args) -> None:
    scene = _make(args)
    p = scene.px_per_cell
    allowed = np.zeros(scene.shape, dtype=bool)
    for v in scene.victims:
        for r, c in victim_cells(v):
            allowed[r, c] = True
    for d in scene.distractors:
        allowed[d.row, d.col] = True
    skin_cells = (
        _skin_like(scene.albedo).reshape(*scene.shape[:1], p, scene.shape[1], p).any(axis=(1, 3))
    )
    assert not (skin_cells & ~allowed).any()
    for d in scene.distractors:  # distractors do fool a skin detector
        assert skin_cells[d.row, d.col]
        assert scene.terrain[d.row, d.col] == CellClass.OPEN


@SETTINGS
@given(scene_args())
def test_layout_walls_doorways_and_arrays(args) -> None:
    scene = _make(args)
    rows, cols = scene.shape
    p = scene.px_per_cell
    assert scene.heightmap_m.shape == (rows * p, cols * p) and scene.heightmap_m.dtype == np.float32
    assert scene.albedo.shape == (rows * p, cols * p, 3) and scene.albedo.dtype == np.uint8
    assert scene.terrain.dtype == np.uint8 and scene.region.dtype == np.int16
    # The border is structural wall; walls are non-climbable.
    border = np.ones(scene.shape, dtype=bool)
    border[1:-1, 1:-1] = False
    assert (scene.region[border] == -1).all()
    assert (scene.terrain[scene.region == -1] == CellClass.NON_CLIMBABLE).all()
    # Every sub-scene has a doorway into the hall, whose cells are open floor.
    hall_doors = {d.region_a for d in scene.doorways if d.region_b == scene.hall_region}
    assert hall_doors == set(range(len(scene.subscenes)))
    for d in scene.doorways:
        for r, c in d.cells:
            assert scene.terrain[r, c] == CellClass.OPEN and scene.accessible[r, c]
    # Each region is one 4-connected piece of floor and walls between them are one cell thick.
    from scipy import ndimage

    for sub in scene.subscenes:
        n_parts = ndimage.label(scene.region == sub.index, structure=FOUR_CONNECTIVITY)[1]
        assert n_parts == 1
        assert (scene.region[sub.slices] == sub.index).all()
        # Outside its rectangle a sub-scene's region holds only its doorway cells.
        door_cells = {c for d in scene.doorways if d.region_a == sub.index for c in d.cells}
        outside = np.argwhere(scene.region == sub.index)
        outside = {
            (int(r), int(c))
            for r, c in outside
            if not (sub.row0 <= r < sub.row1 and sub.col0 <= c < sub.col1)
        }
        assert outside <= door_cells


@settings(max_examples=25, deadline=None)
@given(scene_args())
def test_same_seed_same_scene(args) -> None:
    a = _make(args)
    b = generate_scene(*args)
    for name in ("heightmap_m", "albedo", "terrain", "region", "accessible"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert (a.objects, a.victims, a.distractors, a.starts, a.doorways) == (
        b.objects,
        b.victims,
        b.distractors,
        b.starts,
        b.doorways,
    )


def test_generator_argument_accepts_a_numpy_generator() -> None:
    a = generate_scene(150, 2, seed=np.random.default_rng(11))
    b = generate_scene(150, 2, seed=np.random.default_rng(11))
    np.testing.assert_array_equal(a.heightmap_m, b.heightmap_m)
    assert a.seed is None


def test_int_seed_draws_as_default_rng_also_from_threads() -> None:
    """An int seed draws as ``default_rng(seed)`` (the generator reuses one per thread, its
    state set from the seed), also with threads generating at once."""
    from concurrent.futures import ThreadPoolExecutor

    seeds = [0, 7, 2**32 - 1, 2**32, 2**62 + 5, 2**63 - 2]

    def key(scene: Scene) -> bytes:
        return scene.heightmap_m.tobytes() + scene.albedo.tobytes() + repr(scene.victims).encode()

    want = [key(generate_scene(150, 2, seed=np.random.default_rng(s))) for s in seeds]
    assert [key(generate_scene(150, 2, seed=s)) for s in seeds] == want
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda s: key(generate_scene(150, 2, seed=s)), seeds * 4))
    assert got == want * 4


def test_different_seeds_give_different_layouts() -> None:
    scenes = [generate_scene(200, 3, seed=s) for s in range(6)]
    terrains = {s.terrain.tobytes() + s.region.tobytes() for s in scenes}
    assert len(terrains) == len(scenes)


def test_bad_generator_arguments() -> None:
    with pytest.raises(ValueError, match="no layout fits"):
        generate_scene(20, 3)
    with pytest.raises(ValueError, match="clutter"):
        generate_scene(200, 3, clutter=(0.8, 0.6))
    with pytest.raises(ValueError, match="n_subscenes"):
        generate_scene(200, 0)


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_builtin_scenes(name: str) -> None:
    scene = builtin_scene(name)
    spec = scene.meta["generator"]
    assert scene.area_m2 == pytest.approx(spec["area_m2"], rel=0.03)
    assert len(scene.subscenes) == spec["n_subscenes"]
    for sub in scene.subscenes:
        area = sub.shape[0] * sub.shape[1] * scene.cell_size_m**2
        assert 32.0 <= area <= 80.0
    lo, hi = spec["clutter"]
    assert all(lo <= f <= hi for f in scene.meta["clutter_fractions"])
    assert len(scene.starts) >= max(20, 5 * len(scene.subscenes))
    assert len({(s.row, s.col) for s in scene.starts}) == len(scene.starts)
    # Fixed default seed: the same layout every time; another seed gives another layout.
    again = builtin_scene(name)
    np.testing.assert_array_equal(scene.terrain, again.terrain)
    other = builtin_scene(name, seed=12345)
    assert other.terrain.tobytes() != scene.terrain.tobytes() or other.shape != scene.shape


def test_big_builtins_hold_100_robots() -> None:
    for name in ("study-15", "study-20"):
        assert len(builtin_scene(name).starts) >= 100


def test_unknown_builtin_lists_valid_names() -> None:
    with pytest.raises(ScenarioError) as info:
        builtin_scene("study-7")
    msg = str(info.value)
    assert "study-7" in msg and all(n in msg for n in BUILTIN_SCENES) and "\n" not in msg
    with pytest.raises(ScenarioError, match="neither a built-in"):
        resolve_scene("no-such-scene")


def test_resolve_scene_by_name_and_path() -> None:
    assert resolve_scene("cluttered-96").name == "cluttered-96"
    assert resolve_scene("scenarios/small-handmade.yaml").name == "small-handmade"
