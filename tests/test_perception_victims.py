"""Victim detection: skin thresholds, blobs, confidence cues and map location."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.perception import VictimDetectorConfig, detect_victims
from usarteam.perception.victims import blob_features, skin_mask, to_ycrcb
from usarteam.scene.types import Pose
from usarteam.world.types import CameraFrame

H, W = 240, 320
FLOOR = (112, 114, 120)
SKIN = (225, 175, 145)
WOOD = (185, 135, 90)
CLOTH = (50, 70, 130)


def _frame(
    patches: list[tuple[int, int, int, int, tuple[int, int, int]]], range_m: float = 1.5
) -> CameraFrame:
    """A grey frame with RGB patches ``(r0, c0, r1, c1, rgb)``; every pixel sees the floor
    point ``x = 2 + col / 100, y = 3 + row / 100`` at ``range_m``."""
    rgb = np.empty((H, W, 3), dtype=np.uint8)
    rgb[:] = FLOOR
    noise = np.random.default_rng(0).integers(-4, 5, size=(H, W, 1))
    for r0, c0, r1, c1, colour in patches:
        rgb[r0:r1, c0:c1] = colour
    rgb = np.clip(rgb.astype(np.int64) + noise, 0, 255).astype(np.uint8)
    rows, cols = np.mgrid[0:H, 0:W]
    points = np.stack([2.0 + cols / 100.0, 3.0 + rows / 100.0, np.zeros((H, W))], axis=-1)
    return CameraFrame(
        rgb=rgb,
        depth_m=np.full((H, W), range_m, dtype=np.float32),
        points_m=points.astype(np.float32),
        robot=0,
        pose=Pose(0, 0, 0),
        time_s=0.0,
    )


def test_ycrcb_of_skin_and_greys() -> None:
    ycc = to_ycrcb(np.array([[SKIN, FLOOR, WOOD, CLOTH]], dtype=np.uint8))
    assert ycc[0, 0] == pytest.approx([186.5, 155.4, 104.6], abs=0.5)
    assert skin_mask(ycc).tolist() == [[True, False, True, False]]


def test_victim_patch_is_detected_and_located() -> None:
    # Skin (a head) at rows 100-130, cols 150-180, with clothes just below it.
    frame = _frame([(100, 150, 130, 180, SKIN), (130, 140, 170, 190, CLOTH)])
    cands = detect_victims(frame, cell_size_m=0.5)
    assert len(cands) == 1
    cand = cands[0]
    # Median point: x = 2 + 164.5 / 100, y = 3 + 114.5 / 100 -> cell (row 8, col 7).
    assert (cand.row, cand.col) == (8, 7)
    assert cand.x_m == pytest.approx(3.645, abs=0.01) and cand.y_m == pytest.approx(4.145, abs=0.01)
    assert cand.area_px == 900 and cand.range_m == pytest.approx(1.5)
    assert cand.confidence >= VictimDetectorConfig().high_confidence


def test_non_skin_patch_is_rejected() -> None:
    assert detect_victims(_frame([(100, 150, 140, 200, CLOTH)])) == []
    assert detect_victims(_frame([])) == []


def test_plain_wood_rectangle_scores_below_a_victim() -> None:
    victim = detect_victims(_frame([(100, 150, 130, 180, SKIN), (130, 140, 170, 190, CLOTH)]))
    wood = detect_victims(_frame([(100, 150, 130, 180, WOOD)]))
    assert len(wood) == 1  # wood passes the skin thresholds ...
    assert wood[0].confidence < VictimDetectorConfig().low_confidence  # ... but scores low
    assert wood[0].confidence < victim[0].confidence
    # Each cue pulls the right way: bare skin without clothes scores between the two.
    bare = detect_victims(_frame([(100, 150, 130, 180, SKIN)]))
    assert wood[0].confidence < bare[0].confidence < victim[0].confidence


def test_tiny_far_and_off_map_blobs_are_dropped() -> None:
    assert detect_victims(_frame([(100, 150, 103, 153, SKIN)])) == []  # 9 px
    assert detect_victims(_frame([(100, 150, 130, 180, SKIN)], range_m=9.0)) == []
    assert detect_victims(_frame([(100, 150, 130, 180, SKIN)]), shape=(5, 5)) == []


def test_two_blobs_in_one_cell_merge() -> None:
    frame = _frame([(100, 150, 110, 160, SKIN), (100, 165, 110, 175, SKIN)])
    cands = detect_victims(frame)
    assert len(cands) == 1 and cands[0].area_px == 200
    feats = blob_features(frame)
    assert feats.area_px.tolist() == [100, 100]


def test_band_thresholds_are_validated() -> None:
    with pytest.raises(ValueError, match="low_confidence"):
        VictimDetectorConfig(low_confidence=0.8, high_confidence=0.5)


def test_detects_a_victim_in_a_rendered_frame() -> None:
    """On a generated scene, a frame facing a visible victim yields a candidate next to it."""
    from usarteam.scene import HEADING_DELTAS, builtin_scene
    from usarteam.scene.render import victim_footprint_cells
    from usarteam.world import World, WorldConfig

    scene = builtin_scene("cluttered-96", seed=0)
    world = World(scene, 1, WorldConfig(), seed=0)
    found = 0
    for victim in scene.victims:
        cells = victim_footprint_cells(victim)
        for h in range(8):
            dr, dc = (int(v) for v in HEADING_DELTAS[h])
            for d in (2, 3, 4):
                r, c = victim.row - dr * d, victim.col - dc * d
                if not (0 <= r < scene.shape[0] and 0 <= c < scene.shape[1]):
                    continue
                if not scene.accessible[r, c]:
                    continue
                cands = detect_victims(world.render_view(r, c, h), shape=scene.shape)
                near = [
                    k
                    for k in cands
                    if min(max(abs(k.row - a), abs(k.col - b)) for a, b in cells) <= 1
                ]
                found += bool(near)
    assert found >= 2
