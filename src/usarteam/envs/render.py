"""The map picture of the envs' ``render_mode="rgb_array"``: numpy only, no matplotlib."""

from __future__ import annotations

import numpy as np

from usarteam.scene.cells import HEADING_DELTAS, CellClass

CLASS_RGB: np.ndarray = np.zeros((len(CellClass), 3), dtype=np.uint8)
"""``uint8 [5, 3]`` colour of each :class:`CellClass` in the map picture."""
CLASS_RGB[CellClass.UNKNOWN] = (40, 40, 48)
CLASS_RGB[CellClass.OPEN] = (215, 215, 205)
CLASS_RGB[CellClass.CLIMBABLE] = (205, 170, 95)
CLASS_RGB[CellClass.NON_CLIMBABLE] = (95, 70, 55)
CLASS_RGB[CellClass.VICTIM] = (220, 40, 40)

VISITED_RGB = np.array((150, 195, 235), dtype=np.uint8)
"""Colour of open cells a robot has stood on (its trail)."""
FRONTIER_RGB = np.array((90, 200, 120), dtype=np.uint8)
"""Colour of the frontier cells the explorers drive to."""
ROBOT_RGB = np.array((30, 90, 220), dtype=np.uint8)
"""Colour of a robot's body."""
HEADING_RGB = np.array((255, 255, 255), dtype=np.uint8)
"""Colour of the tick that shows a robot's heading."""


def map_picture(
    merged: np.ndarray,
    visited: np.ndarray,
    frontier: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    headings: np.ndarray,
    scale_px: int = 8,
) -> np.ndarray:
    """Draw a merged class grid with trails, frontiers and robots.

    Args:
        merged: ``uint8 [H, W]`` merged :class:`CellClass` grid.
        visited: ``bool [H, W]`` cells any robot has stood on (drawn light blue where open).
        frontier: ``bool [H, W]`` frontier cells (green).
        rows: ``int [n]`` robot rows.
        cols: ``int [n]`` robot cols.
        headings: ``int [n]`` robot headings (0..7).
        scale_px: Side of one cell in pixels (at least 3, so that a heading tick fits).

    Returns:
        ``uint8 [H * scale_px, W * scale_px, 3]``.

    Raises:
        ValueError: ``scale_px`` below 3 or grids of different shapes.
    """
    if int(scale_px) != scale_px or scale_px < 3:
        raise ValueError(f"scale_px must be an int >= 3, got {scale_px!r}")
    merged = np.asarray(merged)
    if visited.shape != merged.shape or frontier.shape != merged.shape:
        raise ValueError(
            f"grids must share one shape, got merged {merged.shape}, visited {visited.shape}, "
            f"frontier {frontier.shape}"
        )
    cells = CLASS_RGB[np.minimum(merged, len(CellClass) - 1)]
    cells[visited & (merged == CellClass.OPEN)] = VISITED_RGB
    cells[frontier] = FRONTIER_RGB
    s = int(scale_px)
    img = np.repeat(np.repeat(cells, s, axis=0), s, axis=1)
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    headings = np.asarray(headings, dtype=np.int64)
    margin = max(1, s // 6)
    centre = s // 2
    reach = max(1, s // 2 - margin)
    for r, c, h in zip(rows, cols, headings, strict=True):
        y0, x0 = int(r) * s, int(c) * s
        img[y0 + margin : y0 + s - margin, x0 + margin : x0 + s - margin] = ROBOT_RGB
        dr, dc = int(HEADING_DELTAS[int(h), 0]), int(HEADING_DELTAS[int(h), 1])
        for k in range(reach + 1):
            img[y0 + centre + dr * k, x0 + centre + dc * k] = HEADING_RGB
    return img
