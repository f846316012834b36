"""The tracker's evidence model on `ledgepose bench track --negatives N --json` reports:
each pose's log-odds taken against a centre C instead of 0.5 (``logit(score) - logit(C)``:
a pose scored above C counts for its track), and a bonus B for each pose that agrees with a
track it did not start (consistency over frames is evidence of its own). Patched into the
shipped tracker (`ledgepose.track._logit`, `_Track.correct`) for the run.

usage: python evidence_grid.py REPORT.json [REPORT2.json ...]
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace

import ledgepose.track as T
from ledgepose.bench.track import score_rows

_LOGIT, _CORRECT = T._logit, T._Track.correct
STATE = {"c": 0.5, "b": 0.0}


def logit(p, cap):
    c = STATE["c"]
    return max(-cap, min(cap, _LOGIT(p, 1e9) - math.log(c / (1 - c))))


def correct(self, z, center, s_c, score, raw, cfg):
    _CORRECT(self, z, center, s_c, score, raw, cfg)
    self.evidence += STATE["b"]


T._logit, T._Track.correct = logit, correct


def main():
    sets = {p.split("/")[-1]: json.load(open(p))["data"] for p in sys.argv[1:]}
    base = T.TrackerConfig()
    grid = [(0.5, 0.0, base), (0.5, 0.5, base), (0.5, 1.0, base), (0.4, 0.0, base),
            (0.35, 0.0, base), (0.3, 0.0, base), (0.4, 0.5, base), (0.35, 0.5, base),
            (0.5, 1.0, replace(base, min_evidence=2.0)),
            (0.4, 0.5, replace(base, min_evidence=2.0)),
            (0.35, 0.0, replace(base, min_score=0.25)), (0.3, 0.0, replace(base, min_score=0.2))]
    print("| C | B | config | " + " | ".join(f"{k}: right / wrong / false on empty" for k in sets)
          + " |")
    print("|---|---|---|" + "---|" * len(sets))
    for c, b, cfg in grid:
        STATE.update(c=c, b=b)
        cells = []
        for seqs in sets.values():
            r = score_rows(seqs, {"t": cfg})["t"]
            cells.append(f"{100 * r['right']:.1f} / {100 * r['wrong']:.1f} / "
                         f"{100 * (r['false_on_empty'] or 0):.1f}")
        diff = {k: v for k, v in vars(cfg).items() if getattr(base, k) != v}
        print(f"| {c} | {b} | {diff or 'shipped'} | " + " | ".join(cells) + " |", flush=True)
    STATE.update(c=0.5, b=0.0)
    cells = []
    for seqs in sets.values():
        r = score_rows(seqs, {"a": None})["a"]
        cells.append(f"{100 * r['right']:.1f} / {100 * r['wrong']:.1f} / "
                     f"{100 * (r['false_on_empty'] or 0):.1f}")
    print("| estimator alone | | | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
