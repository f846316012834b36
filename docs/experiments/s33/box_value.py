"""What a better box is worth to the geometry stage: the learned rule's first pair, right or
not, on the ``train rerank-rule`` trainer's detector-box frames (the pipeline bench's kind,
the shipped detector's best box and angle prior, the search's best eight pairs measured),
searched in another box.

usage: python box_value.py MODE N SEED
  MODE det: the detector's box (and a table by its IoU with the truth);
       true: the true box; mixA: the detector's box moved a fraction A of the way to it.
"""

import sys
from dataclasses import replace

import numpy as np


def iou(a, b):
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - iw * ih
    return iw * ih / max(u, 1e-9)


def main():
    import cv2
    import torch
    from ledgepose.geometry.cross_section import default_cross_section_model

    from ledgepose.train import cross_section as xs_train
    from ledgepose.train import rerank_rule as rr

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    mode, n, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    g = xs_train.candidates_estimator().geometry_config
    k = 8
    cfg = replace(g, alternatives=k, cross_section_candidates=k,
                  search=replace(g.search, alternative_max_gap=np.inf))
    ious = []

    def scenes():
        for sc, b, prior in xs_train.detector_scenes(seed, range(n)):
            b, t = np.asarray(b, float), np.asarray(sc.ledge.box, float)
            box = {"det": b, "true": t}.get(mode)
            if box is None:
                box = b + float(mode[3:]) * (t - b)
            ious.append(iou(b, t))
            yield sc, tuple(box), prior

    rows = rr._estimate_rows(scenes(), cfg, k)
    rule = default_cross_section_model().rule
    first = np.array([bool(r[int(np.argmax(rule.scores(f[:c])))]) for f, _, r, c in rows])
    anyr = np.array([bool(r[:c].any()) for _, _, r, c in rows])
    print(f"{mode}: {len(rows)} boxes, first pair right {first.sum()}, a right one among the "
          f"best eight {anyr.sum()}")
    if mode == "det" and len(ious) == len(rows):
        io = np.array(ious)
        for lo, hi in [(0, 0.3), (0.3, 0.5), (0.5, 0.7), (0.7, 0.85), (0.85, 1.01)]:
            m = (io >= lo) & (io < hi)
            print(f"  detector box IoU {lo}-{min(hi, 1)}: {m.sum()} boxes, first right "
                  f"{first[m].mean():.3f}, any {anyr[m].mean():.3f}")


if __name__ == "__main__":
    main()
