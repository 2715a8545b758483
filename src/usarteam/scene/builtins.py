"""Named built-in scenes: the paper's study scenes, its highly cluttered scene, a default."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from usarteam.scene.errors import ScenarioError
from usarteam.scene.generator import (
    DEFAULT_LAYOUT,
    HIGHLY_CLUTTERED_LAYOUT,
    LayoutConfig,
    generate_scene,
)
from usarteam.scene.types import Scene


@dataclass(frozen=True)
class BuiltinSpec:
    """Generator arguments of one built-in scene."""

    area_m2: float
    """Total area including the start hall and the walls."""
    n_subscenes: int
    """Number of sub-scenes (32-80 m2 each)."""
    clutter: tuple[float, float]
    """Range of the fraction of each sub-scene covered by rubble."""
    victims_per_subscene: tuple[int, int]
    """Range of victims per sub-scene."""
    default_seed: int
    """Seed used when none is given."""
    description: str
    """One line for listings."""
    layout: LayoutConfig = field(default=DEFAULT_LAYOUT)
    """Layout and furnishing knobs of the generator."""


_STUDY_CLUTTER = (0.60, 0.75)

BUILTIN_SPECS: dict[str, BuiltinSpec] = {
    "study-5": BuiltinSpec(288, 5, _STUDY_CLUTTER, (1, 4), 5, "paper's 5-robot scene, 288 m2"),
    "study-10": BuiltinSpec(544, 10, _STUDY_CLUTTER, (1, 4), 10, "paper's 10-robot scene, 544 m2"),
    "study-15": BuiltinSpec(944, 15, _STUDY_CLUTTER, (1, 4), 15, "paper's 15-robot scene, 944 m2"),
    "study-20": BuiltinSpec(
        1184, 20, _STUDY_CLUTTER, (1, 4), 20, "paper's 20-robot scene, 1184 m2"
    ),
    "cluttered-96": BuiltinSpec(
        96,
        2,
        (0.70, 0.75),
        (1, 4),
        96,
        "paper's Table 3 highly cluttered scene, 96 m2 (ridges, dead ends, narrow passages)",
        HIGHLY_CLUTTERED_LAYOUT,
    ),
}
BUILTIN_SPECS["default"] = BuiltinSpec(
    **{**BUILTIN_SPECS["study-5"].__dict__, "description": "demo scene (= study-5), 288 m2"}
)

BUILTIN_SCENES: tuple[str, ...] = tuple(BUILTIN_SPECS)
"""Names accepted by :func:`builtin_scene`."""


def builtin_scene(name: str, seed: int | None = None) -> Scene:
    """Generate a built-in scene.

    Args:
        name: One of :data:`BUILTIN_SCENES`.
        seed: ``None`` gives the built-in's fixed layout; any other seed a fresh layout of the
            same kind.

    Raises:
        ScenarioError: If ``name`` is unknown (the message lists the valid names).
    """
    spec = BUILTIN_SPECS.get(name)
    if spec is None:
        raise ScenarioError(
            f"unknown built-in scene {name!r}; valid names: {', '.join(BUILTIN_SCENES)}"
        )
    s = spec.default_seed if seed is None else int(seed)
    scene = generate_scene(
        spec.area_m2,
        spec.n_subscenes,
        spec.clutter,
        spec.victims_per_subscene,
        s,
        name=name,
        layout=spec.layout,
    )
    scene.meta["builtin"] = name
    return scene


def resolve_scene(name_or_path: str | Path, seed: int | None = None) -> Scene:
    """A built-in scene by name, or a scenario file by path.

    Raises:
        ScenarioError: For an unknown name that is not an existing file, or a bad file.
    """
    text = str(name_or_path)
    if text in BUILTIN_SPECS:
        return builtin_scene(text, seed)
    path = Path(text)
    if path.suffix.lower() in (".yaml", ".yml") or path.exists():
        from usarteam.scene.scenario import load_scene

        return load_scene(path, seed=seed)
    raise ScenarioError(
        f"{text!r} is neither a built-in scene ({', '.join(BUILTIN_SCENES)}) nor a scenario file"
    )
