"""Estimator factories for `ledgepose bench pipeline --estimator pv22:NAME`
(PYTHONPATH=docs/experiments/s22), every pose returned (min_score 0) so that the bench
JSON's scores can be swept (docs/experiments/s18/sweep.py F.json:THRESHOLD).

shipped: the shipped estimator (with the refinement's turn guard, this session's geometry);
noguard: the same with `refine_max_turn_deg=inf` (the geometry before this session);
pv, pv_noguard: the same two with the verifier file named by $PVW in place of the shipped
verifier."""

import math
import os
from dataclasses import replace

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig
from ledgepose.verifier import load_verifier


def shipped(runtime="onnx", threads=1):
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


def noguard(runtime="onnx", threads=1):
    est = shipped(runtime, threads)
    est.geometry_config = replace(est.geometry_config, refine_max_turn_deg=math.inf)
    return est


def pv(runtime="onnx", threads=1):
    est = shipped(runtime, threads)
    est.verifier = load_verifier(os.environ["PVW"])
    return est


def pv_noguard(runtime="onnx", threads=1):
    est = noguard(runtime, threads)
    est.verifier = load_verifier(os.environ["PVW"])
    return est


def previous(runtime="onnx", threads=1):
    """The estimator as shipped before this session: the verifier of the twenty-first
    session ($PVPREV, `git show ae36511:models/weights/pose_verifier.pt > F`) at its own
    threshold (0.488), no refinement turn guard."""
    est = LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads)
    est.geometry_config = replace(est.geometry_config, refine_max_turn_deg=math.inf)
    est.verifier = load_verifier(os.environ["PVPREV"])
    return est


def current(runtime="onnx", threads=1):
    """The shipped estimator at its own threshold (what the pipeline bench runs)."""
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads)
