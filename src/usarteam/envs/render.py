"""What the envs draw: the ``rgb_array`` frame (numpy, with a legend panel) and the
``"human"`` window (matplotlib).

The frame is the merged team map, ``scale_px`` pixels per cell, in the documented palette
(:data:`CLASS_RGB` and the colours below); each robot is a square in its own colour
(:data:`ROBOT_PALETTE`, cycling) with its id written on it and a white bar on its front
side; optionally the ground-truth victims are outlined in magenta. The legend panel on the
right names every colour (drawn once with matplotlib, then reused).
"""

from __future__ import annotations

import os
import sys
from functools import lru_cache
from typing import Any

import numpy as np

from usarteam.scene.cells import HEADING_DELTAS, CellClass

__all__ = [
    "CLASS_RGB",
    "FRONTIER_RGB",
    "HEADING_RGB",
    "ROBOT_PALETTE",
    "TRUE_VICTIM_RGB",
    "VISITED_RGB",
    "HumanWindow",
    "NoDisplayError",
    "check_display",
    "frame_with_legend",
    "legend_panel",
    "map_picture",
]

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
HEADING_RGB = np.array((255, 255, 255), dtype=np.uint8)
"""Colour of the bar on a robot's front side (its heading)."""
TRUE_VICTIM_RGB = np.array((255, 0, 255), dtype=np.uint8)
"""Outline of the cells a victim's body lies on (ground truth, ``render_victims=True``)."""
ROBOT_PALETTE: np.ndarray = np.array(
    [
        (31, 119, 180),
        (255, 127, 14),
        (148, 103, 189),
        (23, 190, 207),
        (227, 119, 194),
        (188, 189, 34),
        (0, 0, 128),
        (255, 255, 0),
        (128, 0, 0),
        (0, 0, 0),
    ],
    dtype=np.uint8,
)
"""``uint8 [10, 3]`` robot colours, chosen apart from the cell colours above; robot ``i``
gets ``ROBOT_PALETTE[i % 10]``, and its id is written on it."""

# 3x5 pixel digits, one row per string, "#" = ink.
_DIGITS = (
    ("###", "#.#", "#.#", "#.#", "###"),
    (".#.", "##.", ".#.", ".#.", "###"),
    ("###", "..#", "###", "#..", "###"),
    ("###", "..#", "###", "..#", "###"),
    ("#.#", "#.#", "###", "..#", "..#"),
    ("###", "#..", "###", "..#", "###"),
    ("###", "#..", "###", "#.#", "###"),
    ("###", "..#", ".#.", ".#.", ".#."),
    ("###", "#.#", "###", "#.#", "###"),
    ("###", "#.#", "###", "..#", "###"),
)
_GLYPHS = np.array([[[ch == "#" for ch in row] for row in d] for d in _DIGITS], dtype=bool)


def _label(text: str) -> np.ndarray:
    """``bool [5, 4 * len - 1]`` ink of a string of digits."""
    out = np.zeros((5, 4 * len(text) - 1), dtype=bool)
    for i, ch in enumerate(text):
        out[:, 4 * i : 4 * i + 3] = _GLYPHS[int(ch)]
    return out


def _ink_colour(rgb: np.ndarray) -> np.ndarray:
    """Black or white, whichever reads better on ``rgb``."""
    luma = 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]
    return np.array((0, 0, 0) if luma > 140 else (255, 255, 255), dtype=np.uint8)


