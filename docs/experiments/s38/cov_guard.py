"""A guard on the cross-section re-ranking: it may not put ahead of the search's first pair
a candidate whose coverage of the box is under R times the first's while the first leads it
by at least G in the learned ranker's logit (seen on a FLIR Boson frame: the ledge's
511 px edges, coverage 0.91, logit 6.47, demoted to fourth behind three 100 px pairs
sharing one of its edges, coverage 0.39-0.42, logits 4.98-5.14, so that the verifier never
saw it). `LP_COV_RATIO` (R; 0: the shipped re-ranking) and `LP_COV_GAP` (G).

usage: PYTHONPATH=docs/experiments/s38 LP_COV_RATIO=0.6 LP_COV_GAP=1 \\
    ledgepose bench pipeline --estimator cov_guard:make ...
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np

STATS = {"calls": 0, "guarded": 0}


def guarded(orig, ratio: float, gap: float):
    def rerank(image, edges, box, nadir, model, terms=None, width_range_px=None):
        order, dbg = orig(image, edges, box, nadir, model, terms, width_range_px)
        STATS["calls"] += 1
        if ratio <= 0 or not terms or "coverage" not in terms or "ranker_logit" not in terms:
            return order, dbg
        cov, logit = np.asarray(terms["coverage"]), np.asarray(terms["ranker_logit"])
        first = int(order[0])
        if first != 0 and cov[first] < ratio * cov[0] and logit[0] - logit[first] >= gap:
            STATS["guarded"] += 1
            order = [0] + [int(i) for i in order if int(i) != 0]
        return order, dbg
    return rerank


def make(runtime: str = "onnx", threads: int = 1) -> Any:
    import ledgepose.geometry  # noqa: F401  (the package binds the module's names)

    from ledgepose.batch import default_estimator

    ge = sys.modules["ledgepose.geometry.estimate"]
    ratio = float(os.environ.get("LP_COV_RATIO", "0"))
    gap = float(os.environ.get("LP_COV_GAP", "0"))
    if not getattr(ge.rerank_order, "_guarded", False):
        ge.rerank_order = guarded(ge.rerank_order, ratio, gap)
        ge.rerank_order._guarded = True
    return default_estimator(runtime=runtime, threads=threads)
