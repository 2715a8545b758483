"""Scenario files (YAML), validated with pydantic, turned into scenes.

A file either refers to the generator::

    name: my-study
    seed: 7
    generator: {area_m2: 288, n_subscenes: 5, clutter: [0.6, 0.75], victims_per_subscene: [1, 4]}

or describes a scene explicitly, in cells of 0.5 m (rectangles are ``row0, col0, row1, col1``
with exclusive ends; everything outside the hall, the sub-scenes and the doorways is structural
wall)::

    name: small
    rows: 16
    cols: 24
    hall: {row0: 12, col0: 1, row1: 15, col1: 23}
    subscenes: [{row0: 1, col0: 1, row1: 11, col1: 14}, ...]
    doorways: [{row0: 11, col0: 5, row1: 12, col1: 7}, ...]
    objects: [{kind: climbable_pile, row0: 3, col0: 3, row1: 5, col1: 6, height_m: 0.25}, ...]
    victims: [{row: 8, col: 4, heading: E, covered_fraction: 0.3}, ...]
    distractors: [{row: 2, col: 9, kind: wood}, ...]
    starts: [{row: 13, col: 11, heading: N}, ...]

Any problem raises one :class:`ScenarioError` whose message is one line naming the file, the
field path and the value (cut short, control characters escaped; never the whole input).

Limits, checked before any work (a careful reader of untrusted files refuses early):

- the file: at most :data:`MAX_FILE_BYTES` bytes of UTF-8 YAML, read with a safe loader that
  refuses nesting deeper than :data:`MAX_YAML_DEPTH`, more than :data:`MAX_YAML_ALIASES`
  aliases, more than :data:`MAX_YAML_NODES` nodes with aliases expanded (a "billion laughs"
  file is refused in milliseconds) and duplicate keys in a mapping;
- every field strictly typed: no booleans for numbers, no strings for numbers, no NaN or
  infinity, seeds in ``0 .. 2**63 - 1``; ``name`` printable and at most 80 characters;
- sizes: ``rows`` and ``cols`` at most :data:`MAX_SIDE_CELLS`, ``rows * cols`` at most
  :data:`MAX_SCENE_CELLS`; a generator's ``area_m2`` at most :data:`MAX_AREA_M2`; at most
  :data:`MAX_SUBSCENES` sub-scenes, :data:`MAX_OBJECTS` objects, :data:`MAX_VICTIMS`
  victims, :data:`MAX_DISTRACTORS` distractors, :data:`MAX_STARTS` starts,
  :data:`MAX_DOORWAYS` doorways;
- no duplicates: two victims may not share a cell of their bodies, a distractor may not lie
  on a victim or on another distractor, two starts may not share a cell.
"""

from __future__ import annotations

import reprlib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from usarteam.scene.build import Canvas, Rect
from usarteam.scene.cells import CellClass, DistractorKind, Heading, ObjectKind
from usarteam.scene.errors import ScenarioError
from usarteam.scene.generator import generate_scene
from usarteam.scene.render import (
    render_distractor,
    render_object,
    render_victim,
    victim_cells,
)
from usarteam.scene.types import Distractor, Pose, RubbleObject, Scene, SubScene, Victim
from usarteam.scene.visibility import skin_visible

HeadingName = Literal["E", "NE", "N", "NW", "W", "SW", "S", "SE"]

MAX_FILE_BYTES = 1_000_000
"""Largest scenario file read (bytes)."""
MAX_YAML_DEPTH = 16
"""Deepest nesting of YAML collections (a scenario file needs 3)."""
MAX_YAML_ALIASES = 100
"""Most YAML aliases (``*name``) in one file."""
MAX_YAML_NODES = 100_000
"""Most YAML nodes in one file, counting every alias as the nodes it stands for."""
MAX_SIDE_CELLS = 200
"""Largest ``rows`` or ``cols`` of an explicit scene (100 m at 0.5 m cells)."""
MAX_SCENE_CELLS = 20_000
"""Largest ``rows * cols`` (5,000 m2; the largest built-in, study-20, has 4,730 cells)."""
MAX_AREA_M2 = 5_000.0
"""Largest ``generator.area_m2``."""
MAX_SUBSCENES = 100
"""Most sub-scenes (explicit ``subscenes`` or ``generator.n_subscenes``)."""
MAX_DOORWAYS = 400
"""Most doorways."""
MAX_OBJECTS = 2_000
"""Most rubble objects."""
MAX_VICTIMS = 500
"""Most victims."""
MAX_DISTRACTORS = 500
"""Most distractors."""
MAX_STARTS = 500
"""Most start poses."""
MAX_SEED = 2**63 - 1
"""Largest seed (seeds are non-negative)."""
_MAX_CELLS = 1_000_000  # coordinates: beyond the scene is reported against rows/cols


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class RectSpec(_Model):
    """A rectangle of cells, end-exclusive."""

    row0: int = Field(ge=0, le=_MAX_CELLS)
    col0: int = Field(ge=0, le=_MAX_CELLS)
    row1: int = Field(ge=0, le=_MAX_CELLS)
    col1: int = Field(ge=0, le=_MAX_CELLS)


