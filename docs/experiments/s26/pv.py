"""Factories for `ledgepose bench pipeline --estimator pv:NAME` (PYTHONPATH=docs/experiments/s26):
the shipped estimator with every pose returned (min_score 0), with its own pose verifier or
with another verifier file.

shipped: the shipped estimator (verifier fitted on poses of the geometry stage before the
cross-section re-ranking).
new: the same with the verifier file $PVW (a `ledgepose train pose-verifier --patch` result,
e.g. refitted on poses of the current geometry stage) in place of the shipped one.
"""

from __future__ import annotations

import os

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig
from ledgepose.verifier import load_verifier


def shipped(runtime="onnx", threads=1):
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


def new(runtime="onnx", threads=1):
    est = shipped(runtime, threads)
    est.verifier = load_verifier(os.environ["PVW"])
    return est

