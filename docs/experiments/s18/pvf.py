"""Estimator factories for `ledgepose bench pipeline --estimator pvf:NAME`
(PYTHONPATH=docs/experiments/s18): every pose returned (min_score 0), so that the bench
JSON's per-frame scores can be swept (sweep.py). win*: needs prior_window.patch applied."""

import os
from dataclasses import replace

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig, default_geometry_config
from ledgepose.verifier import load_verifier


def _est(runtime, threads, path=None, **geometry):
    gcfg = replace(default_geometry_config(), **geometry) if geometry else None
    est = LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                             config=PipelineConfig(min_score=0.0),
                                             geometry_config=gcfg)
    if path:
        est.verifier = load_verifier(path)
    return est


def shipped(runtime="onnx", threads=1):
    return _est(runtime, threads)


def pv18(runtime="onnx", threads=1):
    return _est(runtime, threads, os.environ.get("PV18", "runs/pv18/pose_verifier.pt"))


def win20(runtime="onnx", threads=1):
    return _est(runtime, threads, prior_window_deg=20.0)


def win30(runtime="onnx", threads=1):
    return _est(runtime, threads, prior_window_deg=30.0)


def win45(runtime="onnx", threads=1):
    return _est(runtime, threads, prior_window_deg=45.0)


def _segments(runtime, threads, **seg):
    base = default_geometry_config()
    return _est(runtime, threads, segments=replace(base.segments, **seg))


def seg_lsd(runtime="onnx", threads=1):
    return _segments(runtime, threads, detector="lsd")


def seg_fld(runtime="onnx", threads=1):
    return _segments(runtime, threads, detector="fld")


def lsd_scale06(runtime="onnx", threads=1):
    return _segments(runtime, threads, lsd_scale=0.6)


def lsd_scale05(runtime="onnx", threads=1):
    return _segments(runtime, threads, lsd_scale=0.5)


def lsd_scale07(runtime="onnx", threads=1):
    return _segments(runtime, threads, lsd_scale=0.7)


def lsd_scale08(runtime="onnx", threads=1):
    """The shipped estimator (its thresholds) with LSD at 0.8, as before the eighteenth
    session's change: the pipeline bench's baseline."""
    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads,
        geometry_config=default_geometry_config(lsd_scale=0.8))


def _capped(runtime, threads, n):
    """The shipped estimator with only the ``n`` longest LSD/FLD segments of each crop kept
    (a monkeypatch of geometry.estimate's detect_segments, in this process)."""
    import importlib

    import numpy as np

    # the package exports a function of the module's name: import the module itself
    ge = importlib.import_module("ledgepose.geometry.estimate")

    real = getattr(ge, "_real_detect_segments", ge.detect_segments)
    ge._real_detect_segments = real

    def capped(image, roi=None, config=None):
        seg = real(image, roi, config)
        if len(seg) <= n:
            return seg
        length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
        return seg[np.sort(np.argsort(-length, kind="stable")[:n])]

    ge.detect_segments = capped
    return _est(runtime, threads)


def cap300(runtime="onnx", threads=1):
    return _capped(runtime, threads, 300)


def cap600(runtime="onnx", threads=1):
    return _capped(runtime, threads, 600)


def offframe(runtime="onnx", threads=1):
    """Crops of distorted frames reaching past the frame (the default; the eighteenth
    session's A/B ran while crop_to_frame=True was the default, so `shipped` was that)."""
    return _est(runtime, threads, crop_to_frame=False)


def toframe(runtime="onnx", threads=1):
    """Crops of distorted frames stopping at the undistorted frame."""
    return _est(runtime, threads, crop_to_frame=True)


def pv18b(runtime="onnx", threads=1):
    """The verifier refit on the poses of the shipped pipeline (30 px margin, LSD at 0.6)."""
    return _est(runtime, threads, os.environ.get("PV18B", "runs/pv18b/pose_verifier.pt"))