class ObjectSpec(RectSpec):
    """A rubble object."""

    kind: Literal["climbable_pile", "non_climbable_pile", "wall", "furniture"]
    height_m: float = Field(gt=0.0, le=3.0)


class VictimSpec(_Model):
    """A victim: head on ``(row, col)``, body extending against ``heading``."""

    row: int = Field(ge=0, le=_MAX_CELLS)
    col: int = Field(ge=0, le=_MAX_CELLS)
    heading: HeadingName | int = "E"
    covered_fraction: float = Field(default=0.0, ge=0.0, le=0.6)


class DistractorSpec(_Model):
    """A skin-coloured object lying in a cell."""

    row: int = Field(ge=0, le=_MAX_CELLS)
    col: int = Field(ge=0, le=_MAX_CELLS)
    kind: Literal["wood", "cardboard"]


class StartSpec(_Model):
    """A robot start pose."""

    row: int = Field(ge=0, le=_MAX_CELLS)
    col: int = Field(ge=0, le=_MAX_CELLS)
    heading: HeadingName | int = "E"


class GeneratorSpec(_Model):
    """Arguments of :func:`usarteam.scene.generate_scene`."""

    area_m2: float = Field(gt=0.0, le=MAX_AREA_M2)
    n_subscenes: int = Field(ge=1, le=MAX_SUBSCENES)
    clutter: list[Annotated[float, Field(ge=0.0, lt=0.9)]] = Field(
        default=[0.60, 0.75], min_length=2, max_length=2
    )
    """``[lo, hi]`` fraction of each sub-scene covered by rubble."""
    victims_per_subscene: list[Annotated[int, Field(ge=0, le=6)]] = Field(
        default=[1, 4], min_length=2, max_length=2
    )
    """``[lo, hi]`` victims per sub-scene."""


class ScenarioFile(_Model):
    """The whole file: ``generator`` or the explicit fields (``rows`` ... ``starts``)."""

    name: str | None = Field(default=None, min_length=1, max_length=80)
    description: str | None = Field(default=None, max_length=4000)
    seed: int | None = Field(default=None, ge=0, le=MAX_SEED)
    generator: GeneratorSpec | None = None
    rows: int | None = Field(default=None, ge=3, le=MAX_SIDE_CELLS)
    cols: int | None = Field(default=None, ge=3, le=MAX_SIDE_CELLS)
    hall: RectSpec | None = None
    subscenes: list[RectSpec] | None = Field(default=None, max_length=MAX_SUBSCENES)
    doorways: list[RectSpec] | None = Field(default=None, max_length=MAX_DOORWAYS)
    objects: list[ObjectSpec] = Field(default=[], max_length=MAX_OBJECTS)
    victims: list[VictimSpec] = Field(default=[], max_length=MAX_VICTIMS)
    distractors: list[DistractorSpec] = Field(default=[], max_length=MAX_DISTRACTORS)
    starts: list[StartSpec] | None = Field(default=None, max_length=MAX_STARTS)

    @field_validator("name")
    @classmethod
    def _printable_name(cls, value: str | None) -> str | None:
        if value is not None and not value.isprintable():
            raise ValueError("must be printable text (no newlines or control characters)")
        return value

    @field_validator("description")
    @classmethod
    def _printable_description(cls, value: str | None) -> str | None:
        if value is not None and not value.replace("\n", " ").replace("\t", " ").isprintable():
            raise ValueError("must be printable text (control characters other than newline)")
        return value


_EXPLICIT_REQUIRED = ("rows", "cols", "hall", "subscenes", "doorways", "starts")
_EXPLICIT_FIELDS = (*_EXPLICIT_REQUIRED, "objects", "victims", "distractors")


