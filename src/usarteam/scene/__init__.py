"""Scenes: the frozen 2.5D world a mission runs in.

Build one with :func:`generate_scene` (procedural), :func:`load_scene` (a YAML scenario file),
:func:`builtin_scene` (a named built-in) or :func:`resolve_scene` (name or path).
"""

from usarteam.scene.builtins import BUILTIN_SCENES, builtin_scene, resolve_scene
from usarteam.scene.cells import HEADING_DELTAS, CellClass, DistractorKind, Heading, ObjectKind
from usarteam.scene.errors import ScenarioError
from usarteam.scene.generator import generate_scene
from usarteam.scene.preview import scene_preview_rgb
from usarteam.scene.scenario import load_scene
from usarteam.scene.traversability import (
    DEFAULT_THRESHOLDS,
    TerrainThresholds,
    classify_surface,
    ground_truth_terrain,
)
from usarteam.scene.types import (
    Distractor,
    Doorway,
    Pose,
    RubbleObject,
    Scene,
    SubScene,
    Victim,
)

__all__ = [
    "BUILTIN_SCENES",
    "DEFAULT_THRESHOLDS",
    "HEADING_DELTAS",
    "CellClass",
    "Distractor",
    "DistractorKind",
    "Doorway",
    "Heading",
    "ObjectKind",
    "Pose",
    "RubbleObject",
    "ScenarioError",
    "Scene",
    "SubScene",
    "TerrainThresholds",
    "Victim",
    "builtin_scene",
    "classify_surface",
    "generate_scene",
    "ground_truth_terrain",
    "load_scene",
    "resolve_scene",
    "scene_preview_rgb",
]
