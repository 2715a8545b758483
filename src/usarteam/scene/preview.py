"""A top-down picture of a scene (numpy only; the CLI saves it with matplotlib)."""

from __future__ import annotations

import numpy as np

from usarteam.scene.cells import CellClass, DistractorKind
from usarteam.scene.render import victim_footprint_cells
from usarteam.scene.types import Scene

PREVIEW_COLOURS: dict[str, tuple[int, int, int]] = {
    "open": (235, 235, 228),
    "climbable": (150, 190, 120),
    "non_climbable": (90, 90, 96),
    "wall": (30, 30, 34),
    "doorway": (90, 160, 230),
    "inaccessible": (205, 160, 160),
    "victim": (220, 30, 30),
    "wood": (200, 130, 40),
    "cardboard": (230, 190, 80),
    "start": (40, 90, 220),
}
"""Colour of each element in :func:`scene_preview_rgb`."""


def scene_preview_rgb(scene: Scene, px_per_cell: int = 4, shade: bool = True) -> np.ndarray:
    """Colour the cells of ``scene`` by what they are.

    Terrain classes (open, climbable, non-climbable), structural walls, doorways, traversable
    cells that are not accessible, victims (both body cells), distractors and start cells
    (only the first 20, as a dot in the cell). With ``shade``, climbable and non-climbable
    cells get darker with their mean height.

    Args:
        scene: The scene.
        px_per_cell: Image pixels per cell side.
        shade: Shade obstacle cells by height.

    Returns:
        ``uint8 [rows * px_per_cell, cols * px_per_cell, 3]``.
    """
    c = PREVIEW_COLOURS
    rows, cols = scene.shape
    img = np.zeros((rows, cols, 3), dtype=np.float64)
    t = scene.terrain
    img[t == CellClass.OPEN] = c["open"]
    img[t == CellClass.CLIMBABLE] = c["climbable"]
    img[t == CellClass.NON_CLIMBABLE] = c["non_climbable"]
    if shade:
        p = scene.px_per_cell
        mean_h = scene.heightmap_m.reshape(rows, p, cols, p).mean(axis=(1, 3))
        factor = np.clip(1.0 - 0.35 * np.clip(mean_h, 0.0, 1.5) / 1.5, 0.6, 1.0)
        obst = t != CellClass.OPEN
        img[obst] *= factor[obst][:, None]
    trav = (t == CellClass.OPEN) | (t == CellClass.CLIMBABLE)
    img[trav & ~scene.accessible] = c["inaccessible"]
    img[scene.region < 0] = c["wall"]
    for door in scene.doorways:
        for r, cc in door.cells:
            img[r, cc] = c["doorway"]
    for d in scene.distractors:
        img[d.row, d.col] = c["wood"] if d.kind == DistractorKind.WOOD else c["cardboard"]
    for v in scene.victims:
        for r, cc in victim_footprint_cells(v):
            if 0 <= r < rows and 0 <= cc < cols and t[r, cc] == CellClass.NON_CLIMBABLE:
                img[r, cc] = c["victim"]
        img[v.row, v.col] = c["victim"]
    out = np.repeat(np.repeat(img.astype(np.uint8), px_per_cell, axis=0), px_per_cell, axis=1)
    k = max(1, px_per_cell // 2)
    o = (px_per_cell - k) // 2
    for s in scene.starts[:20]:
        y, x = s.row * px_per_cell + o, s.col * px_per_cell + o
        out[y : y + k, x : x + k] = c["start"]
    return out
