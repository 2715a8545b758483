"""The scene: a 2.5D USAR environment as plain, frozen data.

Grids are numpy arrays indexed ``[row, col]``. Map cells are ``cell_size_m`` (0.5 m, one robot
footprint); the heightmap has ``px_per_cell`` samples per cell side (0.1 m resolution). World
coordinates: ``x_m`` grows with ``col`` (east), ``y_m`` grows with ``row`` (south); a cell
``(r, c)`` spans ``x in [c, c+1) * cell_size_m``, ``y in [r, r+1) * cell_size_m``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from usarteam.scene.cells import DistractorKind, ObjectKind


@dataclass(frozen=True)
class Pose:
    """A robot pose on the cell grid."""

    row: int
    col: int
    heading: int
    """One of 8 headings, see :class:`usarteam.scene.cells.Heading`."""


@dataclass(frozen=True)
class SubScene:
    """An isolated rectangular region of the scene, joined to others by doorways."""

    index: int
    """Index ``i`` of the sub-scene (``SSS_i``); equals its value in ``Scene.region``."""
    row0: int
    col0: int
    row1: int
    """Exclusive end row."""
    col1: int
    """Exclusive end col."""

    @property
    def shape(self) -> tuple[int, int]:
        return (self.row1 - self.row0, self.col1 - self.col0)

    @property
    def slices(self) -> tuple[slice, slice]:
        """``(rows, cols)`` slices of the sub-scene's bounding box in scene grids."""
        return (slice(self.row0, self.row1), slice(self.col0, self.col1))


@dataclass(frozen=True)
class Doorway:
    """A gap in a structural wall joining two regions."""

    region_a: int
    region_b: int
    cells: tuple[tuple[int, int], ...]
    """The ``(row, col)`` cells of the gap."""


@dataclass(frozen=True)
class RubbleObject:
    """One rubble object as placed by the generator or a scenario file."""

    kind: ObjectKind
    row0: int
    col0: int
    row1: int
    """Exclusive."""
    col1: int
    """Exclusive."""
    height_m: float
    """Peak (piles) or top (furniture, walls) height above the floor."""


@dataclass(frozen=True)
class Victim:
    """A victim lying on the floor, partly covered by rubble."""

    row: int
    col: int
    covered_fraction: float
    """Fraction of the victim's skin area hidden under debris, in [0, 1)."""
    heading: int = 0
    """Orientation of the body (one of 8 headings)."""
    subscene: int = -1
    """Index of the sub-scene the victim lies in."""


@dataclass(frozen=True)
class Distractor:
    """A skin-coloured object (wood, cardboard) that is not a victim."""

    row: int
    col: int
    kind: DistractorKind
    subscene: int = -1


class Deferred:
    """A field value to be built on first read: ``build()`` returns it (see
    :class:`DeferredField`). The generator hands its sub-scenes, doorways, rubble objects
    and distractors to :class:`Scene` so (a reset that never reads them never builds them),
    the world its padded albedo to :class:`~usarteam.world.sensors.PaddedHeights` (only the
    camera reads it)."""

    __slots__ = ("build",)

    def __init__(self, build: Callable[[], Any]) -> None:
        self.build = build

    def __reduce__(self) -> tuple:
        return (Deferred, (self.build,))


class DeferredField:
    """A field of a frozen dataclass that may be given as a :class:`Deferred`: read, it is
    always the value (``convert(build())``, built once on first read, then kept); the
    dataclass's ``__init__`` stores through it, assignment afterwards raises
    ``FrozenInstanceError`` as for any field. The field has no default value."""

    def __init__(self, convert: Callable[[Any], Any] | None = None) -> None:
        self.convert = convert

    def __set_name__(self, owner: type, name: str) -> None:
        self.key = f"_{name}_deferred"

    def __get__(self, instance: object, owner: type | None = None) -> Any:
        if instance is None:  # on the class: no default value (dataclasses asks this way)
            raise AttributeError(self.key)
        d = instance.__dict__
        value = d[self.key]
        if type(value) is Deferred:
            value = value.build()
            if self.convert is not None:
                value = self.convert(value)
            d[self.key] = value
        return value

    def __set__(self, instance: object, value: Any) -> None:
        instance.__dict__[self.key] = value


@dataclass(frozen=True, eq=False)
class Scene:
    """A complete scene, ready for the world to simulate.

    Build one with :func:`usarteam.scene.generate_scene`, :func:`usarteam.scene.load_scene`
    or :func:`usarteam.scene.builtin_scene`; all derived grids are consistent with each other.
    """

    name: str
    cell_size_m: float
    px_per_cell: int
    heightmap_m: np.ndarray
    """``float32 [rows * px_per_cell, cols * px_per_cell]``: surface height above the floor."""
    albedo: np.ndarray
    """``uint8 [rows * px_per_cell, cols * px_per_cell, 3]``: RGB surface colour for the camera."""
    terrain: np.ndarray
    """``uint8 [rows, cols]``: ground-truth :class:`CellClass` (OPEN, CLIMBABLE, NON_CLIMBABLE)."""
    region: np.ndarray
    """``int16 [rows, cols]``: sub-scene index of each cell; ``-1`` for structural walls and
    cells outside every sub-scene; ``len(subscenes)`` for the start hall (see ``hall_region``).
    Doorway cells carry the id of the sub-scene they open (``Doorway.region_a``)."""
    accessible: np.ndarray
    """``bool [rows, cols]``: traversable and reachable from the start poses (ground truth)."""
    subscenes: tuple[SubScene, ...] = DeferredField(tuple)  # type: ignore[assignment]
    """The sub-scenes (a tuple; a generated scene builds it on first read)."""
    doorways: tuple[Doorway, ...] = DeferredField(tuple)  # type: ignore[assignment]
    """The doorways (a tuple; a generated scene builds it on first read)."""
    objects: tuple[RubbleObject, ...] = DeferredField(tuple)  # type: ignore[assignment]
    """The rubble objects (a tuple; a generated scene builds it on first read)."""
    victims: tuple[Victim, ...]
    distractors: tuple[Distractor, ...] = DeferredField(tuple)  # type: ignore[assignment]
    """The distractors (a tuple; a generated scene builds it on first read)."""
    starts: tuple[Pose, ...]
    """Robot start poses; a team of ``n`` robots uses the first ``n`` of them."""
    seed: int | None = None
    meta: dict = field(default_factory=dict)
    """Free-form provenance (generator arguments, source file)."""

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the cell grid."""
        return (int(self.terrain.shape[0]), int(self.terrain.shape[1]))

    @property
    def hall_region(self) -> int:
        """Region id of the start hall (the corridor the robots start in)."""
        return len(self.subscenes)

    @property
    def area_m2(self) -> float:
        rows, cols = self.shape
        return rows * cols * self.cell_size_m**2

    def cell_center_m(self, row: int, col: int) -> tuple[float, float]:
        """World ``(x_m, y_m)`` of the centre of cell ``(row, col)``."""
        return ((col + 0.5) * self.cell_size_m, (row + 0.5) * self.cell_size_m)
