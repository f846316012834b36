"""LSD / FLD on an oriented band instead of the whole crop (an experiment, not the package).

The crop of a ledge that crosses the frame is about the whole frame, and the segment stage
then costs most of a frame's time; yet the ledge is a strip along the detector's angle
through the box centre. Here the segments are found on that strip alone: the crop is
resampled (cv2.warpAffine, bilinear) onto a band of half-width ``half`` px around the line
through the box centre at the detector's angle, and the segments are mapped back (and
clipped to the crop). Everything after the segment stage is unchanged.

Factories for `ledgepose bench pipeline --estimator band:NAME` (PYTHONPATH=docs/experiments/s21).
"""

from __future__ import annotations

import importlib
import math
import threading

import cv2
import numpy as np
from ledgepose.geometry.segments import detect_segments as _detect

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig

E = importlib.import_module("ledgepose.geometry.estimate")  # the module, not the function
_CTX = threading.local()
_ORIG_RUN = E._run


def _clip(seg: np.ndarray, w: int, h: int) -> np.ndarray:
    """Liang-Barsky clip of segments (N, 4) to the rectangle [-0.5, w-0.5] x [-0.5, h-0.5]."""
    if len(seg) == 0:
        return seg
    p0, d = seg[:, :2].astype(np.float64), (seg[:, 2:] - seg[:, :2]).astype(np.float64)
    t0, t1 = np.zeros(len(seg)), np.ones(len(seg))
    for k, lo, hi in ((0, -0.5, w - 0.5), (1, -0.5, h - 0.5)):
        dk = d[:, k]
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = (lo - p0[:, k]) / dk, (hi - p0[:, k]) / dk
        enter, leave = np.minimum(a, b), np.maximum(a, b)
        par = dk == 0
        inside = (p0[:, k] >= lo) & (p0[:, k] <= hi)
        enter = np.where(par, np.where(inside, -np.inf, np.inf), enter)
        leave = np.where(par, np.where(inside, np.inf, -np.inf), leave)
        t0, t1 = np.maximum(t0, enter), np.minimum(t1, leave)
    keep = t1 > t0
    out = np.concatenate([p0 + t0[:, None] * d, p0 + t1[:, None] * d], 1)[keep]
    return out.astype(np.float32)


def band_segments(image: np.ndarray, box, angle_deg: float, half: float, cfg) -> np.ndarray:
    """Segments of ``image`` (crop, float [0, 1]) found on the band of half-width ``half``
    px around the line through ``box``'s centre at ``angle_deg``; crop pixels, (N, 4)."""
    h, w = image.shape
    th = math.radians(angle_deg)
    t = np.array([math.cos(th), math.sin(th)])
    n = np.array([-t[1], t[0]])
    c = np.array([0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])])
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    s = (corners - c) @ t
    s0, s1 = float(s.min()), float(s.max())
    q = (corners - c) @ n
    q0, q1 = max(float(q.min()), -half), min(float(q.max()), half)
    bw, bh = int(math.ceil(s1 - s0)) + 1, int(math.ceil(q1 - q0)) + 1
    if bw * bh >= _CTX.max_frac * w * h or bh < 4:
        return _detect(image, None, cfg)
    # band pixel (x, y) -> crop pixel c + (s0 + x) t + (q0 + y) n
    m = np.array([[t[0], n[0], c[0] + s0 * t[0] + q0 * n[0]],
                  [t[1], n[1], c[1] + s0 * t[1] + q0 * n[1]]])
    band = cv2.warpAffine(np.ascontiguousarray(image, np.float32), m, (bw, bh),
                          flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)
    seg = _detect(band, None, cfg)
    if len(seg) == 0:
        return seg
    pts = seg.reshape(-1, 2).astype(np.float64)
    back = pts @ m[:, :2].T + m[:, 2]
    out = _clip(back.reshape(-1, 4).astype(np.float32), w, h)
    length = np.hypot(out[:, 2] - out[:, 0], out[:, 3] - out[:, 1])
    return np.ascontiguousarray(out[length >= cfg.min_length_px])


def _patched_detect(image, roi=None, config=None):
    ctx = getattr(_CTX, "v", None)
    if ctx is None or ctx["prior"] is None:
        return _detect(image, roi, config)
    half = ctx["pad"] + ctx["k_w"] * ctx["wr"][1]
    return band_segments(image, ctx["box"], ctx["prior"], half, config)


def _patched_run(crop, box, camera, alt, attitude_deg, prior_deg, wr, cfg, debug, t0, frame_hw):
    params = getattr(_CTX, "params", None)
    _CTX.v = None if params is None else {**params, "prior": prior_deg, "box": crop.box,
                                          "wr": wr}
    try:
        return _ORIG_RUN(crop, box, camera, alt, attitude_deg, prior_deg, wr, cfg, debug, t0,
                         frame_hw)
    finally:
        _CTX.v = None


def _est(runtime, threads, pad, k_w, max_frac=0.8):
    E._run = _patched_run
    E.detect_segments = _patched_detect
    _CTX.params = {"pad": pad, "k_w": k_w}
    _CTX.max_frac = max_frac
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


def shipped(runtime="onnx", threads=1):
    """The shipped estimator, every pose returned (the baseline)."""
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


def b20(runtime="onnx", threads=1):
    return _est(runtime, threads, 20.0, 1.0)


def b30(runtime="onnx", threads=1):
    return _est(runtime, threads, 30.0, 1.0)


def b45(runtime="onnx", threads=1):
    return _est(runtime, threads, 45.0, 1.0)


def h20(runtime="onnx", threads=1):
    """Half-width 20 px + half the widest expected ledge; banded whenever smaller."""
    return _est(runtime, threads, 20.0, 0.5, 1.0)


def h30(runtime="onnx", threads=1):
    return _est(runtime, threads, 30.0, 0.5, 1.0)


def h12(runtime="onnx", threads=1):
    return _est(runtime, threads, 12.0, 0.5, 1.0)
