"""The shipped estimator with more of the pair search's candidates measured for the
verifier (`PipelineConfig.pair_alternatives`, 3 shipped): `LP_ALTS=K`; and the search's gap
rule (`SearchConfig.alternative_max_gap`, 1.0 shipped) off with `LP_NO_GAP=1`, or another gap
with `LP_GAP=G`; `LP_RETRY=R` sets `PipelineConfig.retry_growth` (0 shipped).

usage: PYTHONPATH=docs/experiments/s38 LP_ALTS=5 ledgepose bench pipeline --estimator alts:make ...
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from typing import Any


def make(runtime: str = "onnx", threads: int = 1) -> Any:
    from ledgepose.batch import default_estimator

    est = default_estimator(runtime=runtime, threads=threads)
    est.config = replace(est.config, pair_alternatives=int(os.environ.get("LP_ALTS", "3")),
                         retry_growth=float(os.environ.get("LP_RETRY", "0")))
    gap = math.inf if os.environ.get("LP_NO_GAP") == "1" else os.environ.get("LP_GAP")
    if gap is not None:
        g = est.geometry_config
        est.geometry_config = replace(g, search=replace(g.search,
                                                         alternative_max_gap=float(gap)))
    return est
