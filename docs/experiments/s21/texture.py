"""FLD skipped on textured crops (an experiment, not the package).

On a textured roof LSD and FLD each return hundreds of short segments and cost 7-15 ms each
(a 363 x 312 crop: LSD 8.7 ms / 386 segments, FLD 7.6 ms / 704); the merge and the pair search
then pay for them too. FLD is there for faint or narrow ledge edges LSD misses; here it runs
only when LSD found at most ``max_lsd`` segments.

Factories for `ledgepose bench pipeline --estimator texture:NAME`
(PYTHONPATH=docs/experiments/s21).
"""

from __future__ import annotations

import importlib
from dataclasses import replace

import numpy as np
from ledgepose.geometry.segments import detect_segments as _detect

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig

E = importlib.import_module("ledgepose.geometry.estimate")
_P = {"max_lsd": None, "min_len": None}


def _patched(image, roi=None, config=None):
    if _P["max_lsd"] is None or config is None or config.detector != "lsd+fld":
        return _detect(image, roi, config)
    lsd = _detect(image, roi, replace(config, detector="lsd"))
    if len(lsd) > _P["max_lsd"]:
        if _P["min_len"]:
            keep = np.hypot(lsd[:, 2] - lsd[:, 0], lsd[:, 3] - lsd[:, 1]) >= _P["min_len"]
            lsd = np.ascontiguousarray(lsd[keep])
        return lsd
    return np.concatenate([lsd, _detect(image, roi, replace(config, detector="fld"))])


def _est(runtime, threads, max_lsd, min_len=None):
    E.detect_segments = _patched
    _P.update(max_lsd=max_lsd, min_len=min_len)
    return LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                              config=PipelineConfig(min_score=0.0))


def same(runtime="onnx", threads=1):
    """LSD then FLD as two calls, always both: the shipped segments (the check)."""
    return _est(runtime, threads, 10 ** 9)


def t200(runtime="onnx", threads=1):
    return _est(runtime, threads, 200)


def t300(runtime="onnx", threads=1):
    return _est(runtime, threads, 300)


def t300l8(runtime="onnx", threads=1):
    """... and LSD's segments under 8 px dropped there too."""
    return _est(runtime, threads, 300, 8.0)
