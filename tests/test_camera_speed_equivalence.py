"""The optimised camera path gives the frames and detections of straightforward references.

``CameraRenderer.render`` paints only the samples that show and gathers every output from
small per-sample tables; ``blob_features`` works on the blob pixels and a window around the
blobs. Both are checked here against the plain implementations they replaced (kept below as
references): a pixel-by-pixel y-buffer painter and per-label ``scipy.ndimage.median`` over
the whole frame. Frames must match exactly (same float32 arithmetic per pixel), detections
too, on built-in scenes and on hand-made scenes with other robots all around the camera.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from helpers_world import SKIN_RGB, make_scene, walled_scene
from usarteam.perception.victims import (
    DEFAULT_VICTIM_DETECTOR,
    VictimDetectorConfig,
    _may_hold_skin,
    _min_red_excess,
    blob_features,
    skin_mask,
    to_ycrcb,
)
from usarteam.scene import builtin_scene
from usarteam.scene.types import Pose, Scene
from usarteam.world import CameraConfig, World, WorldConfig
from usarteam.world.camera import CameraRenderer
from usarteam.world.sensors import PaddedHeights
from usarteam.world.types import CameraFrame

# ----------------------------------------------------------------------------- references


def reference_render(
    heights: PaddedHeights,
    cfg: CameraConfig,
    row: int,
    col: int,
    heading: int,
    other_rows: np.ndarray,
    other_cols: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rgb, depth_m, points_m)``: every sample painted pixel by pixel (the y-buffer)."""
    px = heights.px_m
    w, h = int(cfg.width_px), int(cfg.height_px)
    focal = (w / 2.0) / math.tan(math.radians(cfg.hfov_deg) / 2.0)
    horizon = h / 2.0 - focal * math.tan(math.radians(cfg.pitch_deg))
    n_s = math.floor((cfg.max_range_m - cfg.min_range_m) / cfg.sample_step_m) + 1
    fwd64 = cfg.min_range_m + cfg.sample_step_m * np.arange(n_s)
    fwd = fwd64.astype(np.float32)
    lateral = (np.arange(w) + 0.5 - w / 2.0) / focal
    a = heading * np.pi / 4.0
    f_r, f_c, r_r, r_c = -math.sin(a), math.cos(a), math.cos(a), math.sin(a)
    dr = np.rint((fwd64[:, None] * (f_r + lateral[None, :] * r_r)) / px).astype(np.int64)
    dc = np.rint((fwd64[:, None] * (f_c + lateral[None, :] * r_c)) / px).astype(np.int64)
    dist2 = ((dr * px) ** 2 + (dc * px) ** 2).astype(np.float32)
    shade = (1.0 - cfg.shading * fwd64 / cfg.max_range_m).astype(np.float32)
    hp = heights.flat
    ppc = heights.px_per_cell
    base = int(heights.robot_pixel(np.int64(row), np.int64(col)))
    cam_z = float(hp[base]) + cfg.height_m
    idx = dr * heights.width_px + dc + base
    hs = hp.take(idx)
    outside = hs < -100.0
    robot_px = np.zeros(hs.shape, dtype=bool)
    reach = math.ceil(cfg.max_range_m / (ppc * px)) + 1
    half = ppc // 2
    for orow, ocol in zip(other_rows, other_cols, strict=True):
        if max(abs(orow - row), abs(ocol - col)) > reach or (orow, ocol) == (row, col):
            continue
        odr, odc = int(orow - row) * ppc, int(ocol - col) * ppc
        box = (np.abs(dr - odr) <= half) & (np.abs(dc - odc) <= half)
        top = float(hp[heights.robot_pixel(np.int64(orow), np.int64(ocol))]) + cfg.robot_height_m
        hs = np.where(box, np.maximum(hs, np.float32(top)), hs)
        robot_px |= box
    y_top = horizon + focal * (np.float32(cam_z) - hs) / fwd[:, None]
    top = np.clip(np.ceil(y_top), 0, h).astype(np.int64)
    top[outside] = h
    rgb = np.empty((h, w, 3), dtype=np.uint8)
    rgb[:] = cfg.sky_rgb
    depth = np.full((h, w), np.inf, dtype=np.float32)
    points = np.full((h, w, 3), np.nan, dtype=np.float32)
    shift = heights.pad_px - 0.5
    for c in range(w):
        y_buffer = h  # rows [y_buffer, h) of this column are painted
        for j in range(n_s):
            t = int(top[j, c])
            if t >= y_buffer:
                continue
            rows = np.arange(t, y_buffer)
            y_buffer = t
            colour = heights.albedo_flat[idx[j, c]].astype(np.float32)
            if robot_px[j, c]:
                colour = np.array(cfg.robot_rgb, dtype=np.float32)
            rgb[rows, c] = np.clip(colour * shade[j], 0, 255).astype(np.uint8)
            z_los = (cam_z - (rows + 0.5 - horizon) * fwd[j] / focal).astype(np.float32)
            z_prev = hs[j - 1, c] if j > 0 else hs[j, c]
            z = np.minimum(hs[j, c], np.maximum(z_los, np.minimum(z_prev, hs[j, c])))
            dz = z - np.float32(cam_z)
            depth[rows, c] = np.sqrt(dist2[j, c] + dz * dz)
            prow, pcol = divmod(int(idx[j, c]), heights.width_px)
            points[rows, c, 0] = np.float32((pcol - shift) * px)
            points[rows, c, 1] = np.float32((prow - shift) * px)
            points[rows, c, 2] = z
    return rgb, depth, points


