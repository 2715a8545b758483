"""Procedural USAR scenes: a start hall, sub-scenes behind doorways, rubble, victims.

:func:`generate_scene` reads like a recipe (in the spirit of Minigrid's ``_gen_grid``):

1. lay out the hall and the sub-scenes (a row of sub-scenes above and one below a hall that
   spans the scene, all inside one-cell structural walls);
2. cut a doorway from every sub-scene into the hall, and some between neighbours;
3. furnish every sub-scene: place rubble, victims and distractors, checking the ground truth
   as it goes (no rubble may cut off traversable space; victims must be reachable and
   visible); a sub-scene that cannot be furnished is cleared and furnished again. Rubble
   goes in this order: (a) rubble ridges, each crossed by one narrow climbable passage, and
   (b) dead ends (both only where the layout asks for them, e.g. the highly cluttered
   built-in), (c) non-climbable piles, walls and furniture, (d) climbable piles and debris;
4. place the robot starts in the hall;
5. derive terrain and accessibility from the heightmap.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from usarteam import pcg64
from usarteam.scene import jit, kernels
from usarteam.scene.build import CELL_SIZE_M, PX_PER_CELL, Canvas, Rect
from usarteam.scene.cells import HEADING_DELTAS, CellClass, DistractorKind, Heading, ObjectKind
from usarteam.scene.render import (
    CARDBOARD_RGB,
    CLOTH_RGBS,
    CONCRETE_RGB,
    COVER_RAISE_M,
    DISTRACTOR_HEIGHT_M,
    FLOOR_RGB,
    HALL_FLOOR_RGB,
    SKIN_RGB,
    STRUCTURAL_WALL_RGB,
    WOOD_RGB,
    _grey_levels,
    _victim_template,
    render_distractor,
    render_object,
    render_unit_piles,
    render_victim,
    victim_cells,
    victim_skin_count,
)
from usarteam.scene.traversability import (
    FOUR_CONNECTIVITY,
    TerrainThresholds,
    _plane_design,
    _threshold_array,
    reachable_from,
    traversable,
)
from usarteam.scene.types import Deferred, Distractor, Doorway, Pose, RubbleObject, SubScene, Victim
from usarteam.scene.visibility import (
    _RAY_STEP_M,
    _TARGET_CLEARANCE_M,
    CAMERA_HEIGHT_M,
    VIEW_RANGE_M,
    skin_visible,
)

if TYPE_CHECKING:
    from usarteam.scene.types import Scene

SUBSCENE_MIN_M2: float = 32.0
"""Smallest sub-scene (paper, section 5.1)."""
SUBSCENE_MAX_M2: float = 80.0
"""Largest sub-scene (paper, section 5.1)."""
MAX_COVERED_FRACTION: float = 0.6
"""Victims are at most this much covered by debris."""


@dataclass(frozen=True)
class LayoutConfig:
    """Knobs of the layout and furnishing steps."""

    depth_range_cells: tuple[int, int] = (8, 20)
    """Allowed depth (rows) of a row of sub-scenes, in cells."""
    hall_rows_range: tuple[int, int] = (2, 4)
    """Allowed height of the start hall, in cells."""
    max_aspect: float = 3.0
    """Largest side ratio of a sub-scene."""
    side_door_prob: float = 0.35
    """Chance of an extra doorway between two neighbouring sub-scenes."""
    doorway_cells: int = 2
    """Width of a doorway in cells (1 m)."""
    min_starts_per_subscene: int = 5
    """The hall holds at least ``max(20, this x n_subscenes)`` start cells."""
    nc_share_range: tuple[float, float] = (0.3, 0.5)
    """Share of a sub-scene's rubble (by cells) that is non-climbable."""
    distractors_range: tuple[int, int] = (0, 2)
    """Distractors per sub-scene (inclusive)."""
    furnish_attempts: int = 30
    """Attempts per sub-scene before giving up."""
    ridges_range: tuple[int, int] = (0, 0)
    """Rubble ridges per sub-scene (inclusive): a non-climbable ridge from wall to wall,
    crossed only by one narrow (one-cell) climbable passage (step 3a)."""
    dead_ends_range: tuple[int, int] = (0, 0)
    """Dead ends per sub-scene (inclusive): a U of fallen wall, 1-2 cells wide inside and
    2-4 deep, open on one side (step 3b)."""
    max_pocket_cells: int | None = None
    """Reject a furnishing attempt whose rubble cut off more traversable cells than this
    (the verification turns such pockets into obstacles); ``None``: no limit."""


DEFAULT_LAYOUT = LayoutConfig()
"""The study scenes' furnishing."""

HIGHLY_CLUTTERED_LAYOUT = LayoutConfig(
    nc_share_range=(0.5, 0.65),
    ridges_range=(1, 1),
    dead_ends_range=(1, 2),
    max_pocket_cells=2,
)
"""The paper's "highly cluttered" scene (section 5.3; rubble piles, dead ends, narrow
climbable passages): half or more of the rubble non-climbable, one ridge with a narrow
climbable passage and one or two dead ends per sub-scene (docs/baselines.md)."""


def generate_scene(
    area_m2: float,
    n_subscenes: int,
    clutter: tuple[float, float] = (0.60, 0.75),
    victims_per_subscene: tuple[int, int] = (1, 4),
    seed: int | np.random.Generator | None = 0,
    *,
    name: str = "generated",
    layout: LayoutConfig = DEFAULT_LAYOUT,
) -> Scene:
    """Generate a scene.

    Args:
        area_m2: Total area of the scene (hall, sub-scenes and walls), in m2. The layout picks
            whole cells, so the result is within a few percent.
        n_subscenes: Number of sub-scenes (each 32-80 m2).
        clutter: ``(lo, hi)`` fraction of every sub-scene's cells covered by rubble.
        victims_per_subscene: ``(lo, hi)`` number of victims per sub-scene, inclusive.
        seed: An ``int`` seed or a ``numpy.random.Generator`` (all randomness comes from it).
        name: Name of the scene.
        layout: Layout and furnishing knobs.

    Returns:
        A frozen :class:`Scene`.

    Raises:
        ValueError: If the arguments are out of range or no layout fits them.
    """
    lo, hi = (float(v) for v in clutter)
    vlo, vhi = (int(v) for v in victims_per_subscene)
    if not 0.0 <= lo <= hi < 0.9:
        raise ValueError(f"clutter must be 0 <= lo <= hi < 0.9, got {clutter!r}")
    if not 0 <= vlo <= vhi <= 6:
        raise ValueError(
            f"victims_per_subscene must be 0 <= lo <= hi <= 6, got {victims_per_subscene!r}"
        )
    if int(n_subscenes) < 1:
        raise ValueError(f"n_subscenes must be >= 1, got {n_subscenes!r}")
    rng = seed if isinstance(seed, np.random.Generator) else _seeded_rng(seed)
    int_seed = None if isinstance(seed, np.random.Generator) else seed

    rows, cols, hall, rects = _lay_out(float(area_m2), int(n_subscenes), layout, rng)
    built = _build_jit(rows, cols, hall, rects, (lo, hi), (vlo, vhi), layout, rng)
    if built is None:
        records = terrain = None
        canvas = Canvas(rows, cols, rng)
        _carve_regions(canvas, hall, rects)
        _cut_doorways(canvas, hall, rects, layout, rng)
        fractions = [
            _furnish_subscene(canvas, rect, i, (lo, hi), (vlo, vhi), layout, rng)
            for i, rect in enumerate(rects)
        ]
        accessible, lost = None, 1
    else:
        canvas, fractions, records, terrain, accessible, lost = built
    starts = _place_starts(hall)
    meta = {
        "generator": {
            "area_m2": float(area_m2),
            "n_subscenes": int(n_subscenes),
            "clutter": [lo, hi],
            "victims_per_subscene": [vlo, vhi],
        },
        "hall": [hall.row0, hall.col0, hall.row1, hall.col1],
        "clutter_fractions": fractions,
    }
    if accessible is None:
        start_mask = np.zeros((rows, cols), dtype=bool)
        start_mask[hall.slices] = True  # every hall cell is a start
        scene = canvas.finish(
            name, starts, int_seed, meta, start_mask=start_mask, records=records, terrain=terrain
        )
    else:
        scene = canvas.finish(
            name, starts, int_seed, meta, records=records, terrain=terrain, accessible=accessible
        )
    if lost:  # (the kernels' path counted the lost cells: none, unless the generator has a bug)
        _check_connected(scene)
    return scene


_THREAD = threading.local()


