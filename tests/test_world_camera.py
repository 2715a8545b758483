"""The RGB camera: frame layout, a skin patch located in the world, occlusion, other robots."""

from __future__ import annotations

import numpy as np

from helpers_world import SKIN_RGB, walled_scene
from usarteam.scene.cells import Heading
from usarteam.world import CameraConfig, Primitive, World, WorldConfig


def skin_mask(rgb: np.ndarray) -> np.ndarray:
    # Shading darkens with distance; the hue ratios of the patch stay.
    r, g, b = (rgb[..., i].astype(np.float32) for i in range(3))
    return (r > 100) & (r > g * 1.15) & (g > b * 1.1)


def test_frame_shape_and_dtypes() -> None:
    scene = walled_scene(12, 12, starts=[(6, 2, int(Heading.E))])
    w = World(scene, 1, seed=0)
    w.command(0, Primitive.STANDBY)
    w.advance()
    frame = w.render_camera(0)
    assert frame.rgb.shape == (240, 320, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth_m.shape == (240, 320) and frame.depth_m.dtype == np.float32
    assert frame.points_m.shape == (240, 320, 3) and frame.points_m.dtype == np.float32
    assert frame.robot == 0 and frame.time_s == 1.0
    assert (frame.pose.row, frame.pose.col, frame.pose.heading) == (6, 2, 0)
    # Floor fills the bottom rows, sky (background) the top rows.
    assert np.isfinite(frame.depth_m[-1]).all()
    sky = np.array(CameraConfig().sky_rgb, dtype=np.uint8)
    assert (frame.rgb[0] == sky).all() and np.isinf(frame.depth_m[0]).all()
    assert np.isnan(frame.points_m[0]).all()


def test_skin_patch_in_front_appears_at_its_location() -> None:
    # A skin-coloured floor patch on cells (5..6, 6), 1.5-2 m in front of the robot.
    scene = walled_scene(12, 14, starts=[(6, 2, int(Heading.E))], patches=[(5, 6, 7, 7, SKIN_RGB)])
    frame = World(scene, 1, seed=0).render_camera(0)
    mask = skin_mask(frame.rgb)
    assert mask.sum() > 200
    pts = frame.points_m[mask]
    assert (pts[:, 0] >= 3.0 - 1e-6).all() and (pts[:, 0] <= 3.5 + 1e-6).all()
    assert (pts[:, 1] >= 2.5 - 1e-6).all() and (pts[:, 1] <= 3.5 + 1e-6).all()
    assert np.allclose(pts[:, 2], 0.0, atol=1e-6)
    # Range: camera at (1.25, 3.25, 0.4).
    cam = np.array([1.25, 3.25, 0.4], dtype=np.float32)
    expected = np.linalg.norm(pts - cam, axis=1)
    assert np.allclose(frame.depth_m[mask], expected, atol=1e-4)
    # Facing away, the patch is not in view.
    back = World(
        walled_scene(12, 14, starts=[(6, 2, int(Heading.W))], patches=[(5, 6, 7, 7, SKIN_RGB)]),
        1,
        seed=0,
    ).render_camera(0)
    assert skin_mask(back.rgb).sum() == 0


def test_wall_occludes_a_patch_behind_it() -> None:
    scene = walled_scene(
        12,
        14,
        starts=[(6, 2, int(Heading.E))],
        boxes=[(3, 5, 10, 6, 1.0)],
        patches=[(5, 7, 7, 8, SKIN_RGB)],
    )
    frame = World(scene, 1, seed=0).render_camera(0)
    assert skin_mask(frame.rgb).sum() == 0
    # The wall face: x at the wall's cell, height between floor and top.
    centre = frame.points_m[120, 160]
    assert 2.5 <= centre[0] <= 3.0 and 0.0 <= centre[2] <= 1.0


def test_other_robots_are_dark_boxes() -> None:
    scene = walled_scene(12, 14, starts=[(6, 2, int(Heading.E)), (6, 6, int(Heading.N))])
    w = World(scene, 2, WorldConfig(), seed=0)
    frame = w.render_camera(0)
    robot_rgb = np.array(CameraConfig().robot_rgb, dtype=np.float32)
    dark = np.abs(frame.rgb.astype(np.float32) - robot_rgb * 0.8).max(axis=-1) < 15
    assert dark.sum() > 100
    pts = frame.points_m[dark]
    assert (np.floor(pts[:, 0] / 0.5) == 6).all() and (np.floor(pts[:, 1] / 0.5) == 6).all()


def test_diagonal_heading_sees_a_patch_on_its_diagonal() -> None:
    scene = walled_scene(
        14, 14, starts=[(10, 3, int(Heading.NE))], patches=[(7, 6, 8, 7, SKIN_RGB)]
    )
    w = World(scene, 1, seed=0)
    frame = w.render_camera(0)
    mask = skin_mask(frame.rgb)
    assert mask.sum() > 100
    pts = frame.points_m[mask]
    assert (np.floor(pts[:, 0] / 0.5) == 6).all() and (np.floor(pts[:, 1] / 0.5) == 7).all()
    # The patch is straight ahead: centred in the frame.
    cols = np.flatnonzero(mask.any(axis=0))
    assert abs(cols.mean() - 160) < 20
    # A preview from the robot's own cell does not draw the robot itself.
    view = w.render_view(10, 3, int(Heading.NE))
    assert np.array_equal(view.rgb, frame.rgb)
