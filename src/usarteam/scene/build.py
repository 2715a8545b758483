"""A mutable canvas that the generator and the scenario loader draw a scene on.

The canvas starts as solid structural wall; regions (the start hall, the sub-scenes) and
doorways are carved out of it as open floor, then objects, victims and distractors are drawn
in. :meth:`Canvas.finish` derives the ground truth and freezes everything into a
:class:`~usarteam.scene.types.Scene`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import InitVar, dataclass, field

import numpy as np

from usarteam.scene import jit as _jit
from usarteam.scene.render import (
    FLOOR_RGB,
    HALL_FLOOR_RGB,
    STRUCTURAL_WALL_HEIGHT_M,
    STRUCTURAL_WALL_RGB,
    _grey_levels,
    _grey_texture,
    paint_floor,
)
from usarteam.scene.traversability import (
    DEFAULT_THRESHOLDS,
    TerrainThresholds,
    ground_truth_terrain,
    reachable_from,
    terrain_of_block,
    traversable,
)
from usarteam.scene.types import (
    Deferred,
    Distractor,
    Doorway,
    Pose,
    RubbleObject,
    Scene,
    SubScene,
    Victim,
)

CELL_SIZE_M: float = 0.5
"""Side of a map cell (one robot footprint)."""
PX_PER_CELL: int = 5
"""Heightmap samples per cell side (0.1 m resolution)."""


@dataclass(frozen=True)
class Rect:
    """A rectangle of cells, end-exclusive."""

    row0: int
    col0: int
    row1: int
    col1: int

    @property
    def n_cells(self) -> int:
        return (self.row1 - self.row0) * (self.col1 - self.col0)

    @property
    def slices(self) -> tuple[slice, slice]:
        return (slice(self.row0, self.row1), slice(self.col0, self.col1))

    def px_slices(self, p: int) -> tuple[slice, slice]:
        return (slice(self.row0 * p, self.row1 * p), slice(self.col0 * p, self.col1 * p))

    def contains(self, row: int, col: int) -> bool:
        return self.row0 <= row < self.row1 and self.col0 <= col < self.col1


@dataclass
class Canvas:
    """Working state of a scene under construction (not frozen: the builders mutate it)."""

    rows: int
    cols: int
    rng: np.random.Generator
    cell_size_m: float = CELL_SIZE_M
    px_per_cell: int = PX_PER_CELL
    thresholds: TerrainThresholds = DEFAULT_THRESHOLDS
    heightmap_m: np.ndarray = field(init=False)
    albedo: np.ndarray = field(init=False)
    region: np.ndarray = field(init=False)
    subscenes: list[SubScene] = field(default_factory=list)
    doorways: list[Doorway] = field(default_factory=list)
    objects: list[RubbleObject] = field(default_factory=list)
    victims: list[Victim] = field(default_factory=list)
    distractors: list[Distractor] = field(default_factory=list)
    _last_terrain: tuple[Rect | None, np.ndarray, np.ndarray] | None = field(
        default=None, init=False, repr=False
    )
    texture: InitVar[bool] = True
    """Draw the structural walls' texture now; ``False``: the caller draws it (the same
    draws, before any other from ``rng``) into the empty ``albedo``."""

    def __post_init__(self, texture: bool) -> None:
        p = self.px_per_cell
        shape_px = (self.rows * p, self.cols * p)
        self.heightmap_m = np.full(shape_px, STRUCTURAL_WALL_HEIGHT_M, dtype=np.float32)
        if not texture:
            self.albedo = np.empty((*shape_px, 3), dtype=np.uint8)
        elif _jit.enabled():  # the same draws, written in place
            from usarteam.scene import kernels

            self.albedo = np.empty((*shape_px, 3), dtype=np.uint8)
            levels = _grey_levels(STRUCTURAL_WALL_RGB, 4)
            kernels.grey_texture_kernel(self.rng, self.albedo, levels, 4)
        else:
            self.albedo = _grey_texture(STRUCTURAL_WALL_RGB, shape_px, 4, self.rng)
        self.region = np.full((self.rows, self.cols), -1, dtype=np.int16)

    def carve_region(self, rect: Rect, region_id: int, *, hall: bool = False) -> None:
        """Turn ``rect`` into open floor of region ``region_id``."""
        p = self.px_per_cell
        self.region[rect.slices] = region_id
        self.heightmap_m[rect.px_slices(p)] = 0.0
        rs, cs = rect.px_slices(p)
        paint_floor(self.albedo, rs, cs, HALL_FLOOR_RGB if hall else FLOOR_RGB, self.rng)

    def cut_doorway(self, cells: list[tuple[int, int]], region_a: int, region_b: int) -> None:
        """Open a gap in a structural wall; its cells join region ``region_a``."""
        p = self.px_per_cell
        for r, c in cells:
            self.region[r, c] = region_a
            self.heightmap_m[r * p : (r + 1) * p, c * p : (c + 1) * p] = 0.0
            paint_floor(
                self.albedo,
                slice(r * p, (r + 1) * p),
                slice(c * p, (c + 1) * p),
                FLOOR_RGB,
                self.rng,
            )
        self.doorways.append(Doorway(region_a, region_b, tuple(cells)))

    def terrain(self, rect: Rect | None = None) -> np.ndarray:
        """Ground-truth classes of ``rect`` (default: the whole scene).

        With the kernels on, one compiled pass over the block's samples
        (:func:`~usarteam.scene.traversability.terrain_of_block`). The numpy reference: the
        generator asks for the same sub-scene's classes over and over, often with its
        heights unchanged since the last call (a victim placed, then the next one starts
        from there), so the last result is kept with a copy of the heights it came from and
        handed out again (a copy) while they are equal.
        """
        p = self.px_per_cell
        if _jit.enabled():  # one compiled pass over the block: cheaper than the comparison
            if rect is None:
                return terrain_of_block(
                    self.heightmap_m,
                    0,
                    0,
                    self.rows,
                    self.cols,
                    p,
                    self.thresholds,
                    self.cell_size_m / p,
                )
            return terrain_of_block(
                self.heightmap_m,
                rect.row0 * p,
                rect.col0 * p,
                rect.row1 - rect.row0,
                rect.col1 - rect.col0,
                p,
                self.thresholds,
                self.cell_size_m / p,
            )
        hm = self.heightmap_m if rect is None else self.heightmap_m[rect.px_slices(p)]
        last = self._last_terrain
        if last is not None and last[0] == rect and np.array_equal(last[1], hm):
            return last[2].copy()
        out = ground_truth_terrain(hm, p, self.thresholds, self.cell_size_m / p)
        self._last_terrain = (rect, hm.copy(), out.copy())
        return out

    def finish(
        self,
        name: str,
        starts: Sequence[Pose],
        seed: int | None,
        meta: dict,
        *,
        start_mask: np.ndarray | None = None,
        records: dict[str, Deferred] | None = None,
        terrain: np.ndarray | None = None,
        accessible: np.ndarray | None = None,
    ) -> Scene:
        """Derive terrain and accessibility and freeze the scene (``start_mask``: the start
        poses' cells as a ``bool [rows, cols]`` mask, if the caller has it; ``records``: any
        of ``subscenes``, ``doorways``, ``objects`` and ``distractors``, deferred, instead of
        the canvas's lists; ``terrain``: the ground-truth classes of the canvas as it stands,
        if the caller has them; ``accessible``: the traversable cells 4-connected to the
        starts' cells, if the caller has them (``terrain`` given too))."""
        if terrain is None:
            terrain = self.terrain()
        if accessible is None:
            if start_mask is None:
                seeds = np.zeros(terrain.shape, dtype=bool)
                for s in starts:
                    seeds[s.row, s.col] = True
            else:
                seeds = start_mask
            accessible = reachable_from(traversable(terrain), seeds)
        arrays = (self.heightmap_m, self.albedo, terrain, self.region, accessible)
        for a in arrays:
            a.setflags(write=False)
        given = records or {}
        return Scene(
            name=name,
            cell_size_m=self.cell_size_m,
            px_per_cell=self.px_per_cell,
            heightmap_m=self.heightmap_m,
            albedo=self.albedo,
            terrain=terrain,
            region=self.region,
            accessible=accessible,
            subscenes=given.get("subscenes") or tuple(self.subscenes),
            doorways=given.get("doorways") or tuple(self.doorways),
            objects=given.get("objects") or tuple(self.objects),
            victims=tuple(self.victims),
            distractors=given.get("distractors") or tuple(self.distractors),
            starts=tuple(starts),
            seed=seed,
            meta=meta,
        )