def _seeded_rng(seed: int | None) -> np.random.Generator:
    """A generator in the state of ``numpy.random.default_rng(seed)``, for one layout's
    draws only (nothing of it outlives :func:`generate_scene`): with the kernels on and an
    int ``seed`` in ``[0, 2^63)``, this thread's one generator, its state set from
    :func:`usarteam.pcg64.seeded_words` (a new generator costs ``SeedSequence`` in Python,
    and its first hand-over to a kernel builds ctypes objects that only the GC frees;
    the reused one's are built once). One per thread: threads may generate at once."""
    if type(seed) is not int or not 0 <= seed < 1 << 63 or not jit.enabled():
        return np.random.default_rng(seed)
    rng = getattr(_THREAD, "rng", None)
    if rng is None:
        rng = _THREAD.rng = np.random.default_rng(0)
    pcg64.restore(rng, pcg64.seeded_words(seed))
    return rng


# --- 1. layout ------------------------------------------------------------------------------


@functools.lru_cache(maxsize=256)
def _row_width_bounds(depth: int, layout: LayoutConfig) -> tuple[int, int]:
    """Allowed widths (cells) of a sub-scene of ``depth`` rows."""
    cell_m2 = CELL_SIZE_M**2
    w_min = max(
        4, math.ceil(SUBSCENE_MIN_M2 / cell_m2 / depth), math.ceil(depth / layout.max_aspect)
    )
    w_max = min(
        math.floor(SUBSCENE_MAX_M2 / cell_m2 / depth), math.floor(depth * layout.max_aspect)
    )
    return w_min, w_max


