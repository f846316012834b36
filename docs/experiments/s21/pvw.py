"""Estimator factories for `ledgepose bench pipeline --estimator pvw:NAME`
(PYTHONPATH=docs/experiments/s21): every pose returned (min_score 0) so that the bench
JSON's scores can be swept (docs/experiments/s18/sweep.py F.json:THRESHOLD).

shipped: the shipped estimator; wide: the same with the verifier file named by $PVW (a
`ledgepose train pose-verifier --patch --wide` result) in place of the shipped verifier."""

import os

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig
from ledgepose.verifier import load_verifier


def shipped(runtime="onnx", threads=1):
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


def wide(runtime="onnx", threads=1):
    est = shipped(runtime, threads)
    est.verifier = load_verifier(os.environ["PVW"])
    return est


def previous(runtime="onnx", threads=1):
    """The estimator with the verifier shipped before this session ($PVPREV, e.g. `git show
    61d629f:models/weights/pose_verifier.pt > prev.pt`), at its own threshold (0.497)."""
    est = LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads)
    est.verifier = load_verifier(os.environ["PVPREV"])
    return est


def current(runtime="onnx", threads=1):
    """The shipped estimator at its own threshold (what the pipeline bench runs)."""
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads)
