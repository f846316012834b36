"""What the re-ranked first candidate is when it is wrong but a right one is among the
best eight: its orientation and width errors, and the right candidate's, in the shipped
detector's boxes (or true boxes).

usage: python wrong_first.py KIND N SEED     (KIND: true | detector)
"""

import sys

import numpy as np

from ledgepose.train import cross_section as XT
from ledgepose.train import rerank_rule as RR

ERR = []
_right = XT._right


def right(pose, t):
    d = abs((pose.orientation_deg - t.orientation_deg + 90.0) % 180.0 - 90.0)
    ERR.append((d, (pose.width_m - t.width_m) / t.width_m, t.width_px if hasattr(t, "width_px")
                else np.nan))
    return _right(pose, t)


XT._right = right

if __name__ == "__main__":
    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    kind, n, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    fn = RR._true_rows if kind == "true" else RR._detector_rows
    rows = fn(seed, list(range(n)), 8)
    err = np.array(ERR)
    from ledgepose.geometry.cross_section import default_cross_section_model

    rule = default_cross_section_model().rule
    pos = 0
    cases = []
    for feats, _scores, rt, c in rows:
        e = err[pos:pos + c]
        pos += c
        first = int(np.argmax(rule.scores(feats[:c])))
        if not rt[first] and rt[:c].any():
            j = int(np.argmax(rt[:c]))
            cases.append((e[first, 0], e[first, 1], e[j, 1], first, j))
    cases = np.array(cases)
    print(f"{len(rows)} boxes; first wrong with a right among 8: {len(cases)}")
    ow, w = cases[:, 0], cases[:, 1]
    print(f"  first's orientation error > 2 deg: {(ow > 2).sum()}")
    ok = ow <= 2
    print(f"  orientation right, width error (first) quantiles: "
          f"{np.round(np.quantile(w[ok], [0.1, 0.25, 0.5, 0.75, 0.9]), 3)}")
    print(f"  |width err| 10-25 %: {((np.abs(w) >= .1) & (np.abs(w) < .25) & ok).sum()}, "
          f">= 25 %: {((np.abs(w) >= .25) & ok).sum()}; wider {(w[ok] > 0).sum()}, narrower "
          f"{(w[ok] < 0).sum()}")
    print(f"  place of the right one in the search's order: "
          f"{np.bincount(cases[:, 4].astype(int), minlength=8)}")
