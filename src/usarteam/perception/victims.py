"""Victim detection by skin detection on camera frames (paper section 4.1).

Pipeline, all vectorised over the frame:

1. **Skin pixels** by fixed thresholds in YCrCb, the colour space of Chai & Ngan (1999), "Face
   segmentation using skin-color map in videophone applications" (IEEE TCSVT 9(4)): skin
   clusters tightly in ``Cr in [133, 173], Cb in [77, 127]`` whatever the brightness. We use
   ``Cr in [135, 180], Cb in [85, 135]`` plus a brightness window on ``Y`` (very dark or
   saturated pixels have unreliable chroma). YCrCb rather than HSV because the chroma pair
   separates brightness (distance shading in our frames) from colour with one linear map, and
   because the fixed-threshold literature (Chai & Ngan 1999; Kovac, Peer & Solina 2003,
   "Human skin colour clustering for face detection", EUROCON) validates such rules on
   real images.
2. **Blobs**: 8-connected components (``scipy.ndimage.label``); blobs smaller than
   ``min_area_px`` are dropped.
3. **Evidence and confidence.** Skin thresholds also accept wood and cardboard, so each blob
   gets a confidence from three cues, combined by a logistic model:

   - *hue*: victims' skin is redder than wood or cardboard: the chroma angle
     ``atan2(Cr - 128, 128 - Cb)`` of the blob's mean colour, compared with the skin
     prototype (invariant to shading, which scales both chroma offsets alike);
   - *context*: a victim's skin lies next to clothes (saturated or dark pixels), a distractor
     on bare grey floor: the fraction of clothing-coloured pixels in a ring around the blob;
   - *size*: blob area relative to the apparent area a patch of skin of
     ``expected_area_m2`` has at the blob's range (from ``depth_m``).

   The cues overlap (debris hides clothes and skin, shading and texture noise blur the hue),
   so confidences of victims and distractors differ statistically, not perfectly, which is
   what makes the operator's help useful.
4. **Location**: the median world ``(x, y)`` of the blob's pixels (``CameraFrame.points_m``)
   gives the map cell. Blobs falling in one cell are merged (highest confidence kept).

The controller acts on two bands (``high_confidence`` and ``low_confidence``): at or above
``high`` tag autonomously, in ``[low, high)`` ask the operator, below ``low`` ignore.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from usarteam.world.types import CameraFrame

__all__ = [
    "DEFAULT_VICTIM_DETECTOR",
    "BlobFeatures",
    "VictimCandidate",
    "VictimDetectorConfig",
    "blob_confidence",
    "blob_features",
    "detect_victims",
    "skin_mask",
    "to_ycrcb",
]


@dataclass(frozen=True)
class VictimDetectorConfig:
    """Thresholds and weights of the skin-blob victim detector."""

    cr_range: tuple[float, float] = (135.0, 180.0)
    """Skin ``Cr`` interval (Chai & Ngan 1999 use 133-173; widened a little for shading)."""
    cb_range: tuple[float, float] = (85.0, 135.0)
    """Skin ``Cb`` interval (Chai & Ngan 1999: 77-127)."""
    y_range: tuple[float, float] = (40.0, 250.0)
    """Brightness window: chroma is unreliable in near-black and saturated pixels."""
    min_area_px: int = 12
    """Smallest blob kept (pixels): smaller ones are texture noise or too far to judge."""
    max_range_m: float = 4.0
    """Blobs farther than this (median range) are ignored."""
    skin_hue_deg: float = 49.5
    """Chroma angle ``atan2(Cr - 128, 128 - Cb)`` of skin (the rendered skin albedo; real
    skin of many ethnicities falls at 40-55 deg in Chai & Ngan's map)."""
    hue_sigma_deg: float = 6.0
    """Width of the hue cue: a blob this many degrees off the skin hue scores exp(-1/2)."""
    ring_px: int = 6
    """Width of the ring around a blob in which clothing pixels are counted."""
    cloth_chroma: float = 20.0
    """Pixels with chroma magnitude ``hypot(Cr - 128, Cb - 128)`` above this (and not skin)
    count as clothing; neutral floor, concrete and walls stay below."""
    cloth_dark_y: float = 60.0
    """Pixels darker than this also count as clothing (dark clothes)."""
    camera_hfov_deg: float = 65.0
    """Horizontal field of view of the camera (``CameraConfig.hfov_deg``), for the size cue."""
    expected_area_m2: float = 0.03
    """Visible skin area of a typical victim (a head, ~0.2 x 0.15 m), for the size cue."""
    bias: float = -4.0
    """Logistic model: intercept."""
    w_hue: float = 4.0
    """Logistic model: weight of the hue cue (in [0, 1])."""
    w_context: float = 5.0
    """Logistic model: weight of the clothing fraction around the blob (in [0, 1])."""
    w_size: float = 1.0
    """Logistic model: weight of the size cue, ``min(area / expected, 2) / 2`` (in [0, 1])."""
    high_confidence: float = 0.6
    """At or above: the controller tags the victim autonomously. Measured (benchmarks/
    perception.py, 800 frames of 8 generated scenes): no distractor candidate reached 0.6,
    60 % of victims' candidates did (detection precision 1.00, recall 0.60)."""
    low_confidence: float = 0.3
    """Below: ignored. In ``[low, high)``: the controller asks the operator. Measured: 90 % of
    distractors' candidates fall below 0.3 and 89 % of victims' candidates reach it (precision
    0.98, recall 0.84 at >= 0.3)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.low_confidence <= self.high_confidence <= 1.0:
            raise ValueError(
                f"need 0 <= low_confidence <= high_confidence <= 1, got "
                f"low={self.low_confidence}, high={self.high_confidence}"
            )
        if self.min_area_px < 1:
            raise ValueError(f"min_area_px must be >= 1, got {self.min_area_px}")


DEFAULT_VICTIM_DETECTOR = VictimDetectorConfig()


@dataclass(frozen=True)
class VictimCandidate:
    """A possible victim seen in a camera frame."""

    row: int
    """Map cell row of the blob's median world point."""
    col: int
    """Map cell col."""
    x_m: float
    """Median world x of the blob's pixels."""
    y_m: float
    """Median world y."""
    confidence: float
    """In [0, 1]: how likely the blob is a victim's skin (see the module docstring)."""
    area_px: int
    """Skin pixels of the blob (of all blobs merged into this cell)."""
    range_m: float
    """Median range of the blob from the camera."""


def to_ycrcb(rgb: np.ndarray) -> np.ndarray:
    """ITU-R BT.601 YCrCb (full range, as in JPEG) of an RGB image.

    Args:
        rgb: ``uint8 [..., 3]``.

    Returns:
        ``float32 [..., 3]`` with channels ``(Y, Cr, Cb)``.
    """
    x = rgb.astype(np.float32)
    y = x @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    out = np.empty(x.shape, dtype=np.float32)
    out[..., 0] = y
    out[..., 1] = (x[..., 0] - y) * np.float32(0.713) + np.float32(128.0)
    out[..., 2] = (x[..., 2] - y) * np.float32(0.564) + np.float32(128.0)
    return out


def skin_mask(
    ycc: np.ndarray, config: VictimDetectorConfig = DEFAULT_VICTIM_DETECTOR
) -> np.ndarray:
    """``bool [...]``: pixels inside the skin box of ``config`` (``ycc`` from :func:`to_ycrcb`)."""
    y, cr, cb = ycc[..., 0], ycc[..., 1], ycc[..., 2]
    return (
        (cr >= config.cr_range[0])
        & (cr <= config.cr_range[1])
        & (cb >= config.cb_range[0])
        & (cb <= config.cb_range[1])
        & (y >= config.y_range[0])
        & (y <= config.y_range[1])
    )


@dataclass(frozen=True)
class BlobFeatures:
    """Per-blob evidence (arrays of one entry per kept blob)."""

    labels: np.ndarray
    """``int32 [H, W]`` blob label per pixel (0 = background); kept blobs are ``index + 1``."""
    area_px: np.ndarray
    range_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    hue_deg: np.ndarray
    context: np.ndarray
    """Fraction of clothing-coloured pixels in the ring around the blob."""
    size: np.ndarray
    """``min(area / expected area at range, 2) / 2``."""


def _focal_px(width_px: int, hfov_deg: float) -> float:
    return (width_px / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)


def blob_features(
    frame: CameraFrame, config: VictimDetectorConfig = DEFAULT_VICTIM_DETECTOR
) -> BlobFeatures:
    """Skin blobs of ``frame`` and their evidence (steps 1-3 of the module docstring).

    Args:
        frame: The camera frame.
        config: Detector settings.

    Returns:
        The kept blobs' features.
    """
    ycc = to_ycrcb(frame.rgb)
    skin = skin_mask(ycc, config) & np.isfinite(frame.depth_m)
    labels, n = ndimage.label(skin, structure=np.ones((3, 3), dtype=bool))
    empty = np.zeros(0)
    if n == 0:
        return BlobFeatures(labels.astype(np.int32), *([empty] * 7))
    flat = labels.ravel()
    area = np.bincount(flat, minlength=n + 1)[1:]
    ids = np.arange(1, n + 1)
    # Medians of range and position per blob.
    rng_m = np.asarray(ndimage.median(frame.depth_m, labels, ids), dtype=np.float64)
    px = np.asarray(ndimage.median(frame.points_m[..., 0], labels, ids), dtype=np.float64)
    py = np.asarray(ndimage.median(frame.points_m[..., 1], labels, ids), dtype=np.float64)
    keep = (area >= config.min_area_px) & (rng_m <= config.max_range_m)
    keep &= np.isfinite(px) & np.isfinite(py)
    if not keep.any():
        return BlobFeatures(np.zeros_like(labels, dtype=np.int32), *([empty] * 7))
    remap = np.zeros(n + 1, dtype=np.int32)
    remap[1:][keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
    labels = remap[labels]
    k = int(keep.sum())
    area, rng_m, px, py = area[keep], rng_m[keep], px[keep], py[keep]
    flat = labels.ravel()
    # Hue of the mean chroma of each blob.
    cr = np.bincount(flat, weights=ycc[..., 1].ravel(), minlength=k + 1)[1:] / area
    cb = np.bincount(flat, weights=ycc[..., 2].ravel(), minlength=k + 1)[1:] / area
    hue = np.degrees(np.arctan2(cr - 128.0, 128.0 - cb))
    # Context: clothing pixels in a ring around each blob (grey dilation spreads the labels).
    grown = ndimage.grey_dilation(labels, size=(2 * config.ring_px + 1, 2 * config.ring_px + 1))
    ring = (grown > 0) & (labels == 0)
    chroma = np.hypot(ycc[..., 1] - 128.0, ycc[..., 2] - 128.0)
    skin_all = skin_mask(ycc, config)
    cloth = ((chroma > config.cloth_chroma) | (ycc[..., 0] < config.cloth_dark_y)) & ~skin_all
    cloth &= np.isfinite(frame.depth_m)
    ring_lab = grown[ring]
    ring_n = np.bincount(ring_lab, minlength=k + 1)[1:]
    ring_cloth = np.bincount(ring_lab, weights=cloth[ring], minlength=k + 1)[1:]
    context = ring_cloth / np.maximum(ring_n, 1)
    # Size: apparent area of expected_area_m2 at range r is focal^2 * A / r^2 (frontal).
    focal = _focal_px(frame.rgb.shape[1], config.camera_hfov_deg)
    expected = focal * focal * config.expected_area_m2 / np.maximum(rng_m, 0.3) ** 2
    size = np.minimum(area / expected, 2.0) / 2.0
    return BlobFeatures(labels, area, rng_m, px, py, hue, context, size)


def blob_confidence(
    features: BlobFeatures, config: VictimDetectorConfig = DEFAULT_VICTIM_DETECTOR
) -> np.ndarray:
    """``float64 [k]`` confidence in [0, 1] of each blob: a logistic model of the cues."""
    hue_cue = np.exp(-0.5 * ((features.hue_deg - config.skin_hue_deg) / config.hue_sigma_deg) ** 2)
    z = (
        config.bias
        + config.w_hue * hue_cue
        + config.w_context * features.context
        + config.w_size * features.size
    )
    return 1.0 / (1.0 + np.exp(-z))


def detect_victims(
    frame: CameraFrame,
    *,
    config: VictimDetectorConfig = DEFAULT_VICTIM_DETECTOR,
    cell_size_m: float = 0.5,
    shape: tuple[int, int] | None = None,
) -> list[VictimCandidate]:
    """Find skin-coloured blobs in a camera frame and locate them in the map.

    Args:
        frame: A rendered :class:`CameraFrame`.
        config: Detector thresholds, cue weights and the two confidence bands.
        cell_size_m: Map cell side (to turn world points into cells).
        shape: ``(rows, cols)`` of the map; candidates outside it are dropped (optional).

    Returns:
        Candidates, one per map cell, by decreasing confidence.
    """
    feats = blob_features(frame, config)
    if feats.area_px.size == 0:
        return []
    conf = blob_confidence(feats, config)
    rows = np.floor(feats.y_m / cell_size_m).astype(np.int64)
    cols = np.floor(feats.x_m / cell_size_m).astype(np.int64)
    best: dict[tuple[int, int], VictimCandidate] = {}
    for i in np.argsort(-conf, kind="stable"):
        cell = (int(rows[i]), int(cols[i]))
        if shape is not None and not (0 <= cell[0] < shape[0] and 0 <= cell[1] < shape[1]):
            continue
        if cell in best:
            kept = best[cell]
            best[cell] = VictimCandidate(
                kept.row,
                kept.col,
                kept.x_m,
                kept.y_m,
                kept.confidence,
                kept.area_px + int(feats.area_px[i]),
                kept.range_m,
            )
            continue
        best[cell] = VictimCandidate(
            row=cell[0],
            col=cell[1],
            x_m=float(feats.x_m[i]),
            y_m=float(feats.y_m[i]),
            confidence=float(conf[i]),
            area_px=int(feats.area_px[i]),
            range_m=float(feats.range_m[i]),
        )
    return sorted(best.values(), key=lambda c: -c.confidence)