def map_picture(
    merged: np.ndarray,
    visited: np.ndarray,
    frontier: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    headings: np.ndarray,
    scale_px: int = 12,
    *,
    victims: np.ndarray | None = None,
) -> np.ndarray:
    """Draw a merged class grid with trails, frontiers, robots and their ids.

    Args:
        merged: ``uint8 [H, W]`` merged :class:`CellClass` grid.
        visited: ``bool [H, W]`` cells any robot has stood on (drawn light blue where open).
        frontier: ``bool [H, W]`` frontier cells (green).
        rows: ``int [n]`` robot rows.
        cols: ``int [n]`` robot cols.
        headings: ``int [n]`` robot headings (0..7).
        scale_px: Side of one cell in pixels (at least 3; ids are written from 9 px up).
        victims: ``bool [H, W]`` cells to outline as ground-truth victims, or ``None``.

    Returns:
        ``uint8 [H * scale_px, W * scale_px, 3]``.

    Raises:
        ValueError: ``scale_px`` below 3 or grids of different shapes.
    """
    if isinstance(scale_px, bool) or int(scale_px) != scale_px or scale_px < 3:
        raise ValueError(f"scale_px must be an int >= 3, got {scale_px!r}")
    merged = np.asarray(merged)
    shapes = [visited.shape, frontier.shape] + ([] if victims is None else [victims.shape])
    if any(shape != merged.shape for shape in shapes):
        raise ValueError(
            f"grids must share one shape, got merged {merged.shape}, visited {visited.shape}, "
            f"frontier {frontier.shape}" + ("" if victims is None else f", victims {victims.shape}")
        )
    cells = CLASS_RGB[np.minimum(merged, len(CellClass) - 1)]
    cells[visited & (merged == CellClass.OPEN)] = VISITED_RGB
    cells[frontier] = FRONTIER_RGB
    s = int(scale_px)
    img = np.repeat(np.repeat(cells, s, axis=0), s, axis=1)
    if victims is not None and victims.any():
        t = max(1, s // 8)
        for r, c in zip(*np.nonzero(victims), strict=True):
            y0, x0 = int(r) * s, int(c) * s
            img[y0 : y0 + t, x0 : x0 + s] = TRUE_VICTIM_RGB
            img[y0 + s - t : y0 + s, x0 : x0 + s] = TRUE_VICTIM_RGB
            img[y0 : y0 + s, x0 : x0 + t] = TRUE_VICTIM_RGB
            img[y0 : y0 + s, x0 + s - t : x0 + s] = TRUE_VICTIM_RGB
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    headings = np.asarray(headings, dtype=np.int64)
    margin = max(0, s // 12)
    bar = max(1, s // 6)
    for i, (r, c, h) in enumerate(zip(rows, cols, headings, strict=True)):
        colour = ROBOT_PALETTE[i % len(ROBOT_PALETTE)]
        y0, x0 = int(r) * s + margin, int(c) * s + margin
        side = s - 2 * margin
        img[y0 : y0 + side, x0 : x0 + side] = colour
        # The front bar: the body's edge (or corner) on the heading side.
        dr, dc = int(HEADING_DELTAS[int(h), 0]), int(HEADING_DELTAS[int(h), 1])
        ys = slice(y0, y0 + bar) if dr < 0 else slice(y0 + side - bar, y0 + side)
        xs = slice(x0, x0 + bar) if dc < 0 else slice(x0 + side - bar, x0 + side)
        if dr and dc:
            img[ys, xs] = HEADING_RGB
        elif dr:
            img[ys, x0 : x0 + side] = HEADING_RGB
        else:
            img[y0 : y0 + side, xs] = HEADING_RGB
        ink = _label(str(i))
        if s >= 9 and ink.shape[1] <= side - 2:
            ly = y0 + (side - 5) // 2
            lx = x0 + (side - ink.shape[1]) // 2
            patch = img[ly : ly + 5, lx : lx + ink.shape[1]]
            patch[ink] = _ink_colour(colour)
    return img


_LEGEND = (
    ("unknown", CLASS_RGB[CellClass.UNKNOWN]),
    ("open", CLASS_RGB[CellClass.OPEN]),
    ("visited (trail)", VISITED_RGB),
    ("climbable rubble", CLASS_RGB[CellClass.CLIMBABLE]),
    ("non-climbable", CLASS_RGB[CellClass.NON_CLIMBABLE]),
    ("victim (tagged)", CLASS_RGB[CellClass.VICTIM]),
    ("frontier", FRONTIER_RGB),
    ("victim (true)", TRUE_VICTIM_RGB),
    ("robot (id, front bar)", ROBOT_PALETTE[0]),
)


@lru_cache(maxsize=8)
def _legend_image(height_px: int) -> np.ndarray:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    width_px, dpi = 150, 100
    fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi, facecolor=(0.1, 0.1, 0.12))
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, width_px)
    ax.set_ylim(height_px, 0)
    ax.set_axis_off()
    for i, (name, rgb) in enumerate(_LEGEND):
        y = 6 + 16 * i
        ax.add_patch(Rectangle((6, y), 11, 11, color=np.asarray(rgb) / 255.0))
        ax.text(23, y + 6, name, color="white", fontsize=7, va="center", family="DejaVu Sans")
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
    img.flags.writeable = False
    return img


LEGEND_HEIGHT_PX = 6 + 16 * len(_LEGEND)
"""Height of the legend's entries; the panel is as tall as the map (at least this)."""


def legend_panel(height_px: int) -> np.ndarray:
    """``uint8 [max(height_px, LEGEND_HEIGHT_PX), 150, 3]``: the palette with names."""
    return _legend_image(max(int(height_px), LEGEND_HEIGHT_PX))


def frame_with_legend(picture: np.ndarray) -> np.ndarray:
    """The map picture with the legend panel on its right (the map padded to the panel's
    height with the UNKNOWN colour)."""
    panel = legend_panel(picture.shape[0])
    h = panel.shape[0]
    if picture.shape[0] < h:
        pad = np.empty((h - picture.shape[0], picture.shape[1], 3), dtype=np.uint8)
        pad[...] = CLASS_RGB[CellClass.UNKNOWN]
        picture = np.concatenate([picture, pad], axis=0)
    return np.concatenate([picture, panel], axis=1)


class NoDisplayError(RuntimeError):
    """``render_mode="human"`` was asked for where no window can open."""


_HEADLESS_BACKENDS = ("agg", "cairo", "pdf", "pgf", "ps", "svg", "template")


def _headless_backend_requested() -> bool:
    return os.environ.get("MPLBACKEND", "").strip().lower() in _HEADLESS_BACKENDS


def check_display() -> None:
    """Raise :class:`NoDisplayError` unless ``render_mode="human"`` can show a window.

    A window needs a display (``DISPLAY`` or ``WAYLAND_DISPLAY`` on Linux). ``MPLBACKEND``
    set to a non-interactive backend (e.g. ``Agg``, as in CI) asks for off-screen drawing
    instead: the figure is drawn but not shown.
    """
    if _headless_backend_requested():
        return
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise NoDisplayError(
            'render_mode="human" needs a display, but DISPLAY and WAYLAND_DISPLAY are unset; '
            'use render_mode="rgb_array" (frames as arrays), or set MPLBACKEND=Agg to draw '
            "off-screen"
        )


class HumanWindow:
    """A matplotlib window showing the env's frames (``render_mode="human"``).

    Args:
        title: Window title.
        fps: Frames per second to pace the window at (``metadata["render_fps"]``).
    """

    def __init__(self, title: str, fps: float) -> None:
        check_display()
        self.title = title
        self.fps = float(fps)
        self._fig: Any = None
        self._image: Any = None
        self._offscreen = _headless_backend_requested()

    def show(self, frame: np.ndarray) -> None:
        """Draw ``frame`` (``uint8 [H, W, 3]``) in the window (opening it the first time)."""
        if self._fig is None or self._image is None or self._image.get_array().shape != frame.shape:
            self._open(frame)
        else:
            self._image.set_data(frame)
        if self._offscreen:
            self._fig.canvas.draw()
            return
        import matplotlib.pyplot as plt

        self._fig.canvas.draw_idle()
        plt.pause(1.0 / self.fps)

    def _open(self, frame: np.ndarray) -> None:
        self.close()
        h, w = frame.shape[:2]
        size = (max(w, 200) / 100, max(h, 150) / 100)
        if self._offscreen:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self._fig = Figure(figsize=size, dpi=100)
            FigureCanvasAgg(self._fig)
        else:
            import matplotlib
            import matplotlib.pyplot as plt

            backend = matplotlib.get_backend()
            if backend.lower() in _HEADLESS_BACKENDS:
                raise NoDisplayError(
                    f'render_mode="human" needs an interactive matplotlib backend, got '
                    f"{backend!r} (install a GUI toolkit such as tkinter, or use "
                    'render_mode="rgb_array")'
                )
            self._fig = plt.figure(self.title, figsize=size, dpi=100)
            plt.show(block=False)
        ax = self._fig.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        self._image = ax.imshow(frame, interpolation="nearest")

    def close(self) -> None:
        """Close the window (if open)."""
        if self._fig is not None and not self._offscreen:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
        self._fig = self._image = None