def _lay_out(
    area_m2: float, n: int, layout: LayoutConfig, rng: np.random.Generator
) -> tuple[int, int, Rect, list[Rect]]:
    """Choose the grid size, the hall and the sub-scene rectangles."""
    k_bot = n // 2
    plans = _layout_plans(area_m2, n, layout)
    d_top, d_bot, h_hall, n_cols, top_bounds, bot_bounds = plans[int(rng.integers(len(plans)))]
    n_rows = 3 + d_top + h_hall + (d_bot + 1 if k_bot else 0)
    rects: list[Rect] = []
    r0 = 1
    col = 1
    for w in _split_widths((n + 1) // 2, n_cols, top_bounds, rng):
        rects.append(_rect(r0, col, r0 + d_top, col + w))
        col += w + 1
    hall_r0 = r0 + d_top + 1
    hall = _rect(hall_r0, 1, hall_r0 + h_hall, n_cols - 1)
    if k_bot:
        r0 = hall.row1 + 1
        col = 1
        for w in _split_widths(k_bot, n_cols, bot_bounds, rng):
            rects.append(_rect(r0, col, r0 + d_bot, col + w))
            col += w + 1
    return n_rows, n_cols, hall, rects


def _rect(row0: int, col0: int, row1: int, col1: int) -> Rect:
    """``Rect(row0, col0, row1, col1)`` (the same record), made by :func:`_record`."""
    return _record(Rect, row0=row0, col0=col0, row1=row1, col1=col1)


def _record(cls: type, **fields: object) -> object:
    """``cls(**fields)`` for a frozen dataclass without ``__post_init__``: the same record,
    its fields written to a new instance's ``__dict__`` at once instead of through the
    frozen ``object.__setattr__`` per field (half the cost; a layout makes dozens)."""
    v = object.__new__(cls)
    v.__dict__.update(fields)
    return v


@functools.lru_cache(maxsize=64)
def _layout_plans(
    area_m2: float, n: int, layout: LayoutConfig
) -> tuple[tuple[int, int, int, int, tuple[int, int], tuple[int, int]], ...]:
    """:func:`_layout_options` as :func:`_lay_out` draws from them, ``(d_top, d_bot, h_hall,
    n_cols, top row's width bounds, bottom row's)`` (:func:`_row_width_bounds`; ``(0, 0)``
    for a bottom row there is not)."""
    return tuple(
        (
            d_top,
            d_bot,
            h_hall,
            n_cols,
            _row_width_bounds(d_top, layout),
            _row_width_bounds(d_bot, layout) if n // 2 else (0, 0),
        )
        for _, d_top, d_bot, h_hall, n_cols in _layout_options(area_m2, n, layout)
    )


@functools.lru_cache(maxsize=64)
def _layout_options(
    area_m2: float, n: int, layout: LayoutConfig
) -> tuple[tuple[float, int, int, int, int], ...]:
    """The layouts ``(err, d_top, d_bot, h_hall, n_cols)`` within 1 % of the best area match
    (a pure function of the family: computed once, then the seed picks one of them)."""
    target_cells = area_m2 / CELL_SIZE_M**2
    k_top, k_bot = (n + 1) // 2, n // 2
    min_hall = max(20, layout.min_starts_per_subscene * n)
    d_lo, d_hi = layout.depth_range_cells
    options: list[tuple[float, int, int, int, int]] = []
    for d_top in range(d_lo, d_hi + 1):
        for d_bot in range(d_lo, d_hi + 1) if k_bot else (0,):
            for h_hall in range(layout.hall_rows_range[0], layout.hall_rows_range[1] + 1):
                n_rows = 3 + d_top + h_hall + (d_bot + 1 if k_bot else 0)
                for n_cols in {math.floor(target_cells / n_rows), math.ceil(target_cells / n_rows)}:
                    if h_hall * (n_cols - 2) < min_hall:
                        continue
                    if not _row_fits(k_top, d_top, n_cols, layout):
                        continue
                    if k_bot and not _row_fits(k_bot, d_bot, n_cols, layout):
                        continue
                    err = abs(n_rows * n_cols - target_cells) / target_cells
                    options.append((err, d_top, d_bot, h_hall, n_cols))
    if not options:
        raise ValueError(
            f"no layout fits area_m2={area_m2} with n_subscenes={n} (sub-scenes must be "
            f"{SUBSCENE_MIN_M2:g}-{SUBSCENE_MAX_M2:g} m2 and the hall >= {min_hall} cells)"
        )
    best = min(o[0] for o in options)
    return tuple(o for o in options if o[0] <= best + 0.01)


def _row_fits(k: int, depth: int, n_cols: int, layout: LayoutConfig) -> bool:
    w_min, w_max = _row_width_bounds(depth, layout)
    total = n_cols - 1 - k  # outer walls and the walls between the k sub-scenes
    return w_min <= w_max and k * w_min <= total <= k * w_max


def _split_widths(
    k: int, n_cols: int, bounds: tuple[int, int], rng: np.random.Generator
) -> list[int]:
    """Random widths of ``k`` sub-scenes filling a row exactly, each within ``bounds``
    (:func:`_row_width_bounds` of the row's depth)."""
    w_min, w_max = bounds
    extra = n_cols - 1 - k - k * w_min
    cap = w_max - w_min
    # The shares are ``rng.dirichlet(np.full(k, 3.0))`` as numpy computes it (k gamma draws,
    # each times the reciprocal of their sum, added in order), in Python floats: the same
    # draws and the same roundings at a fraction of the array calls' cost.
    gammas = rng.standard_gamma(3.0, k).tolist()
    total = 0.0
    for g in gammas:
        total += g
    inv = 1.0 / total
    add = [min(math.floor(g * inv * extra), cap) for g in gammas]
    missing = extra - sum(add)
    while missing > 0:  # hand out the remainder one cell at a time
        room = [i for i, a in enumerate(add) if a < cap]
        add[room[int(rng.integers(len(room)))]] += 1
        missing -= 1
    return [w_min + a for a in add]


# --- 2. regions and doorways ----------------------------------------------------------------


def _carve_regions(canvas: Canvas, hall: Rect, rects: list[Rect]) -> None:
    if jit.enabled():  # the heights and textures of every region in one compiled pass
        p = canvas.px_per_cell
        boxes = _region_boxes(hall, rects, p)
        kernels.carve_kernel(canvas.rng, canvas.heightmap_m, canvas.albedo, boxes, _FLOORS)
        _record_regions(canvas, hall, rects)
        return
    for i, rect in enumerate(rects):
        canvas.carve_region(rect, i)
        canvas.subscenes.append(SubScene(i, rect.row0, rect.col0, rect.row1, rect.col1))
    canvas.carve_region(hall, len(rects), hall=True)


def _region_boxes(hall: Rect, rects: list[Rect], p: int) -> np.ndarray:
    """:func:`usarteam.scene.kernels.carve_kernel`'s ``boxes``: the sub-scenes, then the
    hall."""
    return np.array(
        [(r.row0 * p, r.row1 * p, r.col0 * p, r.col1 * p, int(r is hall)) for r in (*rects, hall)],
        dtype=np.int64,
    )


def _record_regions(canvas: Canvas, hall: Rect, rects: list[Rect]) -> None:
    """The regions' ids on the canvas and the sub-scenes' records (the kernels carved
    them)."""
    for i, rect in enumerate(rects):
        canvas.region[rect.slices] = i
        canvas.subscenes.append(SubScene(i, rect.row0, rect.col0, rect.row1, rect.col1))
    canvas.region[hall.slices] = len(rects)


def _record_doorways(canvas: Canvas, doors: np.ndarray, width: int) -> None:
    """The doorways' cells (the regions they open) and records from
    :func:`usarteam.scene.kernels.doorways_kernel`'s rows (the kernel cut them)."""
    rows = doors.tolist()
    _doorway_regions(canvas.region, rows, width)
    canvas.doorways.extend(_doorway_records(rows, width, len(canvas.subscenes)))


def _doorway_regions(region: np.ndarray, rows: list[list[int]], width: int) -> None:
    """Give the cells of the doorways ``rows`` (:func:`usarteam.scene.kernels.doorways_kernel`'s
    ``(sub-scene, row, col, into the hall)``) the region they open."""
    for i, r, c, into_hall in rows:
        if into_hall:
            region[r, c : c + width] = i
        else:
            region[r : r + width, c] = i


def _doorway_records(rows: list[list[int]], width: int, hall_id: int) -> tuple[Doorway, ...]:
    """The :class:`Doorway` records of the doorways ``rows`` (as :func:`_doorway_regions`
    takes them)."""
    out = []
    for i, r, c, into_hall in rows:
        cells = tuple((r, c + j) if into_hall else (r + j, c) for j in range(width))
        out.append(Doorway(i, hall_id if into_hall else i + 1, cells))
    return tuple(out)


def _subscene_records(rects: tuple[Rect, ...]) -> tuple[SubScene, ...]:
    """The :class:`SubScene` records of the sub-scenes ``rects``, in order."""
    out = []
    for i, r in enumerate(rects):
        out.append(_record(SubScene, index=i, row0=r.row0, col0=r.col0, row1=r.row1, col1=r.col1))
    return tuple(out)


def _distractor_records(
    rows: list[list[int]], spans: tuple[tuple[int, int, int], ...]
) -> tuple[Distractor, ...]:
    """The :class:`Distractor` records of the kernels' ``rows`` ``(row, col, kind)`` in
    sub-scene coordinates, ``spans[i]`` (first row, first col, count) of sub-scene ``i``'s
    in turn."""
    kinds = _DISTRACTOR_KINDS
    out = []
    at = 0
    for i, (r0, c0, n) in enumerate(spans):
        for r, c, kind in rows[at : at + n]:
            out.append(Distractor(r0 + r, c0 + c, kinds[kind], i))
        at += n
    return tuple(out)


def _cut_doorways(
    canvas: Canvas, hall: Rect, rects: list[Rect], layout: LayoutConfig, rng: np.random.Generator
) -> None:
    """A doorway from every sub-scene into the hall; some between neighbours in a row."""
    w = layout.doorway_cells
    hall_id = len(rects)
    if jit.enabled():  # the draws, heights and textures in one compiled pass
        out = np.empty((2 * len(rects), 4), dtype=np.int64)
        k = kernels.doorways_kernel(
            rng,
            canvas.heightmap_m,
            canvas.albedo,
            np.array([(r.row0, r.col0, r.row1, r.col1) for r in rects], dtype=np.int64),
            hall.row0,
            w,
            float(layout.side_door_prob),
            canvas.px_per_cell,
            _FLOORS[0],
            out,
        )
        _record_doorways(canvas, out[:k], w)
        return
    for i, rect in enumerate(rects):
        wall_row = rect.row1 if rect.row1 == hall.row0 - 1 else rect.row0 - 1
        c = int(rng.integers(rect.col0 + 1, rect.col1 - w))  # not in the corner
        canvas.cut_doorway([(wall_row, c + j) for j in range(w)], i, hall_id)
    for i in range(len(rects) - 1):
        a, b = rects[i], rects[i + 1]
        if a.row0 != b.row0 or a.col1 + 1 != b.col0 or rng.random() >= layout.side_door_prob:
            continue
        r = int(rng.integers(a.row0 + 1, a.row1 - w))
        canvas.cut_doorway([(r + j, a.col1) for j in range(w)], i, i + 1)


_FLOORS = np.stack([_grey_levels(FLOOR_RGB, 6), _grey_levels(HALL_FLOOR_RGB, 6)])
"""Floor texture levels (``paint_floor``'s): sub-scenes and doorways, hall."""
_WALL_LEVELS = _grey_levels(STRUCTURAL_WALL_RGB, 4)
"""The structural walls' texture levels (:class:`Canvas`'s, noise 4)."""


def _entry_mask(canvas: Canvas, rect: Rect, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Cells of ``rect`` just inside its doorways: ``(all entries, entries from the hall)``."""
    shape = (rect.row1 - rect.row0, rect.col1 - rect.col0)
    entries = np.zeros(shape, dtype=bool)
    hall_entries = np.zeros(shape, dtype=bool)
    hall_id = len(canvas.subscenes)
    for door in canvas.doorways:
        if index not in (door.region_a, door.region_b):
            continue
        for r, c in door.cells:
            for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
                rr, cc = r + dr, c + dc
                if rect.contains(rr, cc):
                    entries[rr - rect.row0, cc - rect.col0] = True
                    if hall_id in (door.region_a, door.region_b):
                        hall_entries[rr - rect.row0, cc - rect.col0] = True
    return entries, hall_entries


# --- 3. furnishing a sub-scene --------------------------------------------------------------


@dataclass
class _Work:
    """State of one sub-scene while it is being furnished (local cell coordinates)."""

    rect: Rect
    covered: np.ndarray  # cells under rubble
    blocked: np.ndarray  # cells the robots cannot cross (intended)
    keep_clear: np.ndarray  # doorway entries
    hall_entries: np.ndarray
    occupied: np.ndarray  # victims, distractors and their surroundings
    objects: list[RubbleObject]
    victims: list[Victim]
    distractors: list[Distractor]

    @classmethod
    def fresh(cls, rect: Rect, entries: np.ndarray, hall_entries: np.ndarray) -> _Work:
        """An empty sub-scene: nothing covered, blocked or occupied; ``entries`` (copied)
        kept clear."""
        shape = entries.shape
        z = np.zeros(shape, bool)
        return cls(rect, z, z.copy(), entries.copy(), hall_entries, z.copy(), [], [], [])


def _furnish_subscene(
    canvas: Canvas,
    rect: Rect,
    index: int,
    clutter: tuple[float, float],
    victims: tuple[int, int],
    layout: LayoutConfig,
    rng: np.random.Generator,
) -> float:
    """Place rubble, victims and distractors in one sub-scene; return its clutter fraction."""
    p = canvas.px_per_cell
    prs, pcs = rect.px_slices(p)
    n_cells = rect.n_cells
    lo_n = math.ceil(clutter[0] * n_cells - 1e-9)
    hi_n = math.floor(clutter[1] * n_cells + 1e-9)
    if lo_n > hi_n:
        raise ValueError(
            f"clutter range {clutter} holds no whole number of cells in a sub-scene of "
            f"{n_cells} cells; widen it"
        )
    entries, hall_entries = _entry_mask(canvas, rect, index)
    if jit.enabled() and layout.ridges_range[1] <= 0 and layout.dead_ends_range[1] <= 0:
        fraction = _furnish_jit(
            canvas, rect, index, (entries, hall_entries), (lo_n, hi_n), victims, layout, rng
        )
        if fraction is not None:
            return fraction
        raise ValueError(
            f"could not furnish sub-scene {index} ({rect.row1 - rect.row0}x"
            f"{rect.col1 - rect.col0} cells) with clutter {clutter} and victims {victims} in "
            f"{layout.furnish_attempts} attempts"
        )
    hm0 = canvas.heightmap_m[prs, pcs].copy()
    al0 = canvas.albedo[prs, pcs].copy()
    for _ in range(layout.furnish_attempts):
        canvas.heightmap_m[prs, pcs] = hm0
        canvas.albedo[prs, pcs] = al0
        work = _Work.fresh(rect, entries, hall_entries)
        target = int(rng.integers(lo_n, hi_n + 1))
        if not _place_rubble(canvas, work, target, layout, rng):
            continue
        if int(work.covered.sum()) > hi_n:
            continue
        n_victims = int(rng.integers(victims[0], victims[1] + 1))
        if jit.enabled():  # the victims in one compiled pass: the same draws and checks
            if not _place_victims_jit(canvas, work, index, n_victims, rng):
                continue
        elif not all(_place_victim(canvas, work, index, rng) for _ in range(n_victims)):
            continue
        d_lo, d_hi = layout.distractors_range
        n_distractors = int(rng.integers(d_lo, d_hi + 1))
        if jit.enabled():  # in one compiled pass: the same draws and writes
            _place_distractors_jit(canvas, work, index, n_distractors, rng)
        else:
            for _ in range(n_distractors):
                _place_distractor(canvas, work, index, rng)
        canvas.objects.extend(work.objects)
        canvas.victims.extend(work.victims)
        canvas.distractors.extend(work.distractors)
        return float(work.covered.sum()) / n_cells
    raise ValueError(
        f"could not furnish sub-scene {index} ({rect.row1 - rect.row0}x{rect.col1 - rect.col0} "
        f"cells) with clutter {clutter} and victims {victims} in {layout.furnish_attempts} attempts"
    )


def _furnish_jit(
    canvas: Canvas,
    rect: Rect,
    index: int,
    masks: tuple[np.ndarray, np.ndarray],
    cells: tuple[int, int],
    victims: tuple[int, int],
    layout: LayoutConfig,
    rng: np.random.Generator,
) -> float | None:
    """:func:`_furnish_subscene`'s attempts (a layout without ridges and dead ends) by
    :func:`usarteam.scene.kernels.furnish_kernel`; records the objects, victims and
    distractors of the attempt that succeeded on the canvas and returns its clutter
    fraction, or ``None`` if every attempt failed. ``masks``: the sub-scene's doorway
    entries and hall entries; ``cells``: the clutter range in cells."""
    entries, hall_entries = masks
    n_skin = _N_SKIN
    geometry = np.array(_furnish_geometry(canvas, rect, cells, victims, layout), dtype=np.int64)
    outs = _furnish_outputs(rect.n_cells + 1, 1, victims, layout)
    out_cells, out_heights, out_victims, out_distractors, _ = outs
    counts = np.zeros(4, dtype=np.int64)
    ok = kernels.furnish_kernel(
        rng,
        canvas.heightmap_m,
        canvas.albedo,
        entries,
        hall_entries,
        geometry,
        np.array(layout.nc_share_range, dtype=np.float64),
        _furnish_tables(canvas),
        *outs[:4],
        counts,
        np.empty(entries.shape, dtype=np.uint8),
    )
    if not ok:
        return None
    n_obj, n_vic, n_dis, n_covered = counts.tolist()
    kinds = _OBJECT_KINDS
    canvas.objects.extend(
        RubbleObject(kinds[kind], r0, c0, r1, c1, height_m)
        for (kind, r0, c0, r1, c1), height_m in zip(
            out_cells[:n_obj].tolist(), out_heights[:n_obj].tolist(), strict=True
        )
    )
    canvas.victims.extend(
        Victim(rect.row0 + r, rect.col0 + c, k / n_skin, heading, index)
        for r, c, heading, k in out_victims[:n_vic].tolist()
    )
    canvas.distractors.extend(
        Distractor(rect.row0 + r, rect.col0 + c, _DISTRACTOR_KINDS[kind], index)
        for r, c, kind in out_distractors[:n_dis].tolist()
    )
    return float(n_covered) / rect.n_cells


def _build_jit(
    rows: int,
    cols: int,
    hall: Rect,
    rects: list[Rect],
    clutter: tuple[float, float],
    victims: tuple[int, int],
    layout: LayoutConfig,
    rng: np.random.Generator,
) -> tuple[Canvas, list[float], dict[str, Deferred], np.ndarray, np.ndarray, int] | None:
    """Steps 2 and 3 (the canvas's walls, the regions, the doorways, every sub-scene's
    furnishing) by one call of :func:`usarteam.scene.kernels.generate_kernel`: the same
    draws, writes and records as :class:`Canvas`, :func:`_carve_regions`,
    :func:`_cut_doorways` and :func:`_furnish_jit` per sub-scene. Returns the canvas (its
    regions and victims), the clutter fractions, the sub-scenes, doorways, rubble objects
    and distractors, deferred (built on first read: :class:`~usarteam.scene.types.Deferred`;
    as :meth:`Canvas.finish` takes them), the canvas's ground-truth classes (final:
    nothing changes the heights afterwards), its accessible cells (reachable from the hall,
    every cell of which is a start) and the number of traversable cells of the regions
    that are not accessible (:func:`_check_connected`'s: 0 unless the generator has a bug;
    :func:`usarteam.scene.kernels.regions_kernel`); ``None``, before any draw, where that path
    does not apply (kernels off, ridges or dead ends, a clutter range that holds no whole
    number of a sub-scene's cells: the step-by-step path then runs, and raises, as it
    does)."""
    if not jit.enabled() or layout.ridges_range[1] > 0 or layout.dead_ends_range[1] > 0:
        return None
    n = len(rects)
    c_lo, c_hi = clutter
    p = PX_PER_CELL
    shared, tail, nc_share = _family_rows(victims, layout)
    mid = (rows, cols, *shared)
    geometries = []
    boxes = []
    sizes = []
    n_obj = 0
    for rect in rects:
        r0, c0, r1, c1 = rect.row0, rect.col0, rect.row1, rect.col1
        n_cells = (r1 - r0) * (c1 - c0)
        lo_n = math.ceil(c_lo * n_cells - 1e-9)
        hi_n = math.floor(c_hi * n_cells + 1e-9)
        if lo_n > hi_n:
            return None
        geometries.append((r0, c0, r1, c1, *mid, lo_n, hi_n, *tail))
        boxes.append((r0 * p, r1 * p, c0 * p, c1 * p, 0))
        n_obj += n_cells + 1
        sizes.append(n_cells)
    boxes.append((hall.row0 * p, hall.row1 * p, hall.col0 * p, hall.col1 * p, 1))
    geometry = np.array(geometries, dtype=np.int64)
    rect_rows = geometry[:, :4].copy()
    canvas = Canvas(rows, cols, rng, texture=False)  # the kernel draws the walls' texture
    outs = _furnish_outputs(n_obj, n, victims, layout)
    out_cells, out_heights, out_victims, out_distractors, counts = outs
    terrain = np.empty((rows, cols), dtype=np.uint8)
    doors = np.empty((2 * n, 4), dtype=np.int64)
    width = layout.doorway_cells
    status = kernels.generate_kernel(
        rng,
        canvas.heightmap_m,
        canvas.albedo,
        _WALL_LEVELS,
        np.array(boxes, dtype=np.int64),
        _FLOORS,
        rect_rows,
        doors,
        np.array([hall.row0, width], dtype=np.int64),
        geometry,
        nc_share,
        _tables(p, canvas.cell_size_m, canvas.thresholds),
        outs,
        terrain,
    )
    if status < 0:
        failed = -1 - status
        rect = rects[failed]
        raise ValueError(
            f"could not furnish sub-scene {failed} ({rect.row1 - rect.row0}x"
            f"{rect.col1 - rect.col0} cells) with clutter {clutter} and victims {victims} in "
            f"{layout.furnish_attempts} attempts"
        )
    accessible = np.empty((rows, cols), dtype=bool)
    lost = kernels.regions_kernel(
        terrain,
        canvas.region,
        rect_rows,
        hall.row0,
        hall.col0,
        hall.row1,
        hall.col1,
        doors[:status],
        width,
        accessible,
    )
    door_rows = doors[:status].tolist()
    n_skin = _N_SKIN
    counted = counts.tolist()
    vic_rows = out_victims[: sum(c[1] for c in counted)].tolist()
    victims_out = canvas.victims
    v_at = 0
    fractions = []
    spans = []
    for i, (rect, n_cells, (_, n_vic, n_dis, covered)) in enumerate(
        zip(rects, sizes, counted, strict=True)
    ):
        r0, c0 = rect.row0, rect.col0
        fractions.append(float(covered) / n_cells)
        for r, c, heading, k in vic_rows[v_at : v_at + n_vic]:
            victims_out.append(_victim(r0 + r, c0 + c, k / n_skin, heading, i))
        v_at += n_vic
        spans.append((r0, c0, n_dis))
    total = sum(c[0] for c in counted)
    n_dis = sum(c[2] for c in counted)
    records = {
        "subscenes": Deferred(functools.partial(_subscene_records, tuple(rects))),
        "doorways": Deferred(functools.partial(_doorway_records, door_rows, width, n)),
        "objects": Deferred(
            functools.partial(_rubble_records, out_cells[:total].copy(), out_heights[:total].copy())
        ),
        "distractors": Deferred(
            functools.partial(_distractor_records, out_distractors[:n_dis].tolist(), tuple(spans))
        ),
    }
    return canvas, fractions, records, terrain, accessible, lost


def _victim(row: int, col: int, covered_fraction: float, heading: int, subscene: int) -> Victim:
    """``Victim(row, col, covered_fraction, heading, subscene)``, made by :func:`_record`."""
    return _record(
        Victim,
        row=row,
        col=col,
        covered_fraction=covered_fraction,
        heading=heading,
        subscene=subscene,
    )


@functools.lru_cache(maxsize=64)
def _family_rows(
    victims: tuple[int, int], layout: LayoutConfig
) -> tuple[tuple[int, ...], tuple[int, ...], np.ndarray]:
    """What :func:`_build_jit` hands the kernel that depends only on the scene family:
    ``geometry``'s columns 6-8 (samples per cell, skin samples, the most that may be
    covered) and 11-16 (:func:`_furnish_geometry`'s), and ``nc_share`` (the non-climbable
    share's range, the side-door probability; one array for every layout of the family:
    the kernel only reads it)."""
    n_skin = _N_SKIN
    shared = (PX_PER_CELL, n_skin, math.floor(MAX_COVERED_FRACTION * n_skin))
    tail = (
        victims[0],
        victims[1],
        *layout.distractors_range,
        layout.furnish_attempts,
        -1 if layout.max_pocket_cells is None else int(layout.max_pocket_cells),
    )
    nc_share = np.array([*layout.nc_share_range, layout.side_door_prob], dtype=np.float64)
    return shared, tail, nc_share


def _furnish_geometry(
    canvas: Canvas,
    rect: Rect,
    cells: tuple[int, int],
    victims: tuple[int, int],
    layout: LayoutConfig,
) -> list[int]:
    """:func:`usarteam.scene.kernels.furnish_kernel`'s ``geometry`` of the sub-scene
    ``rect`` (``cells``: its clutter range in cells)."""
    return [
        *_victim_geometry(canvas, rect),
        cells[0],
        cells[1],
        victims[0],
        victims[1],
        *layout.distractors_range,
        layout.furnish_attempts,
        -1 if layout.max_pocket_cells is None else int(layout.max_pocket_cells),
    ]


def _furnish_outputs(
    n_objects: int, n_subscenes: int, victims: tuple[int, int], layout: LayoutConfig
) -> tuple[np.ndarray, ...]:
    """The furnishing kernels' outputs for ``n_subscenes`` sub-scenes: ``out_cells``,
    ``out_heights`` (room for ``n_objects``), ``out_victims``, ``out_distractors`` (room for
    the most of each per sub-scene) and ``counts`` ``[n_subscenes, 4]``."""
    n = n_subscenes
    return (
        np.empty((n_objects, 5), dtype=np.int64),
        np.empty(n_objects, dtype=np.float64),
        np.empty((n * max(victims[1], 1), 4), dtype=np.int64),
        np.empty((n * max(layout.distractors_range[1], 1), 3), dtype=np.int64),
        np.zeros((n, 4), dtype=np.int64),
    )


def _furnish_tables(canvas: Canvas) -> tuple[np.ndarray, ...]:
    """:func:`usarteam.scene.kernels.furnish_kernel`'s ``tables``, ``nc_cdf`` to
    ``d_heights`` (:func:`usarteam.scene.kernels.generate_kernel` takes them too)."""
    return _tables(canvas.px_per_cell, canvas.cell_size_m, canvas.thresholds)


@functools.lru_cache(maxsize=8)
def _tables(p: int, cell_size_m: float, thresholds: TerrainThresholds) -> tuple[np.ndarray, ...]:
    """:func:`_furnish_tables` of a canvas of ``p`` samples per ``cell_size_m`` cell and
    ``thresholds`` (the same tuple for every layout of those; items 4 to 10 are
    :func:`_victim_args`)."""
    fit, views, templates, t_hz = _victim_tables(p, cell_size_m, thresholds)
    return (
        _NC_CDF,
        _NC_KIND_VALUES,
        kernels.SURFACE_CONSTANTS,
        kernels.SURFACE_COLOURS,
        fit,
        _threshold_array(thresholds),
        views,
        _VICTIM_HEADING_STEPS,
        templates,
        t_hz,
        _VICTIM_COLOURS,
        _distractor_sizes(p),
        _DISTRACTOR_COLOURS,
        _DISTRACTOR_HEIGHTS,
    )


def _rubble_records(cells: np.ndarray, heights: np.ndarray) -> tuple[RubbleObject, ...]:
    """The rubble objects of ``cells`` ``int64 [k, 5]`` (kind, row0, col0, row1, col1) and
    ``heights`` ``float64 [k]`` (the kernels' output rows)."""
    kinds = _OBJECT_KINDS
    return tuple(
        RubbleObject(kinds[kind], r0, c0, r1, c1, height_m)
        for (kind, r0, c0, r1, c1), height_m in zip(cells.tolist(), heights.tolist(), strict=True)
    )


def _connected_ok(passable: np.ndarray, seeds: np.ndarray) -> bool:
    """True if every passable cell is 4-connected to a seed."""
    return bool((reachable_from(passable, seeds) == passable).all())


_NC_KINDS = (ObjectKind.NON_CLIMBABLE_PILE, ObjectKind.WALL, ObjectKind.FURNITURE)
_NC_WEIGHTS = np.array([0.45, 0.2, 0.35])
_NC_CDF = _NC_WEIGHTS.cumsum()
_NC_CDF /= _NC_CDF[-1]  # as rng.choice(p=...) builds it: the kernel draws one uniform on it
_NC_KIND_VALUES = np.array([int(k) for k in _NC_KINDS], dtype=np.int64)
_OBJECT_KINDS = tuple(ObjectKind)  # ObjectKind(k) by index (the enum call is slow)


def _nc_object_size(kind: ObjectKind, rng: np.random.Generator) -> tuple[int, int, float]:
    """``(rows, cols, height_m)`` of a new non-climbable object."""
    if kind == ObjectKind.NON_CLIMBABLE_PILE:
        h, w = int(rng.integers(2, 5)), int(rng.integers(2, 5))
        return h, w, float(rng.uniform(0.6, 1.4))
    if kind == ObjectKind.WALL:
        length = int(rng.integers(2, 7))
        h, w = (1, length) if rng.random() < 0.5 else (length, 1)
        return h, w, float(rng.uniform(1.0, 2.0))
    a, b = int(rng.integers(1, 3)), int(rng.integers(2, 5))
    h, w = (a, b) if rng.random() < 0.5 else (b, a)
    return h, w, float(rng.uniform(0.5, 0.9))


def _add_object(
    canvas: Canvas,
    work: _Work,
    kind: ObjectKind,
    r: int,
    c: int,
    h: int,
    w: int,
    height_m: float,
    rng: np.random.Generator,
) -> None:
    rect = work.rect
    obj = RubbleObject(
        kind, rect.row0 + r, rect.col0 + c, rect.row0 + r + h, rect.col0 + c + w, round(height_m, 3)
    )
    work.covered[r : r + h, c : c + w] = True
    if kind != ObjectKind.CLIMBABLE_PILE:
        work.blocked[r : r + h, c : c + w] = True
    work.objects.append(obj)
    render_object(canvas.heightmap_m, canvas.albedo, obj, canvas.px_per_cell, rng)


def _place_rubble(
    canvas: Canvas, work: _Work, target: int, layout: LayoutConfig, rng: np.random.Generator
) -> bool:
    """Cover exactly ``target`` cells with rubble without cutting off traversable space."""
    n_cols = work.covered.shape[1]
    nc_target = round(target * rng.uniform(*layout.nc_share_range))
    # (a) ridges and (b) dead ends; their insides stay clear of rubble while it is placed.
    reserved = np.zeros_like(work.covered)
    if layout.ridges_range[1] > 0:
        for _ in range(int(rng.integers(layout.ridges_range[0], layout.ridges_range[1] + 1))):
            _place_ridge(canvas, work, reserved, rng)
    if layout.dead_ends_range[1] > 0:
        d_lo, d_hi = layout.dead_ends_range
        for _ in range(int(rng.integers(d_lo, d_hi + 1))):
            _place_dead_end(canvas, work, reserved, rng)
    entries = work.keep_clear.copy()
    work.keep_clear |= reserved
    if jit.enabled():  # the rest in one compiled pass: the same draws and objects
        return _rubble_all_jit(canvas, work, target, nc_target, entries, layout, rng)
    _rubble_reference(canvas, work, target, nc_target, rng)
    left = target - int(work.covered.sum())
    free = np.flatnonzero(~(work.covered | work.keep_clear).ravel())
    work.keep_clear = entries
    if left > free.size:
        return False
    if left > 0:  # one batch of single-cell piles (rendering them one by one is slow)
        flat = np.sort(rng.choice(free, size=left, replace=False))
        cells = np.stack(np.divmod(flat, n_cols), axis=1)
        caps = np.round(rng.uniform(0.12, 0.30, size=left), 3)
        rect = work.rect
        for (r, c), cap in zip(cells.tolist(), caps.tolist(), strict=True):
            work.objects.append(
                RubbleObject(
                    ObjectKind.CLIMBABLE_PILE,
                    rect.row0 + r,
                    rect.col0 + c,
                    rect.row0 + r + 1,
                    rect.col0 + c + 1,
                    cap,
                )
            )
        work.covered[cells[:, 0], cells[:, 1]] = True
        render_unit_piles(
            canvas.heightmap_m,
            canvas.albedo,
            cells + np.array([rect.row0, rect.col0]),
            caps,
            canvas.px_per_cell,
            rng,
        )
    # Verify against the ground truth; traversable pockets left unreachable become obstacles.
    terrain = canvas.terrain(work.rect)
    passable = traversable(terrain)
    pockets = passable & ~reachable_from(passable, work.hall_entries)
    if layout.max_pocket_cells is not None and int(pockets.sum()) > layout.max_pocket_cells:
        return False
    for r, c in np.argwhere(pockets):
        _add_object(canvas, work, ObjectKind.NON_CLIMBABLE_PILE, int(r), int(c), 1, 1, 0.6, rng)
    return True


def _rubble_reference(
    canvas: Canvas, work: _Work, target: int, nc_target: int, rng: np.random.Generator
) -> None:
    """Steps (c) and (d): non-climbable objects first, each checked not to wall off any free
    cell, then climbable piles (they never disconnect anything); the numpy reference of
    :func:`_rubble_all_jit`."""
    n_rows, n_cols = work.covered.shape
    for _ in range(80):
        if work.covered.sum() >= nc_target:
            break
        kind = _NC_KINDS[int(rng.choice(len(_NC_KINDS), p=_NC_WEIGHTS))]
        h, w, height_m = _nc_object_size(kind, rng)
        if h > n_rows or w > n_cols or work.covered.sum() + h * w > target:
            continue
        r, c = int(rng.integers(0, n_rows - h + 1)), int(rng.integers(0, n_cols - w + 1))
        if (work.covered[r : r + h, c : c + w] | work.keep_clear[r : r + h, c : c + w]).any():
            continue
        blocked = work.blocked.copy()
        blocked[r : r + h, c : c + w] = True
        if not _connected_ok(~blocked, work.hall_entries & ~blocked):
            continue
        _add_object(canvas, work, kind, r, c, h, w, height_m, rng)
    # Climbable piles (they never disconnect anything), then single-cell debris to the target.
    for _ in range(120):
        left = target - int(work.covered.sum())
        if left < 4:
            break
        h, w = int(rng.integers(1, 4)), int(rng.integers(1, 5))
        if h > n_rows or w > n_cols or h * w > left:
            continue
        r, c = int(rng.integers(0, n_rows - h + 1)), int(rng.integers(0, n_cols - w + 1))
        if (work.covered[r : r + h, c : c + w] | work.keep_clear[r : r + h, c : c + w]).any():
            continue
        _add_object(
            canvas, work, ObjectKind.CLIMBABLE_PILE, r, c, h, w, float(rng.uniform(0.12, 0.30)), rng
        )


def _rubble_all_jit(
    canvas: Canvas,
    work: _Work,
    target: int,
    nc_target: int,
    entries: np.ndarray,
    layout: LayoutConfig,
    rng: np.random.Generator,
) -> bool:
    """:func:`_place_rubble` after steps (a) and (b) by
    :func:`usarteam.scene.kernels.rubble_all_kernel` (``work.keep_clear`` holds the entries
    and the reserved cells; ``entries`` the entries alone, which it holds afterwards)."""
    n = work.covered.size + 1  # every object covers a cell of its own
    cells = np.empty((n, 5), dtype=np.int64)
    heights = np.empty(n, dtype=np.float64)
    rect = work.rect
    p = canvas.px_per_cell
    max_pockets = -1 if layout.max_pocket_cells is None else int(layout.max_pocket_cells)
    k = kernels.rubble_all_kernel(
        rng,
        canvas.heightmap_m,
        canvas.albedo,
        work.covered,
        work.blocked,
        work.keep_clear,
        entries,
        work.hall_entries,
        np.array([rect.row0, rect.col0, p, target, nc_target, max_pockets], dtype=np.int64),
        _NC_CDF,
        _NC_KIND_VALUES,
        kernels.SURFACE_CONSTANTS,
        kernels.SURFACE_COLOURS,
        _victim_tables(p, canvas.cell_size_m, canvas.thresholds)[0],
        _threshold_array(canvas.thresholds),
        canvas.cell_size_m / p,
        cells,
        heights,
        np.empty(work.covered.shape, dtype=np.uint8),
    )
    work.keep_clear = entries
    if k < 0:
        return False
    kinds = _OBJECT_KINDS
    work.objects.extend(
        RubbleObject(kinds[kind], r0, c0, r1, c1, height_m)
        for (kind, r0, c0, r1, c1), height_m in zip(
            cells[:k].tolist(), heights[:k].tolist(), strict=True
        )
    )
    return True


def _place_ridge(
    canvas: Canvas, work: _Work, reserved: np.ndarray, rng: np.random.Generator
) -> bool:
    """Step 3a: a non-climbable rubble ridge from wall to wall, one climbable cell in it.

    The ridge runs across the sub-scene (a full row or column, at least two cells from the
    sub-scene's edges), avoids everything already placed, and must leave every free cell
    connected to the hall (the passage is the only way across it).
    """
    n_rows, n_cols = work.covered.shape
    for _ in range(20):
        horizontal = bool(rng.random() < 0.5)
        length = n_cols if horizontal else n_rows
        across = n_rows if horizontal else n_cols
        if across < 5 or length < 3:
            continue
        at = int(rng.integers(2, across - 2))
        gap = int(rng.integers(0, length))
        if horizontal:
            line = (slice(at, at + 1), slice(0, n_cols))
        else:
            line = (slice(0, n_rows), slice(at, at + 1))
        if (work.covered[line] | work.keep_clear[line] | reserved[line]).any():
            continue
        blocked = work.blocked.copy()
        blocked[line] = True
        g = (at, gap) if horizontal else (gap, at)
        blocked[g] = False
        if not _connected_ok(~blocked, work.hall_entries & ~blocked):
            continue
        height_m = float(rng.uniform(0.6, 1.4))
        pieces = [(0, gap), (gap + 1, length)]
        for a, b in pieces:
            if b <= a:
                continue
            if horizontal:
                _add_object(
                    canvas, work, ObjectKind.NON_CLIMBABLE_PILE, at, a, 1, b - a, height_m, rng
                )
            else:
                _add_object(
                    canvas, work, ObjectKind.NON_CLIMBABLE_PILE, a, at, b - a, 1, height_m, rng
                )
        cap = float(rng.uniform(0.12, 0.30))
        _add_object(canvas, work, ObjectKind.CLIMBABLE_PILE, g[0], g[1], 1, 1, cap, rng)
        # Keep the passage's approaches free, so that it stays a passage.
        if horizontal:
            reserved[at - 1 : at + 2, gap] = True
        else:
            reserved[gap, at - 1 : at + 2] = True
        return True
    return False


def _place_dead_end(
    canvas: Canvas, work: _Work, reserved: np.ndarray, rng: np.random.Generator
) -> bool:
    """Step 3b: a dead end, a U of fallen wall (1 cell thick) open on one side.

    Its inside (1-2 cells wide, 2-4 deep) and the cell row in front of its mouth are kept
    free of rubble; every free cell must stay connected to the hall.
    """
    n_rows, n_cols = work.covered.shape
    for _ in range(30):
        width, depth = int(rng.integers(1, 3)), int(rng.integers(2, 5))
        opening = int(rng.integers(4))  # 0: mouth down, 1: up, 2: right, 3: left
        # Footprint in the mouth-down frame: back wall on top, sides left and right.
        fh, fw = depth + 1, width + 2
        walls = np.zeros((fh + 1, fw), dtype=bool)  # + the row in front of the mouth
        walls[0, :] = True
        walls[:fh, 0] = True
        walls[:fh, -1] = True
        inside = np.zeros_like(walls)
        inside[1:, 1:-1] = True  # the inside and the cells in front of the mouth
        if opening == 1:
            walls, inside = walls[::-1], inside[::-1]
        elif opening == 2:
            walls, inside = walls.T[:, ::-1], inside.T[:, ::-1]
        elif opening == 3:
            walls, inside = walls.T, inside.T
        h, w = walls.shape
        if h > n_rows or w > n_cols:
            continue
        r, c = int(rng.integers(0, n_rows - h + 1)), int(rng.integers(0, n_cols - w + 1))
        box = (slice(r, r + h), slice(c, c + w))
        taken = work.covered[box] | work.keep_clear[box] | reserved[box]
        if (taken & (walls | inside)).any():
            continue
        blocked = work.blocked.copy()
        blocked[box] |= walls
        if not _connected_ok(~blocked, work.hall_entries & ~blocked):
            continue
        height_m = float(rng.uniform(1.0, 2.0))
        # Three wall segments: every maximal run of wall cells along rows, then columns.
        wall_cells = walls.copy()
        for rr in range(h):
            run = np.flatnonzero(wall_cells[rr])
            if run.size >= 2 and run[-1] - run[0] + 1 == run.size:
                _add_object(
                    canvas,
                    work,
                    ObjectKind.WALL,
                    r + rr,
                    c + int(run[0]),
                    1,
                    run.size,
                    height_m,
                    rng,
                )
                wall_cells[rr, run] = False
        for cc in range(w):
            run = np.flatnonzero(wall_cells[:, cc])
            if run.size:
                _add_object(
                    canvas,
                    work,
                    ObjectKind.WALL,
                    r + int(run[0]),
                    c + cc,
                    run.size,
                    1,
                    height_m,
                    rng,
                )
        reserved[box] |= inside
        return True
    return False


def _neighbours4(cells: list[tuple[int, int]], shape: tuple[int, int]) -> list[tuple[int, int]]:
    out = set()
    for r, c in cells:
        for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < shape[0] and 0 <= cc < shape[1] and (rr, cc) not in cells:
                out.add((rr, cc))
    return sorted(out)


def _dilate8(mask_cells: list[tuple[int, int]], shape: tuple[int, int]) -> np.ndarray:
    m = np.zeros(shape, dtype=bool)
    for r, c in mask_cells:
        m[max(0, r - 1) : r + 2, max(0, c - 1) : c + 2] = True
    return m


_VICTIM_HEADINGS = (int(Heading.E), int(Heading.N), int(Heading.W), int(Heading.S))
_N_SKIN = victim_skin_count()
"""Skin samples of a victim (:func:`victim_skin_count`, a constant of the body template)."""


def _place_victim(canvas: Canvas, work: _Work, index: int, rng: np.random.Generator) -> bool:
    """Place one victim on open floor, reachable and visible from an accessible cell."""
    rect = work.rect
    p = canvas.px_per_cell
    prs, pcs = rect.px_slices(p)
    terrain = canvas.terrain(rect)
    free = (terrain == CellClass.OPEN) & ~work.covered & ~work.keep_clear & ~work.occupied
    candidates = np.argwhere(free)
    if len(candidates) == 0:
        return False
    n_skin = _N_SKIN
    for _ in range(40):
        r, c = (int(v) for v in candidates[int(rng.integers(len(candidates)))])
        # rng.choice of the four headings: one integers(0, 4) draw.
        heading = _VICTIM_HEADINGS[int(rng.integers(0, len(_VICTIM_HEADINGS)))]
        covered = int(rng.integers(0, math.floor(MAX_COVERED_FRACTION * n_skin) + 1)) / n_skin
        victim = Victim(rect.row0 + r, rect.col0 + c, covered, heading, index)
        _, (fr, fc) = victim_cells(victim)
        fr, fc = fr - rect.row0, fc - rect.col0
        if not (0 <= fr < free.shape[0] and 0 <= fc < free.shape[1]) or not free[fr, fc]:
            continue
        hm0 = canvas.heightmap_m[prs, pcs].copy()
        al0 = canvas.albedo[prs, pcs].copy()
        skin_px = render_victim(canvas.heightmap_m, canvas.albedo, victim, p, rng)
        if _victim_ok(canvas, work, [(r, c), (fr, fc)], skin_px):
            work.victims.append(victim)
            work.occupied |= _dilate8([(r, c), (fr, fc)], free.shape)
            return True
        canvas.heightmap_m[prs, pcs] = hm0
        canvas.albedo[prs, pcs] = al0
    return False


def _place_victims_jit(
    canvas: Canvas, work: _Work, index: int, n_victims: int, rng: np.random.Generator
) -> bool:
    """``all(_place_victim(...) for _ in range(n_victims))`` by
    :func:`usarteam.scene.kernels.place_victims_kernel`; the victims placed (all of them, or
    those before the first that failed) are appended to ``work.victims``."""
    rect = work.rect
    n_skin = _N_SKIN
    geometry = np.array(_victim_geometry(canvas, rect), dtype=np.int64)
    out = np.empty((max(n_victims, 1), 4), dtype=np.int64)
    placed = kernels.place_victims_kernel(
        rng,
        canvas.heightmap_m,
        canvas.albedo,
        work.covered,
        work.keep_clear,
        work.occupied,
        work.hall_entries,
        geometry,
        *_victim_args(canvas),
        n_victims,
        out,
        np.empty(work.covered.shape, dtype=np.uint8),
        True,
    )
    for r, c, heading, k in out[:placed].tolist():
        work.victims.append(Victim(rect.row0 + r, rect.col0 + c, k / n_skin, heading, index))
    return placed == n_victims


def _victim_args(canvas: Canvas) -> tuple[np.ndarray, ...]:
    """:func:`usarteam.scene.kernels.place_victims_kernel`'s constant arguments after
    ``geometry``: ``fit, thresholds, views, headings, templates, t_hz, colours``."""
    return _tables(canvas.px_per_cell, canvas.cell_size_m, canvas.thresholds)[4:11]


def _victim_geometry(canvas: Canvas, rect: Rect) -> list[int]:
    """:func:`usarteam.scene.kernels.place_victims_kernel`'s ``geometry``: the sub-scene's
    cells, the canvas's size, samples per cell, skin samples and the most that may be
    covered."""
    n_skin = _N_SKIN
    return [
        rect.row0,
        rect.col0,
        rect.row1,
        rect.col1,
        canvas.rows,
        canvas.cols,
        canvas.px_per_cell,
        n_skin,
        math.floor(MAX_COVERED_FRACTION * n_skin),
    ]


_VICTIM_HEADING_STEPS = np.array(
    [(h, *(int(v) for v in HEADING_DELTAS[h])) for h in _VICTIM_HEADINGS], dtype=np.int64
)
"""``(heading, d_row, d_col)`` of the victims' headings, in ``_VICTIM_HEADINGS``' order."""
_VICTIM_COLOURS = np.array([SKIN_RGB, CONCRETE_RGB, *CLOTH_RGBS], dtype=np.float64)
"""Skin, concrete, then the cloths: :func:`render_victim`'s colours, one array."""


@functools.lru_cache(maxsize=8)
def _victim_tables(
    p: int, cell_size_m: float, thresholds: TerrainThresholds
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The constant arguments of :func:`usarteam.scene.kernels.place_victims_kernel`: the
    plane fit ``[p*p, 6]`` (projection, design), the view geometry, the bodies of the four
    headings (``int64 [5 + samples, 4]``: the first 5 rows hold each heading's first row,
    then ``(unused, row, col, part)`` per sample; heights apart), built once."""
    design, proj = _plane_design(p)
    fit = np.ascontiguousarray(np.concatenate([proj, design], axis=1))
    views = np.array(
        [
            cell_size_m / p,
            cell_size_m,
            CAMERA_HEIGHT_M,
            VIEW_RANGE_M,
            _TARGET_CLEARANCE_M,
            max(2, int(np.ceil(VIEW_RANGE_M / _RAY_STEP_M))),
            COVER_RAISE_M,
        ],
        dtype=np.float64,
    )
    bodies = [_victim_template(h, p) for h in _VICTIM_HEADINGS]
    total = sum(b[0].size for b in bodies)
    templates = np.zeros((5 + total, 4), dtype=np.int64)
    t_hz = np.zeros(5 + total, dtype=np.float64)
    at = 5
    for h, (oy, ox, hz, part) in enumerate(bodies):
        templates[h, 0] = at
        templates[at : at + oy.size, 1] = oy
        templates[at : at + oy.size, 2] = ox
        templates[at : at + oy.size, 3] = part
        t_hz[at : at + oy.size] = hz
        at += oy.size
    templates[4, 0] = at
    for a in (fit, views, templates, t_hz):
        a.setflags(write=False)
    return fit, views, templates, t_hz


def _victim_ok(
    canvas: Canvas, work: _Work, body: list[tuple[int, int]], skin_px: np.ndarray
) -> bool:
    """The body cuts nothing off, has an accessible neighbour and is visible from one."""
    rect = work.rect
    p = canvas.px_per_cell
    terrain = canvas.terrain(rect)
    if jit.enabled():
        reach = np.empty(terrain.shape, dtype=bool)
        if not kernels.reach_all_kernel(terrain, work.hall_entries, reach):
            return False
    else:
        passable = traversable(terrain)
        reach = reachable_from(passable, work.hall_entries)
        if (passable & ~reach).any():
            return False
    if not any(reach[r, c] for r, c in _neighbours4(body, reach.shape)):
        return False
    mask = np.zeros((canvas.rows, canvas.cols), dtype=bool)
    mask[rect.slices] = reach
    return skin_visible(canvas.heightmap_m, p, canvas.cell_size_m, mask, skin_px)


def _place_distractor(canvas: Canvas, work: _Work, index: int, rng: np.random.Generator) -> None:
    """Lay a plank or a sheet of cardboard on a free floor cell away from the victims."""
    rect = work.rect
    terrain = canvas.terrain(rect)
    free = (terrain == CellClass.OPEN) & ~work.covered & ~work.keep_clear & ~work.occupied
    candidates = np.argwhere(free)
    if len(candidates) == 0:
        return
    r, c = (int(v) for v in candidates[int(rng.integers(len(candidates)))])
    kind = DistractorKind(int(rng.integers(len(DistractorKind))))
    d = Distractor(rect.row0 + r, rect.col0 + c, kind, index)
    render_distractor(canvas.heightmap_m, canvas.albedo, d, canvas.px_per_cell, rng)
    work.distractors.append(d)
    work.occupied[r, c] = True


def _place_distractors_jit(
    canvas: Canvas, work: _Work, index: int, n_distractors: int, rng: np.random.Generator
) -> None:
    """``n_distractors`` calls of :func:`_place_distractor` by
    :func:`usarteam.scene.kernels.place_distractors_kernel`."""
    if n_distractors <= 0:
        return
    rect = work.rect
    p = canvas.px_per_cell
    fit = _victim_tables(p, canvas.cell_size_m, canvas.thresholds)[0]
    out = np.empty((n_distractors, 3), dtype=np.int64)
    placed = kernels.place_distractors_kernel(
        rng,
        canvas.heightmap_m,
        canvas.albedo,
        work.covered,
        work.keep_clear,
        work.occupied,
        np.array([rect.row0, rect.col0, rect.row1, rect.col1, p], dtype=np.int64),
        fit,
        _threshold_array(canvas.thresholds),
        canvas.cell_size_m / p,
        _distractor_sizes(p),
        _DISTRACTOR_COLOURS,
        _DISTRACTOR_HEIGHTS,
        n_distractors,
        out,
        np.empty(work.covered.shape, dtype=np.uint8),
        True,
    )
    for r, c, kind in out[:placed].tolist():
        work.distractors.append(
            Distractor(rect.row0 + r, rect.col0 + c, _DISTRACTOR_KINDS[kind], index)
        )


_DISTRACTOR_KINDS = tuple(DistractorKind)
_DISTRACTOR_COLOURS = np.array([WOOD_RGB, CARDBOARD_RGB], dtype=np.float64)
_DISTRACTOR_HEIGHTS = np.array(
    [DISTRACTOR_HEIGHT_M[DistractorKind.WOOD], DISTRACTOR_HEIGHT_M[DistractorKind.CARDBOARD]],
    dtype=np.float32,
)


@functools.lru_cache(maxsize=8)
def _distractor_sizes(p: int) -> np.ndarray:
    """``int64 [plank long, plank short, sheet]`` sides in samples, as
    :func:`render_distractor` computes them."""
    out = np.array(
        [max(1, round(0.8 * p)), max(1, round(0.4 * p)), max(1, round(0.6 * p))], dtype=np.int64
    )
    out.setflags(write=False)
    return out


# --- 4. starts and 5. checks ----------------------------------------------------------------


@functools.lru_cache(maxsize=1024)
def _place_starts(hall: Rect) -> tuple[Pose, ...]:
    """Every hall cell is a start, nearest the hall's centre first; robots face the nearer
    long wall (towards the sub-scenes). The order is the hall size's
    (:func:`_start_order`), shifted to the hall; the tuples of the last 1024 halls are kept
    (a built-in family has 1 to 785 halls; the poses themselves are shared)."""
    rows, cols = hall.row1 - hall.row0, hall.col1 - hall.col0
    keys, d_rows, d_cols, headings = _start_order(rows, cols)
    r0, c0 = hall.row0, hall.col0
    poses = _POSES
    if len(poses) > _POSES_MAX:
        poses.clear()
    base = _pose_key(r0, c0, 0)  # a cell's key is the hall's first cell's plus its offset's
    hall_keys = (keys + base).tolist()
    out = list(map(poses.get, hall_keys))
    if not all(out):  # (a pose is always true: the C-level scan finds the cells not made yet)
        for at, pose in enumerate(out):
            if pose is None:
                pose = Pose(r0 + d_rows[at], c0 + d_cols[at], headings[at])
                out[at] = poses[hall_keys[at]] = pose
    return tuple(out)


def _pose_key(row: int, col: int, heading: int) -> int:
    """The key of a start pose in :data:`_POSES` (heading < 16, col < 2**32: the fields do
    not overlap, so a pose's key is the sum of its offset's and its origin's)."""
    return (row << 36) | (col << 4) | heading


_POSES: dict[int, Pose] = {}
"""The start poses made so far by cell and heading (frozen, so shared by the scenes: a new
hall reuses the poses of the cells it shares with earlier ones)."""
_POSES_MAX = 1 << 18


@functools.lru_cache(maxsize=256)
def _start_order(rows: int, cols: int) -> tuple[np.ndarray, list[int], list[int], list[int]]:
    """The start cells of a ``rows x cols`` hall relative to its first cell, ``(keys,
    d_rows, d_cols, headings)`` (``keys``: :func:`_pose_key` of the offsets and headings,
    read-only ``int64``, so that a hall's are one addition; the others lists; the orders of
    the last 256 sizes are kept, a built-in family's halls come in some 60 to 100):
    nearest the centre first (then by column, then by row: the order does not change when
    the hall moves, the distances being exact), heading N in the half nearer row 0, else
    S."""
    r = np.repeat(np.arange(rows, dtype=np.int64), cols)
    c = np.tile(np.arange(cols, dtype=np.int64), rows)
    # Half-integer offsets: the squared distances are exact, so the order is the exact one.
    d2 = (r - (rows - 1) / 2.0) ** 2 + (c - (cols - 1) / 2.0) ** 2
    order = np.lexsort((r, c, d2))  # by distance, then column, then row
    r, c = r[order], c[order]
    headings = np.where(r < rows / 2.0, int(Heading.N), int(Heading.S))
    keys = (r << 36) | (c << 4) | headings  # _pose_key's fields
    keys.setflags(write=False)
    return keys, r.tolist(), c.tolist(), headings.tolist()


def _check_connected(scene: Scene) -> None:
    """Internal guarantee: every traversable cell of the hall and the sub-scenes is accessible."""
    trav = traversable(scene.terrain) & (scene.region >= 0)
    lost = trav & ~scene.accessible
    if lost.any():
        r, c = (int(v) for v in np.argwhere(lost)[0])
        raise RuntimeError(
            f"generator bug: traversable cell ({r}, {c}) of region {scene.region[r, c]} is not "
            f"reachable from the starts ({int(lost.sum())} such cells)"
        )


__all__ = [
    "DEFAULT_LAYOUT",
    "FOUR_CONNECTIVITY",
    "HIGHLY_CLUTTERED_LAYOUT",
    "LayoutConfig",
    "generate_scene",
]
