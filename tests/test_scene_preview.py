"""The scene preview picture."""

from __future__ import annotations

import numpy as np

from usarteam.scene import CellClass, builtin_scene, scene_preview_rgb
from usarteam.scene.preview import PREVIEW_COLOURS


def test_preview_shows_classes_walls_doorways_victims_and_starts() -> None:
    scene = builtin_scene("cluttered-96")
    img = scene_preview_rgb(scene, px_per_cell=4, shade=False)
    rows, cols = scene.shape
    assert img.shape == (rows * 4, cols * 4, 3) and img.dtype == np.uint8

    def colour_at(r: int, c: int) -> tuple[int, ...]:
        return tuple(int(v) for v in img[r * 4, c * 4])

    assert colour_at(0, 0) == PREVIEW_COLOURS["wall"]
    r, c = scene.doorways[0].cells[0]
    assert colour_at(r, c) == PREVIEW_COLOURS["doorway"]
    v = scene.victims[0]
    assert colour_at(v.row, v.col) == PREVIEW_COLOURS["victim"]
    s = scene.starts[0]
    assert tuple(int(x) for x in img[s.row * 4 + 1, s.col * 4 + 1]) == PREVIEW_COLOURS["start"]
    for cls, key in (
        (CellClass.CLIMBABLE, "climbable"),
        (CellClass.NON_CLIMBABLE, "non_climbable"),
    ):
        inside = (scene.terrain == cls) & (scene.region >= 0)
        rr, cc = np.argwhere(inside)[0]
        assert colour_at(int(rr), int(cc)) in (PREVIEW_COLOURS[key], PREVIEW_COLOURS["victim"])
