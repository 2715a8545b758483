"""Pictures people would rather look at than numbers: maps, trails, timelines."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on servers or in CI
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch

from usarteam.files import save_figure
from usarteam.scene.cells import CellClass
from usarteam.scene.types import Scene

CLASS_COLOURS: dict[CellClass, str] = {
    CellClass.UNKNOWN: "#2b2b2b",
    CellClass.OPEN: "#e8e8e0",
    CellClass.CLIMBABLE: "#d9b36c",
    CellClass.NON_CLIMBABLE: "#6b4f3a",
    CellClass.VICTIM: "#e0218a",
}
_CMAP = ListedColormap([CLASS_COLOURS[c] for c in CellClass])


def _atomic_save(fig: plt.Figure, path: Path, dpi: int) -> Path:
    """PNG through :func:`usarteam.files.save_figure`: the old file or the whole new one."""
    try:
        return save_figure(fig, path, dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)


def save_map_png(
    path: str | Path,
    scene: Scene,
    merged: np.ndarray,
    *,
    trails: Sequence[np.ndarray] = (),
    tags: Sequence[tuple[int, int]] = (),
    robots: Sequence[tuple[int, int]] = (),
    title: str = "",
    dpi: int = 110,
) -> Path:
    """Write the merged map with robot trails, true victims and tags.

    Args:
        path: PNG file to write (parent folders are created).
        scene: The scene (for true victim positions and sub-scene outlines).
        merged: ``uint8 [rows, cols]`` merged :class:`CellClass` grid.
        trails: Per robot, an ``int [k, 2]`` array of visited ``(row, col)`` in order.
        tags: ``(row, col)`` of every tag placed.
        robots: Final ``(row, col)`` of each robot.
        title: Figure title.
        dpi: Resolution.

    Returns:
        The path written.
    """
    rows, cols = merged.shape
    fig, ax = plt.subplots(figsize=(max(4.0, cols / 9), max(3.0, rows / 9)))
    ax.imshow(merged, cmap=_CMAP, vmin=0, vmax=len(CellClass) - 1, interpolation="nearest")
    for sub in scene.subscenes:
        ax.add_patch(
            plt.Rectangle(
                (sub.col0 - 0.5, sub.row0 - 0.5),
                sub.col1 - sub.col0,
                sub.row1 - sub.row0,
                fill=False,
                lw=0.6,
                ec="#4a90d9",
            )
        )
    colours = plt.cm.tab20(np.linspace(0, 1, max(1, len(trails))))
    for i, trail in enumerate(trails):
        trail = np.asarray(trail)
        if len(trail):
            ax.plot(trail[:, 1], trail[:, 0], "-", lw=0.8, color=colours[i % len(colours)])
    if robots:
        rr = np.asarray(robots)
        ax.plot(rr[:, 1], rr[:, 0], "o", ms=3, color="#1f77b4", mec="k", mew=0.4)
    if scene.victims:
        vv = np.array([(v.row, v.col) for v in scene.victims])
        ax.plot(vv[:, 1], vv[:, 0], "*", ms=8, color="#ff3030", mec="k", mew=0.4)
    if tags:
        tt = np.asarray(tags)
        ax.plot(tt[:, 1], tt[:, 0], "x", ms=6, color="#00d000", mew=1.5)
    handles = [Patch(color=CLASS_COLOURS[c], label=c.name.lower()) for c in CellClass]
    handles += [
        plt.Line2D([], [], ls="", marker="*", color="#ff3030", label="victim (truth)"),
        plt.Line2D([], [], ls="", marker="x", color="#00d000", label="tag"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    return _atomic_save(fig, Path(path), dpi)


def save_rgb_png(path: str | Path, image: np.ndarray, *, title: str = "", dpi: int = 110) -> Path:
    """Write an RGB image (scene preview, camera frame) as a PNG with a title."""
    h, w = image.shape[:2]
    fig, ax = plt.subplots(figsize=(max(3.0, w / 60), max(2.5, h / 60)))
    ax.imshow(image, interpolation="nearest")
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    return _atomic_save(fig, Path(path), dpi)


def save_timeline_png(
    path: str | Path,
    n_robots: int,
    end_s: float,
    mode_changes: Sequence[tuple[float, int, int]],
    requests: Sequence[tuple[float, int, str]] = (),
    *,
    title: str = "",
    dpi: int = 110,
) -> Path:
    """Write the mission timeline: who was AUTO / MAN when, and the help requests.

    Args:
        path: PNG file to write.
        n_robots: Team size.
        end_s: Mission end time.
        mode_changes: ``(time_s, robot, mode)`` with mode 0 = AUTO, 1 = MAN, in time order.
        requests: ``(time_s, robot, reason)`` of every help request.
        title: Figure title.
        dpi: Resolution.
    """
    fig, ax = plt.subplots(figsize=(9, max(2.0, 0.28 * n_robots + 1.0)))
    current: dict[int, tuple[float, int]] = {}
    spans: list[tuple[int, float, float, int]] = []
    for t, robot, mode in mode_changes:
        if robot in current:
            t0, m0 = current[robot]
            spans.append((robot, t0, t, m0))
        current[robot] = (t, int(mode))
    for robot, (t0, m0) in current.items():
        spans.append((robot, t0, end_s, m0))
    colours = {0: "#7fbf7f", 1: "#e06666"}
    for robot, t0, t1, mode in spans:
        if t1 > t0:
            ax.barh(robot, t1 - t0, left=t0, height=0.8, color=colours[mode], lw=0)
    markers = {"stuck": ("v", "#222222"), "victim_uncertain": ("*", "#c000c0")}
    for reason, (marker, colour) in markers.items():
        pts = [(t, r) for t, r, why in requests if why == reason]
        if pts:
            arr = np.asarray(pts)
            ax.plot(
                arr[:, 0],
                arr[:, 1],
                marker,
                ls="",
                color=colour,
                ms=6,
                label=f"help: {reason.replace('_', ' ')}",
            )
    handles, _ = ax.get_legend_handles_labels()
    handles += [Patch(color=colours[0], label="AUTO"), Patch(color=colours[1], label="MAN")]
    ax.set_xlim(0, max(end_s, 1.0))
    ax.set_ylim(-0.6, n_robots - 0.4)
    ax.invert_yaxis()
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("robot")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    ax.set_title(title, fontsize=9)
    return _atomic_save(fig, Path(path), dpi)
