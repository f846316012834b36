"""A pixel budget for LSD in the pipeline's crops: where a crop holds more than MAXPX pixels
at LSD's scale, the scale shrinks so that it holds MAXPX (floored to 0.05 steps, at least
MINSCALE), for the latency tail of large crops. An estimator factory for the pipeline bench:

    MAXPX=20000 ledgepose bench pipeline ... --estimator lsd_budget:factory
    (with PYTHONPATH=docs/experiments/s37; MAXPX=0: the shipped stage)
"""

from __future__ import annotations

import importlib
import math
import os
from dataclasses import replace

# the module itself (the package's ``estimate`` attribute is the function)
ge = importlib.import_module("ledgepose.geometry.estimate")

_ORIG = ge._segment_configs


def _budgeted(cfg, shape, wr):
    out = _ORIG(cfg, shape, wr)
    maxpx = float(os.environ.get("MAXPX", "0"))
    if maxpx <= 0:
        return out
    floor = float(os.environ.get("MINSCALE", "0.35"))
    area = float(shape[0] * shape[1])
    res = []
    for sc in out:
        if "lsd" in sc.detector and area * sc.lsd_scale ** 2 > maxpx:
            s = max(floor, math.floor(20 * math.sqrt(maxpx / area)) / 20)
            sc = replace(sc, lsd_scale=min(sc.lsd_scale, s))
        res.append(sc)
    return res


def factory(runtime: str = "onnx", threads: int = 1):
    from ledgepose.batch import default_estimator

    ge._segment_configs = _budgeted
    return default_estimator(runtime=runtime, threads=threads)