def load_scene(path: str | Path, seed: int | None = None) -> Scene:
    """Load a scenario file.

    Args:
        path: A YAML file.
        seed: Overrides the file's ``seed`` (generator files: the layout; explicit files: the
            surface textures). Default: the file's seed, else 0.

    Raises:
        ScenarioError: One line naming the file, the field and the value.
    """
    path = Path(path)
    if seed is not None and (
        isinstance(seed, bool)
        or not isinstance(seed, int | np.integer)
        or not 0 <= seed <= MAX_SEED
    ):
        raise ScenarioError(f"{path}: seed {seed!r}: expected an integer in 0..2**63-1")
    spec = parse_scenario(path)
    s = int(seed) if seed is not None else (spec.seed if spec.seed is not None else 0)
    name = spec.name or (path.stem if path.stem.isprintable() else repr(path.stem)[1:-1])
    if spec.generator is not None:
        g = spec.generator
        try:
            scene = generate_scene(
                g.area_m2,
                g.n_subscenes,
                (g.clutter[0], g.clutter[1]),
                (g.victims_per_subscene[0], g.victims_per_subscene[1]),
                s,
                name=name,
            )
        except ValueError as exc:
            raise ScenarioError(f"{path}: generator: {exc}") from None
    else:
        scene = _build_explicit(path, spec, name, int(s))
    scene.meta["source"] = str(path)
    return scene


