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
    return _skin_box(ycc[..., 0], ycc[..., 1], ycc[..., 2], config)


def _skin_box(
    y: np.ndarray, cr: np.ndarray, cb: np.ndarray, config: VictimDetectorConfig
) -> np.ndarray:
    """:func:`skin_mask` on separate ``Y``, ``Cr``, ``Cb`` planes."""
    return (
        (cr >= config.cr_range[0])
        & (cr <= config.cr_range[1])
        & (cb >= config.cb_range[0])
        & (cb <= config.cb_range[1])
        & (y >= config.y_range[0])
        & (y <= config.y_range[1])
    )


def _ycrcb_planes(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Y, Cr, Cb)`` of :func:`to_ycrcb` as contiguous planes (the same float32 values)."""
    x = rgb.astype(np.float32)
    y = x @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    cr = (x[..., 0] - y) * np.float32(0.713) + np.float32(128.0)
    cb = (x[..., 2] - y) * np.float32(0.564) + np.float32(128.0)
    return y, cr, cb


# Weights of R - Y = 0.587 (R - G) + 0.114 (R - B) <= 0.701 max(R - min(G, B), 0), and of Cr.
_RED_EXCESS_GAIN = 0.713 * (0.587 + 0.114)


def _min_red_excess(config: VictimDetectorConfig) -> int | None:
    """Least ``R - min(G, B)`` (integer levels) of any pixel in the skin box, or ``None``.

    ``Cr - 128 = 0.713 (R - Y) <= 0.5 max(R - min(G, B), 0)``, so a pixel with
    ``Cr >= cr_range[0]`` has at least this red excess; one level of margin covers float32
    rounding. ``None`` when the bound says nothing (``cr_range[0]`` at or below neutral).
    """
    bound = (config.cr_range[0] - 128.0) / _RED_EXCESS_GAIN
    if bound < 2.0:
        return None
    return math.floor(bound) - 1


def _may_hold_skin(rgb: np.ndarray, config: VictimDetectorConfig) -> bool:
    """Cheap necessary test: ``False`` only if no pixel of ``rgb`` can be in the skin box."""
    least = _min_red_excess(config)
    if least is None:
        return True
    excess = np.subtract(rgb[..., 0], np.minimum(rgb[..., 1], rgb[..., 2]), dtype=np.int16)
    return bool(excess.max(initial=-256) >= least)


def _skin_rows(rgb: np.ndarray, config: VictimDetectorConfig) -> tuple[int, int]:
    """Rows ``[r0, r1)`` of ``rgb`` outside which no pixel can be in the skin box (the red
    excess bound of :func:`_min_red_excess`); all rows when the bound says nothing."""
    least = _min_red_excess(config)
    h = int(rgb.shape[0])
    if least is None:
        return 0, h
    excess = np.subtract(rgb[..., 0], np.minimum(rgb[..., 1], rgb[..., 2]), dtype=np.int16)
    rows = np.flatnonzero((excess >= least).any(axis=1))
    if rows.size == 0:
        return 0, 0
    return int(rows[0]), int(rows[-1]) + 1


def _label_medians(
    values: np.ndarray, label: np.ndarray, first: np.ndarray, count: np.ndarray
) -> np.ndarray:
    """Per-label medians, as ``scipy.ndimage.median`` computes them (float64).

    Args:
        values: ``float32 [m]`` values of the labelled pixels.
        label: ``int [m]`` their labels ``0..k-1``.
        first: ``int [k]`` where each label's run starts once sorted by label.
        count: ``int [k]`` pixels per label (>= 1).
    """
    v = values.take(np.lexsort((values, label)))
    # The middle value, or the mean of the two middle values (in the values' dtype).
    lo = v.take(first + (count - 1) // 2)
    hi = v.take(first + count // 2)
    return np.asarray((lo + hi) / 2.0, dtype=np.float64)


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

    Most frames hold no skin-coloured pixel: a cheap integer test on the RGB values rules
    them out first (on the frame's painted samples when it has them: see
    :class:`usarteam.world.types.PaintedSamples`). Medians and means are then taken over the
    pixels of the blobs only (blobs below ``min_area_px`` skipped), and the clothing ring over
    a window around the kept blobs, with the same per-pixel arithmetic as over the whole frame.

    Args:
        frame: The camera frame.
        config: Detector settings.

    Returns:
        The kept blobs' features.
    """
    empty = np.zeros(0)
    # Every pixel has the colour of one painted sample: the test on the samples is the test
    # on the pixels, and leaves the frame's per-pixel arrays ungathered.
    painted = frame.painted
    if not _may_hold_skin(frame.rgb if painted is None else painted.rgb, config):
        h, w = frame.rgb.shape[:2] if painted is None else painted.shape_px
        return BlobFeatures(np.zeros((h, w), dtype=np.int32), *([empty] * 7))
    rgb = frame.rgb
    h, w = rgb.shape[:2]
    rp = int(config.ring_px)
    # Only the band of rows that can hold skin (plus the clothing ring around it) is looked
    # at: rows are converted and labelled whole, each with the same arithmetic as in the whole
    # frame, and blob labels come out numbered as in the whole frame (raster order). Range
    # and world points are read for the band only (a world frame computes just those rows).
    b0, b1 = _skin_rows(rgb, config)
    b0, b1 = max(b0 - rp, 0), min(b1 + rp, h)
    y, cr, cb = _ycrcb_planes(rgb[b0:b1])
    depth_m, points_m = frame.rows(b0, b1)  # the band's rows only
    finite = np.isfinite(depth_m)
    skin = _skin_box(y, cr, cb, config) & finite
    band_labels, n = ndimage.label(skin, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return BlobFeatures(np.zeros((h, w), dtype=np.int32), *([empty] * 7))
    # Blob pixels (in frame order, counted from the band's first row) and their labels.
    px_all = np.flatnonzero(skin)
    lab_all = band_labels.ravel().take(px_all)
    area_all = np.bincount(lab_all, minlength=n + 1)[1:]
    big = area_all >= config.min_area_px
    if not big.any():
        return BlobFeatures(np.zeros((h, w), dtype=np.int32), *([empty] * 7))
    # Medians of range and position per big-enough blob, over its pixels.
    big_ids = np.flatnonzero(big) + 1
    compact = np.cumsum(big) - 1  # label - 1 -> index among the big blobs
    on_big = big.take(lab_all - 1)
    px_big = px_all[on_big]
    lab_big = compact.take(lab_all[on_big] - 1)
    count = area_all[big]
    first = np.cumsum(count) - count
    points = points_m.reshape(-1, 3)  # gathers from the strided x, y columns
    rng_m = _label_medians(depth_m.ravel().take(px_big), lab_big, first, count)
    px = _label_medians(points[px_big, 0], lab_big, first, count)
    py = _label_medians(points[px_big, 1], lab_big, first, count)
    keep = (rng_m <= config.max_range_m) & np.isfinite(px) & np.isfinite(py)
    if not keep.any():
        return BlobFeatures(np.zeros((h, w), dtype=np.int32), *([empty] * 7))
    k = int(keep.sum())
    remap = np.zeros(n + 1, dtype=np.int32)
    remap[big_ids[keep]] = np.arange(1, k + 1, dtype=np.int32)
    labels = remap.take(band_labels)
    area, rng_m, px, py = count[keep], rng_m[keep], px[keep], py[keep]
    on_kept = keep.take(lab_big)
    px_kept = px_big[on_kept]
    lab_kept = remap.take(lab_all[on_big][on_kept])
    # Hue of the mean chroma of each blob (sums in frame order, as over the whole frame).
    cr_sum = np.bincount(lab_kept, weights=cr.ravel().take(px_kept), minlength=k + 1)[1:]
    cb_sum = np.bincount(lab_kept, weights=cb.ravel().take(px_kept), minlength=k + 1)[1:]
    hue = np.degrees(np.arctan2(cr_sum / area - 128.0, 128.0 - cb_sum / area))
    # Context: clothing pixels in a ring around each blob (grey dilation spreads the labels).
    # The ring lies within ring_px of the blobs: dilate a window around them only. Where the
    # window stops short of the frame's edge its margin is a full ring_px of background, so
    # the dilation's edge reflection sees zeros there, as it would in the whole frame.
    rows, cols = np.divmod(px_kept, w)
    rows += b0
    # The window, in the band's rows (it lies inside the band: the band has the ring's rows).
    r0, r1 = max(int(rows.min()) - rp, 0) - b0, min(int(rows.max()) + rp + 1, h) - b0
    c0, c1 = max(int(cols.min()) - rp, 0), min(int(cols.max()) + rp + 1, w)
    win = (slice(r0, r1), slice(c0, c1))
    lab_w = labels[win]
    grown = ndimage.grey_dilation(lab_w, size=(2 * rp + 1, 2 * rp + 1))
    ring = (grown > 0) & (lab_w == 0)
    y_w, cr_w, cb_w = y[win], cr[win], cb[win]
    chroma = np.hypot(cr_w - 128.0, cb_w - 128.0)
    cloth = ((chroma > config.cloth_chroma) | (y_w < config.cloth_dark_y)) & ~_skin_box(
        y_w, cr_w, cb_w, config
    )
    cloth &= finite[win]
    ring_lab = grown[ring]
    ring_n = np.bincount(ring_lab, minlength=k + 1)[1:]
    ring_cloth = np.bincount(ring_lab, weights=cloth[ring], minlength=k + 1)[1:]
    context = ring_cloth / np.maximum(ring_n, 1)
    # Size: apparent area of expected_area_m2 at range r is focal^2 * A / r^2 (frontal).
    focal = _focal_px(w, config.camera_hfov_deg)
    expected = focal * focal * config.expected_area_m2 / np.maximum(rng_m, 0.3) ** 2
    size = np.minimum(area / expected, 2.0) / 2.0
    frame_labels = np.zeros((h, w), dtype=np.int32)
    frame_labels[b0:b1] = labels
    return BlobFeatures(frame_labels, area, rng_m, px, py, hue, context, size)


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
