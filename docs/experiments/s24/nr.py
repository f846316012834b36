"""Factories for `ledgepose bench pipeline --estimator nr:NAME` (PYTHONPATH=docs/experiments/s24):
the shipped estimator, every pose returned, with the detector of the training run weights
$DETW in place of the shipped one and the verifier file $PVW, at detector thresholds
other than the shipped ones.

thr<T>_<A>: boxes kept from score T/100, and from A/100 within 10 deg of an image axis
(`thr40_25` is the shipped detector's rule).
current / previous: for interleaved bench rounds (`bench_rounds.sh`), the shipped estimator
at its own threshold, and the one shipped before this session ($DETPREV: the detector's
weights, `git show b6cc7c7:models/weights/ledge_yolov2_w0.25.pt > F`; $PVPREV: its verifier,
`git show b6cc7c7:models/weights/pose_verifier.pt > F`) at that verifier's threshold (0.410)
and the same detector thresholds.
alt2 / alt3: the shipped estimator, every pose returned, choosing among 2 / 3 pairs of a box.
Every factory but `current` sets the number of pairs itself: `thr*` two, as measured (the
default until this session changed it to three).
"""

from __future__ import annotations

import os
from dataclasses import replace

from ledgepose.detector import LedgeDetector
from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig
from ledgepose.verifier import load_verifier


def _est(score: float, axis: float, runtime: str = "onnx", threads: int = 1
         ) -> LedgePoseEstimator:
    est = _alt(2, runtime, threads)
    est.detector = LedgeDetector.from_weights(
        os.environ["DETW"], runtime="onnx",
        config=replace(est.detector.config, threads=threads, score_threshold=score,
                       axis_score_threshold=axis))
    est.verifier = load_verifier(os.environ["PVW"])
    return est


def thr40_25(runtime="onnx", threads=1):
    return _est(0.40, 0.25, runtime, threads)


def thr50_30(runtime="onnx", threads=1):
    return _est(0.50, 0.30, runtime, threads)


def thr60_35(runtime="onnx", threads=1):
    return _est(0.60, 0.35, runtime, threads)


def thr50_25(runtime="onnx", threads=1):
    return _est(0.50, 0.25, runtime, threads)


def current(runtime="onnx", threads=1):
    """The shipped estimator at its own threshold (what the pipeline bench runs)."""
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads)


def previous(runtime="onnx", threads=1):
    """The estimator shipped before this session (see the module doc; two pairs of a box,
    the default then)."""
    est = LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                             config=PipelineConfig(pair_alternatives=2))
    est.detector = LedgeDetector.from_weights(os.environ["DETPREV"], runtime=runtime,
                                              config=est.detector.config)
    est.verifier = load_verifier(os.environ["PVPREV"])
    return est


def _alt(k: int, runtime: str = "onnx", threads: int = 1) -> LedgePoseEstimator:
    """The shipped estimator, every pose returned, the verifier choosing among the pair
    search's best ``k`` pairs of a box (`PipelineConfig.pair_alternatives`)."""
    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads, config=PipelineConfig(min_score=0.0,
                                                                pair_alternatives=k))


def alt2(runtime="onnx", threads=1):
    return _alt(2, runtime, threads)


def alt3(runtime="onnx", threads=1):
    return _alt(3, runtime, threads)
