"""Scenes: the frozen 2.5D world a mission runs in.

Build one with :func:`generate_scene` (procedural), :func:`load_scene` (a YAML scenario file),
:func:`builtin_scene` (a named built-in) or :func:`resolve_scene` (name or path).

Conventions every consumer relies on:

* Cells are 0.5 m, the heightmap has 5 samples per cell side (0.1 m), ``float32``, floor at
  ``z = 0``; ``albedo`` is ``uint8`` RGB at the same resolution.
* The scene is framed by one-cell structural walls (``region == -1``, 2 m high,
  NON_CLIMBABLE). Generated scenes: a start hall (``region == len(subscenes)``, no clutter)
  spans the scene between a row of sub-scenes above and one below; every sub-scene has a
  2-cell doorway into the hall, some also one into a neighbour. Doorway cells carry the id of
  the sub-scene they open.
* ``terrain`` comes only from the heightmap (:func:`ground_truth_terrain`): per-cell plane fit,
  slope, residual step (max - min residual), mean height, then :func:`classify_surface`.
* ``accessible``: traversable (OPEN / CLIMBABLE) cells 4-connected to the starts. Robots move
  to 8 neighbours but a diagonal move needs both orthogonal neighbours traversable, which
  reaches exactly the 4-connected component.
* Victims lie on two cells, head on ``(row, col)``, feet on ``(row, col) - HEADING_DELTAS[h]``
  (see :func:`usarteam.scene.render.victim_cells`); their cells are NON_CLIMBABLE (a robot
  does not drive over a person) but always have an accessible 4-neighbour, and their skin is
  visible from an accessible cell (camera 0.4 m, within 3 m). Distractor cells stay OPEN.
* ``starts``: generated scenes list every hall cell, nearest the hall centre first (at least
  ``max(20, 5 * n_subscenes)``: 81 in study-5, 432 in study-20); a team of ``n`` uses the
  first ``n``.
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
