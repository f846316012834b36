"""Factories for `ledgepose bench pipeline --estimator det:NAME` (PYTHONPATH=docs/experiments/s28).

shipped: the shipped estimator with every pose returned (`min_score=0`).
lsd: the same with LSD at $LSD of the crop's resolution in detector crops (then shrunk on
frames wider than 382 px); noref: the shipped estimator without that shrink; margin: the
shipped estimator with the crop margin's floor $MARGIN_PX.
trained: the same with the detector of the training run weights $DETW (a `best.pt`) in place
of the shipped one, at the shipped detector's thresholds (or $DET_THR, and $DET_AXIS within
10 deg of an image axis); the shipped verifier.
"""

from __future__ import annotations

import os
from dataclasses import replace

from ledgepose.detector import LedgeDetector
from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig


def shipped(runtime="onnx", threads=1):
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


def trained(runtime="onnx", threads=1):
    est = shipped(runtime, threads)
    cfg = est.detector.config
    if os.environ.get("DET_THR"):
        cfg = replace(cfg, score_threshold=float(os.environ["DET_THR"]),
                      axis_score_threshold=float(os.environ["DET_AXIS"]))
    est.detector = LedgeDetector.from_weights(os.environ["DETW"], runtime="onnx", config=cfg)
    return est


def lsd(runtime="onnx", threads=1):
    """The shipped estimator, every pose returned, LSD at $LSD of the crop's resolution in
    detector crops (shipped: 0.6)."""
    from ledgepose.pipeline import default_geometry_config

    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads, config=PipelineConfig(min_score=0.0),
        geometry_config=default_geometry_config(lsd_scale=float(os.environ["LSD"])))


def noref(runtime="onnx", threads=1):
    """The shipped estimator, every pose returned, LSD's scale the same on every frame size
    (`PipelineConfig.lsd_reference_width_px=None`, as before this session)."""
    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads,
        config=PipelineConfig(min_score=0.0, lsd_reference_width_px=None))


def margin(runtime="onnx", threads=1):
    """The shipped estimator, every pose returned, the crop margin's floor $MARGIN_PX
    (shipped: 30 px)."""
    from ledgepose.pipeline import default_geometry_config

    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads, config=PipelineConfig(min_score=0.0),
        geometry_config=default_geometry_config(margin_px=float(os.environ["MARGIN_PX"])))
