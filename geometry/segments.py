"""Line segment detection: OpenCV LSD (default) or FLD on a robustly normalised image.

Conventions: pixels u right, v down, pixel centres at integer coordinates (OpenCV). Segments
are ``(x1, y1, x2, y2)`` float32 in the pixels of the image passed in (a ``roi`` only limits
where LSD looks; the output stays in full-image coordinates). The endpoint order is the one
the detector reports: for LSD the brighter side lies along ``(dy, -dx)`` for the direction
``(dx, dy) = p2 - p1``, so the direction carries the edge polarity (merging ignores it; the
pair search reads the polarity from the image itself).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from ledgepose.checks import as_numpy_frame, describe
from ledgepose.io import robust_normalize, to_scalar

__all__ = ["SegmentConfig", "detect_segments", "normalize_roi", "roi_bounds"]


@dataclass(frozen=True)
class SegmentConfig:
    """Settings of :func:`detect_segments`.

    Attributes:
        detector: ``"lsd"`` (OpenCV LSD, sub-pixel, the paper's choice), ``"fld"``
            (``cv2.ximgproc`` fast line detector, about 2x faster, less precise) or
            ``"lsd+fld"`` (both, concatenated; the merge joins their duplicates). The
            default is both: FLD's Canny edges find faint or narrow ledge edges LSD's
            region growing misses and the other way round. Measured with
            :func:`ledgepose.geometry.estimate` on rendered scenes with their true boxes
            (success, orientation < 2 deg and width < 10 %): scenes 0..199 of seed 0
            75.5 -> 77.0 %, 0..299 of seed 1 73.0 -> 74.7 % (ledges under 12 px: 41 ->
            48 %), width error p95 0.74 -> 0.67, for about 6 % more time.
        lsd_scale: LSD image scale (OpenCV default 0.8).
        lsd_sigma_scale: LSD Gaussian sigma factor (default 0.6).
        lsd_quant: LSD gradient quantisation bound (OpenCV default 2.0; 1.0 finds the faint
            top/wall corners of ledges more often, measured on rendered scenes).
        lsd_ang_th_deg: LSD region-growing angle tolerance (default 22.5).
        lsd_log_eps: LSD detection threshold ``-log10(NFA)`` (default 0).
        lsd_density_th: LSD minimal density of aligned points (default 0.7).
        fld_length_threshold_px: FLD minimal segment length.
        fld_distance_threshold_px: FLD distance threshold.
        fld_canny_low, fld_canny_high: FLD's Canny thresholds (on the 0-255 image).
        min_length_px: segments shorter than this are dropped.
        normalize_pct: percentiles of the robust normalisation inside the roi.
    """

    detector: str = "lsd+fld"
    lsd_scale: float = 0.8
    lsd_sigma_scale: float = 0.6
    lsd_quant: float = 1.0
    lsd_ang_th_deg: float = 22.5
    lsd_log_eps: float = 0.0
    lsd_density_th: float = 0.7
    fld_length_threshold_px: int = 8
    fld_distance_threshold_px: float = 1.414
    fld_canny_low: float = 30.0
    fld_canny_high: float = 60.0
    min_length_px: float = 4.0
    normalize_pct: tuple[float, float] = (1.0, 99.0)

    def __post_init__(self) -> None:
        if self.detector not in ("lsd", "fld", "lsd+fld"):
            raise ValueError("SegmentConfig.detector must be 'lsd', 'fld' or 'lsd+fld', "
                             f"got {self.detector!r}")


_DETECTORS: dict[tuple, Any] = {}


def _detector(config: SegmentConfig) -> Any:
    """OpenCV detectors are built once per configuration (construction costs ~0.1 ms)."""
    key = (config.detector, config.lsd_scale, config.lsd_sigma_scale, config.lsd_quant,
           config.lsd_ang_th_deg, config.lsd_log_eps, config.lsd_density_th,
           config.fld_length_threshold_px, config.fld_distance_threshold_px,
           config.fld_canny_low, config.fld_canny_high)
    if key not in _DETECTORS:
        if config.detector == "lsd":
            _DETECTORS[key] = cv2.createLineSegmentDetector(
                cv2.LSD_REFINE_STD, config.lsd_scale, config.lsd_sigma_scale, config.lsd_quant,
                config.lsd_ang_th_deg, config.lsd_log_eps, config.lsd_density_th, 1024)
        else:
            _DETECTORS[key] = cv2.ximgproc.createFastLineDetector(
                int(config.fld_length_threshold_px), float(config.fld_distance_threshold_px),
                float(config.fld_canny_low), float(config.fld_canny_high), 3, False)
    return _DETECTORS[key]


def normalize_roi(roi: Any, name: str = "roi") -> tuple[float, float, float, float]:
    """Check a ``(x1, y1, x2, y2)`` box: four finite numbers with ``x2 > x1`` and ``y2 > y1``."""
    try:
        arr = np.asarray(roi, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be 4 numbers (x1, y1, x2, y2), got {describe(roi)}") from None
    if arr.shape != (4,):
        raise ValueError(f"{name} must hold 4 numbers (x1, y1, x2, y2), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got non-finite values")
    if arr[2] <= arr[0] or arr[3] <= arr[1]:
        raise ValueError(f"{name} must have x2 > x1 and y2 > y1, got {tuple(arr.tolist())}")
    return tuple(float(a) for a in arr)  # type: ignore[return-value]


def grow_box(box: tuple[float, ...], grow: Any, shape: tuple[int, ...]
             ) -> tuple[float, float, float, float]:
    """``box`` ``(x1, y1, x2, y2)`` with each side moved out by ``grow`` (one fraction, or
    four, one per side in that order) of the box's width / height, clipped to the pixel
    edges of a frame of ``shape`` (``-0.5 .. W - 0.5``; pixel centres at integers)."""
    w, h = box[2] - box[0], box[3] - box[1]
    g = np.broadcast_to(np.asarray(grow, np.float64), (4,)) * np.array([w, h, w, h])
    out = np.asarray(box, np.float64) + g * np.array([-1.0, -1.0, 1.0, 1.0])
    return (float(max(out[0], -0.5)), float(max(out[1], -0.5)),
            float(min(out[2], shape[1] - 0.5)), float(min(out[3], shape[0] - 0.5)))


def roi_bounds(roi: tuple[float, float, float, float] | None, shape: tuple[int, ...]
               ) -> tuple[int, int, int, int]:
    """Integer slice bounds ``(x0, y0, x1, y1)`` (exclusive end) of ``roi`` clipped to ``shape``."""
    h, w = shape[:2]
    if roi is None:
        return 0, 0, w, h
    x0 = int(np.clip(np.floor(roi[0]), 0, w))
    y0 = int(np.clip(np.floor(roi[1]), 0, h))
    x1 = int(np.clip(np.ceil(roi[2]) + 1, 0, w))
    y1 = int(np.clip(np.ceil(roi[3]) + 1, 0, h))
    return x0, y0, x1, y1


def _to_uint8(image: np.ndarray, config: SegmentConfig) -> np.ndarray:
    """Float [0, 1] images pass as they are; anything else is robustly normalised first."""
    if image.dtype.kind == "f" and np.nanmin(image) >= 0.0 and np.nanmax(image) <= 1.0:
        norm = np.nan_to_num(image.astype(np.float32), nan=0.0)
    else:
        norm = robust_normalize(image, *config.normalize_pct)
    return np.rint(norm * 255.0).astype(np.uint8)


def detect_segments(image: Any, roi: Any = None, config: SegmentConfig | None = None
                    ) -> np.ndarray:
    """Detect straight line segments with LSD (or FLD) inside ``roi``.

    The roi is robustly normalised on its own (percentiles ``config.normalize_pct``), as the
    paper feeds LSD "the normalized thermal image"; a float image already in [0, 1] is used as
    it is (so a caller that normalised a crop once can reuse it).

    Args:
        image: ``(H, W)`` scalar frame (uint8, uint16 counts, float) or ``(H, W, 3)`` RGB
            (palette exports are inverted to one channel).
        roi: optional ``(x1, y1, x2, y2)`` box in image pixels; only this part is searched.
        config: :class:`SegmentConfig`.

    Returns:
        ``(N, 4)`` float32 segments ``(x1, y1, x2, y2)`` in image pixels; ``(0, 4)`` when
        nothing is found (a blank image gives ``(0, 4)``, never ``None``).

    Raises:
        TypeError / ValueError: bad ``image`` or ``roi`` (the message names the argument).

    Example:
        >>> img = np.zeros((64, 64), np.uint8); img[20:40] = 200
        >>> seg = detect_segments(img)
        >>> seg.shape[1], seg.dtype.name
        (4, 'float32')
        >>> detect_segments(np.zeros((32, 32), np.uint8)).shape
        (0, 4)
    """
    config = config or SegmentConfig()
    image = to_scalar(as_numpy_frame(image, "image"), "image")
    roi_t = None if roi is None else normalize_roi(roi, "roi")
    x0, y0, x1, y1 = roi_bounds(roi_t, image.shape)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return np.zeros((0, 4), np.float32)
    crop = image[y0:y1, x0:x1]
    if crop.dtype.kind == "f" and not np.isfinite(crop).any():
        return np.zeros((0, 4), np.float32)
    img8 = _to_uint8(crop, config)
    if int(img8.max()) == int(img8.min()):
        return np.zeros((0, 4), np.float32)
    parts = [np.zeros((0, 4), np.float32)]
    for name in config.detector.split("+"):
        found = _detector(replace(config, detector=name)).detect(img8)
        lines = found[0] if isinstance(found, tuple) else found
        if lines is not None and len(lines):
            parts.append(np.asarray(lines, np.float32).reshape(-1, 4))
    seg = np.concatenate(parts)
    if len(seg) == 0:
        return seg
    seg += np.array([x0, y0, x0, y0], np.float32)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    return np.ascontiguousarray(seg[length >= config.min_length_px])
