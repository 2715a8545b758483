"""Line of sight on the heightmap: can a camera on some cell see a target point?"""

from __future__ import annotations

import numpy as np

from usarteam.scene import jit as _jit

CAMERA_HEIGHT_M: float = 0.4
"""Height of the robot's camera above the surface it stands on."""
VIEW_RANGE_M: float = 3.0
"""Victims must be visible from within this distance."""
_RAY_STEP_M: float = 0.04
_CHUNK = 12
"""Viewpoints tested per batch by :func:`skin_visible`."""
_TARGET_CLEARANCE_M: float = 0.08
"""Ray samples this close (horizontally) to the target do not occlude it: they are the
target's own sample or its immediate surroundings."""


def visible_viewpoints(
    heightmap_m: np.ndarray,
    cell_mean_m: np.ndarray,
    px_per_cell: int,
    cell_size_m: float,
    viewpoints: np.ndarray,
    targets_xyz_m: np.ndarray,
    camera_height_m: float = CAMERA_HEIGHT_M,
    max_range_m: float = VIEW_RANGE_M,
) -> np.ndarray:
    """Which viewpoint cells see at least one target point.

    A camera stands at the centre of each viewpoint cell, ``camera_height_m`` above the cell's
    mean surface height. A target is seen if it is within ``max_range_m`` (horizontally) and no
    heightmap sample along the straight ray rises above the ray.

    Args:
        heightmap_m: ``[H, W]`` surface heights.
        cell_mean_m: ``[rows, cols]`` mean surface height of each cell.
        px_per_cell: Samples per cell side.
        cell_size_m: Cell side in metres.
        viewpoints: ``int [M, 2]`` ``(row, col)`` cells.
        targets_xyz_m: ``float [K, 3]`` world points ``(x_m, y_m, z_m)``.
        camera_height_m: Camera height above the surface.
        max_range_m: Largest horizontal distance.

    Returns:
        ``bool [M]``.
    """
    vp = np.asarray(viewpoints, dtype=np.int64).reshape(-1, 2)
    tg = np.asarray(targets_xyz_m, dtype=np.float64).reshape(-1, 3)
    if vp.size == 0 or tg.size == 0:
        return np.zeros(len(vp), dtype=bool)
    sample_m = cell_size_m / px_per_cell
    cam = np.empty((len(vp), 3))
    cam[:, 0] = (vp[:, 1] + 0.5) * cell_size_m
    cam[:, 1] = (vp[:, 0] + 0.5) * cell_size_m
    cam[:, 2] = cell_mean_m[vp[:, 0], vp[:, 1]] + camera_height_m
    d = tg[None, :, :] - cam[:, None, :]  # [M, K, 3]
    dist = np.hypot(d[..., 0], d[..., 1])
    n_steps = max(2, int(np.ceil(max_range_m / _RAY_STEP_M)))
    f = (np.arange(1, n_steps) / n_steps)[None, None, :]  # [1, 1, S], excludes both ends
    x = cam[:, None, None, 0] + d[..., 0, None] * f
    y = cam[:, None, None, 1] + d[..., 1, None] * f
    z = cam[:, None, None, 2] + d[..., 2, None] * f
    h_px, w_px = heightmap_m.shape
    iy = np.clip((y / sample_m).astype(np.int64), 0, h_px - 1)
    ix = np.clip((x / sample_m).astype(np.int64), 0, w_px - 1)
    ground = heightmap_m[iy, ix]
    near_target = (dist[..., None] * (1.0 - f)) < _TARGET_CLEARANCE_M
    blocked = ((ground > z + 1e-6) & ~near_target).any(axis=-1)
    seen = ~blocked & (dist <= max_range_m)
    return seen.any(axis=1)


def skin_visible(
    heightmap_m: np.ndarray,
    px_per_cell: int,
    cell_size_m: float,
    viewpoint_mask: np.ndarray,
    skin_px: np.ndarray,
    camera_height_m: float = CAMERA_HEIGHT_M,
    max_range_m: float = VIEW_RANGE_M,
) -> bool:
    """True if some cell of ``viewpoint_mask`` sees at least one visible skin sample.

    Args:
        heightmap_m: ``[H, W]`` surface heights (with the victim drawn in).
        px_per_cell: Samples per cell side.
        cell_size_m: Cell side in metres.
        viewpoint_mask: ``bool [rows, cols]`` cells a robot can stand on (accessible).
        skin_px: ``int [k, 2]`` ``(py, px)`` samples of uncovered skin.
        camera_height_m: Camera height above the surface.
        max_range_m: Largest horizontal distance.
    """
    skin_px = np.asarray(skin_px, dtype=np.int64).reshape(-1, 2)
    if skin_px.size == 0:
        return False
    if _jit.enabled() and heightmap_m.dtype == np.float32 and px_per_cell**2 <= 128:
        from usarteam.scene import kernels  # the same answer in one compiled pass

        return bool(
            kernels.skin_visible_kernel(
                heightmap_m,
                np.ascontiguousarray(viewpoint_mask, dtype=bool),
                0,
                0,
                np.ascontiguousarray(skin_px),
                int(px_per_cell),
                float(cell_size_m),
                float(camera_height_m),
                float(max_range_m),
                _TARGET_CLEARANCE_M,
                max(2, int(np.ceil(max_range_m / _RAY_STEP_M))),
            )
        )
    sample_m = cell_size_m / px_per_cell
    targets = np.empty((len(skin_px), 3))
    targets[:, 0] = (skin_px[:, 1] + 0.5) * sample_m
    targets[:, 1] = (skin_px[:, 0] + 0.5) * sample_m
    targets[:, 2] = heightmap_m[skin_px[:, 0], skin_px[:, 1]]
    centre_rc = skin_px.mean(axis=0) / px_per_cell  # in cells
    rr, cc = np.nonzero(viewpoint_mask)
    near = np.hypot(rr + 0.5 - centre_rc[0], cc + 0.5 - centre_rc[1]) * cell_size_m
    keep = near <= max_range_m + cell_size_m
    if not keep.any():
        return False
    order = np.argsort(near[keep], kind="stable")  # nearest first: most victims are seen
    vps = np.stack([rr[keep][order], cc[keep][order]], axis=1)  # from close by
    rows, cols = viewpoint_mask.shape
    p = px_per_cell
    cell_mean = np.zeros((rows, cols))  # only the viewpoints' means are needed
    blocks = heightmap_m.reshape(rows, p, cols, p)[vps[:, 0], :, vps[:, 1], :]
    cell_mean[vps[:, 0], vps[:, 1]] = blocks.mean(axis=(1, 2))
    for k in range(0, len(vps), _CHUNK):
        chunk = vps[k : k + _CHUNK]
        seen = visible_viewpoints(
            heightmap_m, cell_mean, p, cell_size_m, chunk, targets, camera_height_m, max_range_m
        )
        if seen.any():
            return True
    return False
