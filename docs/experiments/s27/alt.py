"""Factories for `ledgepose bench pipeline --estimator alt:NAME` (PYTHONPATH=docs/experiments/s27):
the shipped estimator with every pose returned (`min_score=0`), choosing among more of the
pair search's pairs of a box.

shipped: as shipped (3 pairs within a ranker-logit gap of 1.0).
alt: $ALT_K pairs (`PipelineConfig.pair_alternatives`, default 3) within a ranker-logit gap
of $ALT_GAP (`SearchConfig.alternative_max_gap`, default 1.0; `inf`: any).
looks1 / looks2: the shipped estimator at its own threshold searching only the best one /
two detections (`PipelineConfig.max_candidates`; shipped: 3).
looks: every pose returned, searching the best $LOOKS detections.
models: every pose returned, with the model files $XSW (cross-section) / $EOW (edge
offsets) in place of the shipped ones.
capped: every pose returned, each crop's segments cut to the $CAP longest.
penalty: every pose returned; a further pair must beat the first by $ALT_PENALTY.
finelsd: every pose returned; LSD at $FINE_SCALE where the widest ledge is under $FINE_MAX_PX.
"""

from __future__ import annotations

import os
from dataclasses import replace

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig, default_geometry_config


def shipped(runtime="onnx", threads=1):
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


def alt(runtime="onnx", threads=1):
    k = int(os.environ.get("ALT_K", "3"))
    gap = float(os.environ.get("ALT_GAP", "1.0"))
    g = default_geometry_config()
    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads,
        config=PipelineConfig(min_score=0.0, pair_alternatives=k),
        geometry_config=replace(g, search=replace(g.search, alternative_max_gap=gap)))


def looks1(runtime="onnx", threads=1):
    """The shipped estimator at its own threshold with only the best detection searched
    (`PipelineConfig.max_candidates=1`): the latency-bounded setting."""
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(max_candidates=1))


def looks2(runtime="onnx", threads=1):
    """... with the best two detections searched (`max_candidates=2`)."""
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(max_candidates=2))


def looks(runtime="onnx", threads=1):
    """Every pose returned, with the best $LOOKS detections searched (`max_candidates`)."""
    return LedgePoseEstimator.from_pretrained(
        runtime=runtime, threads=threads,
        config=PipelineConfig(min_score=0.0, max_candidates=int(os.environ["LOOKS"])))


def models(runtime="onnx", threads=1):
    """Every pose returned, with the cross-section model $XSW and / or the edge offset
    model $EOW (files) in place of the shipped ones."""
    from geo_models import use_models

    use_models(os.environ.get("XSW"), os.environ.get("EOW"))
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


def capped(runtime="onnx", threads=1):
    """Every pose returned, with each crop's LSD / FLD segments cut to the $CAP longest."""
    import importlib

    import numpy as np

    mod = importlib.import_module("ledgepose.geometry.estimate")
    detect = mod.detect_segments
    cap = int(os.environ["CAP"])

    def longest(*args, **kwargs):
        seg = detect(*args, **kwargs)
        if len(seg) <= cap:
            return seg
        length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
        return seg[np.sort(np.argsort(-length, kind="stable")[:cap])]

    mod.detect_segments = longest
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


class _AltPenalty:
    """The shipped verifier with $ALT_PENALTY taken off the probability of every pair but
    the first of a box (rows 1.. of one call are a box's further pairs)."""

    def __init__(self, verifier, penalty: float) -> None:
        self._v, self._m = verifier, penalty

    def __getattr__(self, name):
        return getattr(self._v, name)

    def __call__(self, *args):
        import numpy as np

        p = np.asarray(self._v(*args), np.float64).reshape(-1).copy()
        p[1:] = np.clip(p[1:] - self._m, 0.0, 1.0)
        return p


def penalty(runtime="onnx", threads=1):
    """Every pose returned; a further pair of a box must beat the first by $ALT_PENALTY."""
    est = LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                             config=PipelineConfig(min_score=0.0))
    est.verifier = _AltPenalty(est.verifier, float(os.environ["ALT_PENALTY"]))
    return est


def finelsd(runtime="onnx", threads=1):
    """Every pose returned; LSD at scale $FINE_SCALE where the widest ledge the camera and
    altitude allow is under $FINE_MAX_PX pixels (the pipeline's scale elsewhere)."""
    import importlib
    from dataclasses import replace as _replace

    mod = importlib.import_module("ledgepose.geometry.estimate")
    configs = mod._segment_configs
    scale, max_px = float(os.environ["FINE_SCALE"]), float(os.environ["FINE_MAX_PX"])

    def fine(cfg, shape, wr):
        out = configs(cfg, shape, wr)
        return [_replace(c, lsd_scale=scale) for c in out] if wr[1] < max_px else out

    mod._segment_configs = fine
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))