def reference_blob_features(
    frame: CameraFrame, config: VictimDetectorConfig = DEFAULT_VICTIM_DETECTOR
) -> tuple[np.ndarray, ...]:
    """``(labels, area, range, x, y, hue, context, size)`` with whole-frame operations."""
    ycc = to_ycrcb(frame.rgb)
    skin = skin_mask(ycc, config) & np.isfinite(frame.depth_m)
    labels, n = ndimage.label(skin, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return (labels.astype(np.int32),)
    area = np.bincount(labels.ravel(), minlength=n + 1)[1:]
    ids = np.arange(1, n + 1)
    rng_m = np.asarray(ndimage.median(frame.depth_m, labels, ids), dtype=np.float64)
    px = np.asarray(ndimage.median(frame.points_m[..., 0], labels, ids), dtype=np.float64)
    py = np.asarray(ndimage.median(frame.points_m[..., 1], labels, ids), dtype=np.float64)
    keep = (area >= config.min_area_px) & (rng_m <= config.max_range_m)
    keep &= np.isfinite(px) & np.isfinite(py)
    if not keep.any():
        return (np.zeros_like(labels, dtype=np.int32),)
    remap = np.zeros(n + 1, dtype=np.int32)
    k = int(keep.sum())
    remap[1:][keep] = np.arange(1, k + 1, dtype=np.int32)
    labels = remap[labels]
    area, rng_m, px, py = area[keep], rng_m[keep], px[keep], py[keep]
    flat = labels.ravel()
    cr = np.bincount(flat, weights=ycc[..., 1].ravel(), minlength=k + 1)[1:] / area
    cb = np.bincount(flat, weights=ycc[..., 2].ravel(), minlength=k + 1)[1:] / area
    hue = np.degrees(np.arctan2(cr - 128.0, 128.0 - cb))
    grown = ndimage.grey_dilation(labels, size=(2 * config.ring_px + 1, 2 * config.ring_px + 1))
    ring = (grown > 0) & (labels == 0)
    chroma = np.hypot(ycc[..., 1] - 128.0, ycc[..., 2] - 128.0)
    cloth = ((chroma > config.cloth_chroma) | (ycc[..., 0] < config.cloth_dark_y)) & ~skin_mask(
        ycc, config
    )
    cloth &= np.isfinite(frame.depth_m)
    ring_n = np.bincount(grown[ring], minlength=k + 1)[1:]
    ring_cloth = np.bincount(grown[ring], weights=cloth[ring], minlength=k + 1)[1:]
    context = ring_cloth / np.maximum(ring_n, 1)
    focal = (frame.rgb.shape[1] / 2.0) / math.tan(math.radians(config.camera_hfov_deg) / 2.0)
    expected = focal * focal * config.expected_area_m2 / np.maximum(rng_m, 0.3) ** 2
    size = np.minimum(area / expected, 2.0) / 2.0
    return labels, area, rng_m, px, py, hue, context, size


# ----------------------------------------------------------------------------- helpers


def _poses(scene: Scene, rng: np.random.Generator, n: int) -> list[tuple[int, int, int]]:
    """``n`` random accessible poses, plus poses on the border cells facing out."""
    rr, cc = np.nonzero(scene.accessible)
    pick = rng.choice(rr.size, size=min(n, rr.size), replace=False)
    poses = [(int(rr[i]), int(cc[i]), int(rng.integers(8))) for i in pick]
    rows, cols = scene.shape
    poses += [(0, cols // 2, 2), (rows - 1, cols // 2, 6), (rows // 2, 0, 4), (0, 0, 3)]
    return poses


def _assert_same_frame(frame: CameraFrame, ref: tuple[np.ndarray, ...]) -> None:
    rgb, depth, points = ref
    assert frame.rgb.shape == rgb.shape and frame.rgb.dtype == np.uint8
    assert frame.depth_m.dtype == np.float32 and frame.points_m.dtype == np.float32
    assert np.array_equal(frame.rgb, rgb)
    assert np.array_equal(frame.depth_m, depth)
    assert np.array_equal(frame.points_m, points, equal_nan=True)


def _assert_same_features(frame: CameraFrame, config: VictimDetectorConfig) -> None:
    got = blob_features(frame, config)
    ref = reference_blob_features(frame, config)
    assert np.array_equal(got.labels, ref[0])
    fields = (got.area_px, got.range_m, got.x_m, got.y_m, got.hue_deg, got.context, got.size)
    if len(ref) == 1:
        assert all(f.size == 0 for f in fields)
        return
    for mine, theirs in zip(fields, ref[1:], strict=True):
        assert mine.shape == theirs.shape
        assert np.array_equal(mine, theirs)


# ----------------------------------------------------------------------------- tests


@pytest.mark.parametrize("name", ["cluttered-96", "study-5"])
def test_render_matches_reference_on_builtin_scenes(name: str) -> None:
    scene = builtin_scene(name)
    world = World(scene, 4, WorldConfig(), seed=0)
    cam = world._renderer()
    rng = np.random.default_rng(3)
    poses = _poses(scene, rng, 6)
    rows, cols = world._rows, world._cols
    for r, c, h in poses:
        frame = cam.render(r, c, h, other_rows=rows, other_cols=cols)
        _assert_same_frame(frame, reference_render(cam.heights, cam.config, r, c, h, rows, cols))


def test_render_matches_reference_with_robots_all_around() -> None:
    # Robots on every cell around the camera at distances 1..4, all headings, so that boxes
    # are cut at every sample distance and at the frame's edges.
    ring = [(6 + dr, 6 + dc) for dr in range(-4, 5, 2) for dc in range(-4, 5, 2)]
    ring += [(6, 7), (5, 6), (7, 5)]
    starts = [(6, 6, 0), *[(r, c, 0) for r, c in ring if (r, c) != (6, 6)]]
    scene = walled_scene(13, 13, starts=starts, boxes=[(2, 9, 4, 11, 0.3)])
    world = World(scene, len(starts), WorldConfig(), seed=0)
    cam = world._renderer()
    rows, cols = world._rows, world._cols
    for h in range(8):
        frame = cam.render(6, 6, h, other_rows=rows, other_cols=cols)
        _assert_same_frame(frame, reference_render(cam.heights, cam.config, 6, 6, h, rows, cols))


def test_render_matches_reference_for_another_camera_geometry() -> None:
    cfg = CameraConfig(
        width_px=64, height_px=48, hfov_deg=90.0, pitch_deg=-5.0, max_range_m=3.0,
        sample_step_m=0.07, min_range_m=0.1, height_m=0.7,
    )  # fmt: skip
    scene = walled_scene(12, 12, starts=[(5, 5, 0), (5, 7, 0)], boxes=[(2, 8, 4, 9, 0.5)])
    heights = PaddedHeights.from_scene(scene, 60)
    cam = CameraRenderer(heights, cfg)
    others_r, others_c = np.array([5, 5, 3]), np.array([5, 7, 4])
    for h in range(8):
        frame = cam.render(5, 5, h, other_rows=others_r, other_cols=others_c)
        ref = reference_render(heights, cfg, 5, 5, h, others_r, others_c)
        _assert_same_frame(frame, ref)
    # No other robots at all.
    frame = cam.render(4, 3, 1)
    _assert_same_frame(frame, reference_render(heights, cfg, 4, 3, 1, others_r[:0], others_c[:0]))


def _facing(scene: Scene, row: int, col: int) -> list[tuple[int, int, int]]:
    """Accessible poses 1..6 cells from ``(row, col)`` whose heading points at it."""
    rr, cc = np.nonzero(scene.accessible)
    d = np.maximum(np.abs(rr - row), np.abs(cc - col))
    sel = (d >= 1) & (d <= 6)
    rr, cc = rr[sel], cc[sel]
    bearing = np.arctan2(rr - row, col - cc)  # y north = -row
    h = np.round(bearing / (np.pi / 4)).astype(np.int64) % 8
    off = np.abs((bearing - h * np.pi / 4 + np.pi) % (2 * np.pi) - np.pi)
    ok = np.flatnonzero(off < np.radians(25.0))
    return [(int(rr[i]), int(cc[i]), int(h[i])) for i in ok[:: max(1, ok.size // 3)]]


def test_blob_features_match_reference_on_rendered_frames() -> None:
    scene = builtin_scene("study-5")
    world = World(scene, 5, WorldConfig(), seed=0)
    objects = (*scene.victims, *scene.distractors)
    poses = [p for obj in objects for p in _facing(scene, obj.row, obj.col)]
    poses += _poses(scene, np.random.default_rng(1), 4)
    with_blobs = 0
    for r, c, h in poses:
        frame = world.render_view(r, c, h)
        _assert_same_features(frame, DEFAULT_VICTIM_DETECTOR)
        with_blobs += int(blob_features(frame).area_px.size > 0)
    assert with_blobs >= 5  # the check covered frames with kept blobs, not only empty ones


def _synthetic(patches: list[tuple[int, int, int, int, tuple[int, int, int]]]) -> CameraFrame:
    """A noisy grey frame with colour patches; depth and points vary over the frame."""
    h, w = 240, 320
    rng = np.random.default_rng(0)
    rgb = np.empty((h, w, 3), dtype=np.int64)
    rgb[:] = (112, 114, 120)
    for r0, c0, r1, c1, colour in patches:
        rgb[r0:r1, c0:c1] = colour
    rgb = np.clip(rgb + rng.integers(-6, 7, size=(h, w, 1)), 0, 255).astype(np.uint8)
    rows, cols = np.mgrid[0:h, 0:w]
    depth = (0.5 + 4.0 * (h - rows) / h + 0.001 * cols).astype(np.float32)
    depth[:20] = np.inf  # sky at the top
    points = np.stack([2.0 + cols / 97.0, 3.0 + rows / 101.0, 0.001 * rows], axis=-1)
    points = points.astype(np.float32)
    points[:20] = np.nan
    return CameraFrame(rgb, depth, points, robot=0, pose=Pose(0, 0, 0), time_s=0.0)


def test_blob_features_match_reference_on_synthetic_frames() -> None:
    skin, wood, cloth = SKIN_RGB, (185, 135, 90), (50, 70, 130)
    cases = [
        [],  # no skin at all
        [(100, 100, 130, 140, skin)],
        [(95, 95, 135, 145, cloth), (100, 100, 130, 140, skin)],
        # Blobs at the frame's corners and edges (the ring window is clipped there), one
        # reaching into the sky rows, tiny and far ones, and two blobs close together.
        [(0, 0, 30, 25, skin), (220, 300, 240, 320, skin), (120, 0, 140, 4, wood)],
        [(230, 150, 240, 153, skin), (2, 150, 5, 154, skin), (60, 200, 64, 203, skin)],
        [(150, 40, 170, 60, skin), (150, 62, 170, 80, wood), (172, 40, 180, 80, cloth)],
        [(r, r, r + 6, r + 9, skin) for r in range(30, 230, 25)],
    ]
    for patches in cases:
        frame = _synthetic(patches)
        for config in (DEFAULT_VICTIM_DETECTOR, VictimDetectorConfig(min_area_px=1, ring_px=3)):
            _assert_same_features(frame, config)


def test_cheap_skin_test_never_misses_a_skin_colour() -> None:
    # Every one of the 2^24 RGB colours: the integer red-excess test must pass all colours
    # inside the skin box (it may pass others too).
    least = _min_red_excess(DEFAULT_VICTIM_DETECTOR)
    assert least is not None and least > 0
    codes = np.arange(2**24, dtype=np.uint32)
    in_box = 0
    for chunk in np.array_split(codes, 16):
        rgb = np.stack([chunk >> 16, (chunk >> 8) & 255, chunk & 255], axis=-1).astype(np.uint8)
        skin = skin_mask(to_ycrcb(rgb[None]))[0]
        excess = rgb[:, 0].astype(np.int16) - np.minimum(rgb[:, 1], rgb[:, 2])
        if not skin.any():
            continue
        assert excess[skin].min() >= least
        assert _may_hold_skin(rgb[skin][None], DEFAULT_VICTIM_DETECTOR)
        in_box += int(skin.sum())
    assert in_box > 100_000
    # A frame of greys and blues holds no skin colour and is ruled out without labelling.
    grey = np.full((1, 4, 3), (110, 110, 115), dtype=np.uint8)
    assert not _may_hold_skin(grey, DEFAULT_VICTIM_DETECTOR)
    # A skin box reaching down to neutral red gives no bound.
    assert _min_red_excess(VictimDetectorConfig(cr_range=(128.0, 180.0))) is None


def test_render_matches_reference_with_even_pixels_per_cell() -> None:
    # 4 px per cell: a robot's box (centre +- 2 px) overlaps its neighbours' cells by a pixel.
    scene = make_scene(
        12, 12, boxes=[(3, 3, 4, 9, 0.6), (8, 2, 9, 3, 1.2)], cell_size_m=0.4, px_per_cell=4
    )
    heights = PaddedHeights.from_scene(scene, 100)
    cam = CameraRenderer(heights, CameraConfig())
    others_r = np.array([6, 6, 5, 7, 4, 9, 2])  # the first one stands on the camera's cell
    others_c = np.array([6, 7, 7, 5, 9, 6, 2])
    for h in range(8):
        frame = cam.render(6, 6, h, other_rows=others_r, other_cols=others_c)
        _assert_same_frame(
            frame, reference_render(heights, cam.config, 6, 6, h, others_r, others_c)
        )
