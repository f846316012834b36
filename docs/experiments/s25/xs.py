"""Factories for `ledgepose bench pipeline --estimator xs:NAME` (PYTHONPATH=docs/experiments/s25):
the shipped estimator with every pose returned, with or without the cross-section
re-ranking of the pair search's best pairs (`GeometryConfig.cross_section`).

off: re-ranking off (the estimator as shipped before this session).
on: re-ranking with the model file $XSW (default: the shipped one), at its rank weight,
or at $XSRW when set, over its number of candidates, or $XSK when set.
current / previous: for interleaved bench rounds (`bench_rounds.sh`), the shipped
estimator at its own threshold, with and without the re-ranking.
"""

from __future__ import annotations

import os
import sys
from dataclasses import replace

from ledgepose.geometry.cross_section import CrossSectionModel, default_cross_section_model

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig, default_geometry_config


def _est(cross_section: bool, runtime: str, threads: int) -> LedgePoseEstimator:
    k = int(os.environ["XSK"]) if cross_section and os.environ.get("XSK") else None
    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads, config=PipelineConfig(min_score=0.0),
        geometry_config=replace(default_geometry_config(), cross_section=cross_section,
                                cross_section_candidates=k))


def off(runtime="onnx", threads=1):
    return _est(False, runtime, threads)


def on(runtime="onnx", threads=1):
    path = os.environ.get("XSW")
    model = CrossSectionModel.load(path) if path else default_cross_section_model()
    if os.environ.get("XSRW"):
        model.rank_weight = float(os.environ["XSRW"])
    sys.modules["ledgepose.geometry.estimate"].default_cross_section_model = lambda: model
    return _est(True, runtime, threads)


def current(runtime="onnx", threads=1):
    """The shipped estimator at its own threshold (what the pipeline bench runs)."""
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads)


def previous(runtime="onnx", threads=1):
    """The same without the cross-section re-ranking (the estimator of the last session)."""
    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads,
        geometry_config=replace(default_geometry_config(), cross_section=False))