def parse_scenario(path: str | Path) -> ScenarioFile:
    """Read and validate a scenario file's structure (no semantic checks)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {_one_line(exc.strerror or str(exc))}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(
            f"{path}: larger than {MAX_FILE_BYTES:,} bytes; not a scenario file (limit "
            "MAX_FILE_BYTES)"
        )
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte {exc.start}: {raw[exc.start : exc.start + 1]!r})"
        ) from None
    try:
        data = yaml.load(text, Loader=_LimitedLoader)
    except _LimitError as exc:
        where = f":{exc.mark.line + 1}:{exc.mark.column + 1}" if exc.mark is not None else ""
        raise ScenarioError(f"{path}{where}: {exc.problem}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        raise ScenarioError(
            f"{path}{where}: YAML syntax error: {_one_line(str(exc.problem or exc))}"
        ) from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: YAML syntax error: {_one_line(str(exc))}") from None
    if data is None:
        raise ScenarioError(f"{path}: empty scenario file")
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{path}: the top level must be a mapping of fields, got {type(data).__name__}"
        )
    try:
        spec = ScenarioFile.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_format_validation(path, exc)) from None
    given = [f for f in _EXPLICIT_FIELDS if f in data]
    if spec.generator is not None and given:
        raise ScenarioError(
            f"{path}: {given[0]}: not allowed together with 'generator' (a file either uses "
            "the generator or describes the scene)"
        )
    if spec.generator is None:
        missing = [f for f in _EXPLICIT_REQUIRED if getattr(spec, f) is None]
        if missing:
            raise ScenarioError(
                f"{path}: {missing[0]}: missing (give 'generator', or all of "
                f"{', '.join(_EXPLICIT_REQUIRED)})"
            )
        cells = int(spec.rows) * int(spec.cols)  # type: ignore[arg-type]
        if cells > MAX_SCENE_CELLS:
            raise ScenarioError(
                f"{path}: rows x cols: {spec.rows} x {spec.cols} = {cells:,} cells, more than "
                f"{MAX_SCENE_CELLS:,} (limit MAX_SCENE_CELLS)"
            )
    else:
        lo, hi = spec.generator.clutter
        if lo > hi:
            raise ScenarioError(f"{path}: generator.clutter: [{lo}, {hi}]: lo must not exceed hi")
        vlo, vhi = spec.generator.victims_per_subscene
        if vlo > vhi:
            raise ScenarioError(
                f"{path}: generator.victims_per_subscene: [{vlo}, {vhi}]: lo must not exceed hi"
            )
    return spec


# --- the YAML loader ------------------------------------------------------------------------


class _LimitError(yaml.YAMLError):
    def __init__(self, problem: str, mark: Any) -> None:
        super().__init__(problem)
        self.problem = problem
        self.mark = mark


class _LimitedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with limits on depth, aliases and expanded size, and no
    duplicate mapping keys."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0
        self._expanded = 0
        self._weight: dict[int, int] = {}

    def _grow(self, n: int, mark: Any) -> None:
        self._expanded += n
        if self._expanded > MAX_YAML_NODES:
            raise _LimitError(
                f"more than {MAX_YAML_NODES:,} YAML nodes with aliases expanded (limit "
                "MAX_YAML_NODES); is this an alias bomb?",
                mark,
            )

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                raise _LimitError(
                    f"more than {MAX_YAML_ALIASES} YAML aliases (limit MAX_YAML_ALIASES)",
                    event.start_mark,
                )
            target = self.anchors.get(event.anchor)
            if target is not None:
                self._grow(self._weight.get(id(target), 1), event.start_mark)
            return super().compose_node(parent, index)
        event = self.peek_event()
        self._depth += 1
        if self._depth > MAX_YAML_DEPTH:
            raise _LimitError(
                f"YAML nested deeper than {MAX_YAML_DEPTH} levels (limit MAX_YAML_DEPTH)",
                event.start_mark,
            )
        before = self._expanded
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        self._grow(1, event.start_mark)
        self._weight[id(node)] = self._expanded - before
        return node

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=deep)
                try:
                    duplicate = key in seen
                except TypeError:
                    continue  # unhashable: the base class reports it
                if duplicate:
                    raise _LimitError(
                        f"duplicate key {_short(key)} in a mapping", key_node.start_mark
                    )
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


# --- error formatting -----------------------------------------------------------------------


def _one_line(text: str, limit: int = 160) -> str:
    text = " ".join(text.split())
    if not text.isprintable():
        text = repr(text)[1:-1]
    return text if len(text) <= limit else text[: limit - 3] + "..."


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict = 3, 4, 4
_REPR.maxstring = _REPR.maxother = 40


def _short(value: Any, limit: int = 60) -> str:
    """A value for a message: bounded work and length whatever its size."""
    return _one_line(_REPR.repr(value), limit)


def _loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _format_validation(path: Path, exc: ValidationError) -> str:
    errors = exc.errors(include_url=False)
    e = errors[0]
    # Literal-or-int unions report one error per branch; the tag names the branch.
    loc = tuple(
        p for p in e["loc"] if not (isinstance(p, str) and p.startswith(("literal[", "int")))
    )
    where = _loc(loc)
    more = f" (and {len(errors) - 1} more problems)" if len(errors) > 1 else ""
    if e["type"] == "missing":
        return f"{path}: {where}: missing (required field){more}"
    if e["type"] == "extra_forbidden":
        return f"{path}: {where}: unknown field{more}"
    value = _short(e.get("input"))
    return f"{path}: {where}: {value}: {_one_line(e['msg'])}{more}"


# --- explicit scenes ------------------------------------------------------------------------


def _heading(value: str | int, path: Path, where: str) -> int:
    if isinstance(value, str):
        return int(Heading[value])
    if not 0 <= value <= 7:
        raise ScenarioError(f"{path}: {where}: {value} is not a heading (0-7 or E, NE, ... SE)")
    return int(value)


def _check_rect(path: Path, where: str, r: RectSpec, rows: int, cols: int) -> Rect:
    for field_name, value, limit, axis in (
        ("row0", r.row0, rows - 1, "rows"),
        ("col0", r.col0, cols - 1, "cols"),
        ("row1", r.row1, rows, "rows"),
        ("col1", r.col1, cols, "cols"),
    ):
        if value > limit:
            size = rows if axis == "rows" else cols
            raise ScenarioError(
                f"{path}: {where}.{field_name}: {value} is outside the scene ({axis}={size})"
            )
    if r.row1 <= r.row0:
        raise ScenarioError(f"{path}: {where}.row1: {r.row1} must be greater than row0={r.row0}")
    if r.col1 <= r.col0:
        raise ScenarioError(f"{path}: {where}.col1: {r.col1} must be greater than col0={r.col0}")
    return Rect(r.row0, r.col0, r.row1, r.col1)


def _apart(a: Rect, b: Rect) -> bool:
    """True if at least one cell of wall separates ``a`` and ``b``."""
    return a.row1 < b.row0 or b.row1 < a.row0 or a.col1 < b.col0 or b.col1 < a.col0


def _rect_str(r: Rect) -> str:
    return f"[{r.row0}, {r.col0}, {r.row1}, {r.col1}]"


def _check_cell(path: Path, where: str, row: int, col: int, rows: int, cols: int) -> None:
    if row >= rows:
        raise ScenarioError(f"{path}: {where}.row: {row} is outside the scene (rows={rows})")
    if col >= cols:
        raise ScenarioError(f"{path}: {where}.col: {col} is outside the scene (cols={cols})")


def _build_explicit(path: Path, spec: ScenarioFile, name: str, seed: int) -> Scene:
    rows, cols = int(spec.rows), int(spec.cols)  # type: ignore[arg-type]
    if spec.hall is None or spec.subscenes is None:  # parse_scenario guarantees both
        raise ScenarioError(f"{path}: hall/subscenes: missing")
    hall = _check_rect(path, "hall", spec.hall, rows, cols)
    subs = [
        _check_rect(path, f"subscenes[{i}]", r, rows, cols) for i, r in enumerate(spec.subscenes)
    ]
    if not subs:
        raise ScenarioError(f"{path}: subscenes: [] must list at least one sub-scene")
    regions = [*subs, hall]
    names = [f"subscenes[{i}]" for i in range(len(subs))] + ["hall"]
    for i, a in enumerate(regions):
        for j in range(i):
            b = regions[j]
            if not _apart(a, b):
                raise ScenarioError(
                    f"{path}: {names[i]}: {_rect_str(a)} overlaps or touches {names[j]} "
                    f"{_rect_str(b)}; leave a wall of at least one cell between regions"
                )
    hall_id = len(subs)
    region = np.full((rows, cols), -1, dtype=np.int16)
    for i, r in enumerate(regions):
        region[r.slices] = i
    rng = np.random.default_rng(seed)
    canvas = Canvas(rows, cols, rng)
    for i, r in enumerate(subs):
        canvas.carve_region(r, i)
        canvas.subscenes.append(SubScene(i, r.row0, r.col0, r.row1, r.col1))
    canvas.carve_region(hall, hall_id, hall=True)

    for k, d in enumerate(spec.doorways or []):
        where = f"doorways[{k}]"
        dr = _check_rect(path, where, d, rows, cols)
        if (region[dr.slices] != -1).any():
            raise ScenarioError(
                f"{path}: {where}: {_rect_str(dr)} is not in a wall (a doorway is a gap in the "
                "wall between two regions)"
            )
        touched: set[int] = set()
        cells = [(r, c) for r in range(dr.row0, dr.row1) for c in range(dr.col0, dr.col1)]
        for r, c in cells:
            for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if 0 <= rr < rows and 0 <= cc < cols and region[rr, cc] >= 0:
                    touched.add(int(region[rr, cc]))
        if len(touched) != 2:
            found = ", ".join(names[t] for t in sorted(touched)) or "none"
            raise ScenarioError(
                f"{path}: {where}: {_rect_str(dr)} touches {len(touched)} regions ({found}); "
                "a doorway must join exactly two"
            )
        a, b = sorted(touched)  # the hall has the largest id, so ``a`` is a sub-scene
        canvas.cut_doorway(cells, a, b)
    _check_region_graph(path, canvas, names, hall_id)

    for k, o in enumerate(spec.objects):
        where = f"objects[{k}]"
        orect = _check_rect(path, where, o, rows, cols)
        ids = np.unique(region[orect.slices])
        if ids.size != 1 or ids[0] < 0:
            raise ScenarioError(
                f"{path}: {where}: {_rect_str(orect)} is not inside one sub-scene or the hall"
            )
        obj = RubbleObject(
            ObjectKind[o.kind.upper()], o.row0, o.col0, o.row1, o.col1, float(o.height_m)
        )
        canvas.objects.append(obj)
        render_object(canvas.heightmap_m, canvas.albedo, obj, canvas.px_per_cell, rng)

    skins: list[np.ndarray] = []
    body_of: dict[tuple[int, int], str] = {}
    for k, v in enumerate(spec.victims):
        where = f"victims[{k}]"
        _check_cell(path, where, v.row, v.col, rows, cols)
        heading = _heading(v.heading, path, f"{where}.heading")
        sub = int(region[v.row, v.col])
        if not 0 <= sub < hall_id:
            raise ScenarioError(
                f"{path}: {where}: cell ({v.row}, {v.col}) is not inside a sub-scene"
            )
        victim = Victim(v.row, v.col, float(v.covered_fraction), heading, sub)
        _, (fr, fc) = victim_cells(victim)
        if not (0 <= fr < rows and 0 <= fc < cols) or region[fr, fc] != sub:
            raise ScenarioError(
                f"{path}: {where}.heading: {v.heading}: the body's feet cell ({fr}, {fc}) is "
                f"outside sub-scene {sub} (the body lies against the heading)"
            )
        for cell in victim_cells(victim):
            if cell in body_of:
                raise ScenarioError(
                    f"{path}: {where}: cell {cell} is already taken by {body_of[cell]}'s body "
                    "(victims may not overlap)"
                )
        for cell in victim_cells(victim):
            body_of[cell] = where
        canvas.victims.append(victim)
        skins.append(
            render_victim(canvas.heightmap_m, canvas.albedo, victim, canvas.px_per_cell, rng)
        )

    for k, d in enumerate(spec.distractors):
        where = f"distractors[{k}]"
        _check_cell(path, where, d.row, d.col, rows, cols)
        sub = int(region[d.row, d.col])
        if not 0 <= sub < hall_id:
            raise ScenarioError(
                f"{path}: {where}: cell ({d.row}, {d.col}) is not inside a sub-scene"
            )
        if (d.row, d.col) in body_of:
            raise ScenarioError(
                f"{path}: {where}: cell ({d.row}, {d.col}) is already taken by "
                f"{body_of[(d.row, d.col)]} (one thing per cell)"
            )
        body_of[(d.row, d.col)] = where
        dist = Distractor(d.row, d.col, DistractorKind[d.kind.upper()], sub)
        canvas.distractors.append(dist)
        render_distractor(canvas.heightmap_m, canvas.albedo, dist, canvas.px_per_cell, rng)

    starts: list[Pose] = []
    seen: set[tuple[int, int]] = set()
    for k, s in enumerate(spec.starts or []):
        where = f"starts[{k}]"
        _check_cell(path, where, s.row, s.col, rows, cols)
        if region[s.row, s.col] < 0:
            raise ScenarioError(
                f"{path}: {where}: cell ({s.row}, {s.col}) is in a wall, not in the hall or a "
                "sub-scene"
            )
        if (s.row, s.col) in seen:
            raise ScenarioError(f"{path}: {where}: cell ({s.row}, {s.col}) is used twice")
        seen.add((s.row, s.col))
        starts.append(Pose(s.row, s.col, _heading(s.heading, path, f"{where}.heading")))
    if not starts:
        raise ScenarioError(f"{path}: starts: [] must list at least one start pose")

    scene = canvas.finish(name, starts, seed, {"explicit": True})
    for k, s in enumerate(starts):
        cls = CellClass(int(scene.terrain[s.row, s.col]))
        if cls not in (CellClass.OPEN, CellClass.CLIMBABLE):
            raise ScenarioError(
                f"{path}: starts[{k}]: cell ({s.row}, {s.col}) is {cls.name}; a robot must start "
                "on open or climbable ground"
            )
    for k, (v, skin) in enumerate(zip(scene.victims, skins, strict=True)):
        where = f"victims[{k}]"
        body = victim_cells(v)
        nbrs = [
            (r + dr, c + dc)
            for r, c in body
            for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0))
            if (r + dr, c + dc) not in body
        ]
        if not any(0 <= r < rows and 0 <= c < cols and scene.accessible[r, c] for r, c in nbrs):
            raise ScenarioError(
                f"{path}: {where}: ({v.row}, {v.col}) has no accessible neighbour (it cannot be "
                "reached from the starts)"
            )
        if not skin_visible(
            scene.heightmap_m, scene.px_per_cell, scene.cell_size_m, scene.accessible, skin
        ):
            raise ScenarioError(
                f"{path}: {where}: ({v.row}, {v.col}) is not visible from any accessible cell "
                "within 3 m (camera 0.4 m above the ground)"
            )
    return scene


def _check_region_graph(path: Path, canvas: Canvas, names: list[str], hall_id: int) -> None:
    """Every sub-scene has a doorway and all regions are joined to the hall."""
    links: dict[int, set[int]] = {i: set() for i in range(hall_id + 1)}
    for d in canvas.doorways:
        links[d.region_a].add(d.region_b)
        links[d.region_b].add(d.region_a)
    for i in range(hall_id):
        if not links[i]:
            raise ScenarioError(f"{path}: {names[i]}: has no doorway")
    joined = {hall_id}
    todo = [hall_id]
    while todo:
        for nxt in links[todo.pop()] - joined:
            joined.add(nxt)
            todo.append(nxt)
    for i in range(hall_id):
        if i not in joined:
            raise ScenarioError(f"{path}: {names[i]}: is not joined to the hall through doorways")
