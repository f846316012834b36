"""Why the detector misses ledges near an image axis (an experiment; tuning seed 800000).

For N ledge frames of the pipeline bench's kind (`render_bench_set`'s scenes: the three
Optris lenses in turn), by the angle of the ledge to the nearest image axis: how often the
shipped detector's top box and any of its boxes reach IoU 0.5 with the truth, how often it
finds nothing (all at 0.40 for every box, without the near-axis threshold that this
measurement led to), and the scores and IoUs of the right top boxes. It also tries a
second pass on the frame rotated by 45 deg (where a near-axis ledge becomes diagonal): the
rotated box's diagonal nearer the predicted angle, mapped back, against the true centre
line.

usage: python near_axis.py [N] [SEED]
"""

from __future__ import annotations

import math
import sys

import cv2
import numpy as np
import torch
from ledgepose.geometry.lines import angle_diff_deg as adiff

import ledgepose as lp
from ledgepose.bench.pipeline import _PRESETS_382
from ledgepose.synth.thermal import render_scene
from ledgepose.train.det_metrics import box_iou_np

BUCKETS = [(0, 5), (5, 15), (15, 30), (30, 46)]


def iou(a, b):
    return float(box_iou_np(a, b)[0, 0])


def line_dist(p, seg):
    """Distance of point ``p`` from the infinite line through segment ``seg``."""
    x1, y1, x2, y2 = seg
    t = np.array([x2 - x1, y2 - y1]) / math.hypot(x2 - x1, y2 - y1)
    d = np.asarray(p, float) - np.array([x1, y1])
    return abs(d[0] * t[1] - d[1] * t[0])


def rotated_pass(det, frame, centre_line):
    """Distance of the back-rotated diagonal's midpoint from the centre line, and its angle."""
    h, w = frame.shape
    m = cv2.getRotationMatrix2D((w / 2, h / 2), 45, 1.0)
    rot = cv2.warpAffine(frame, m, (w, h), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    d = det(rot)
    if not d:
        return math.inf, math.inf
    b, a = d[0].box, d[0].angle_deg
    diags = [(b[0], b[1], b[2], b[3]), (b[0], b[3], b[2], b[1])]
    q = min(diags, key=lambda s: adiff(math.degrees(math.atan2(s[3] - s[1], s[2] - s[0])), a))
    mi = cv2.invertAffineTransform(m)
    p0, p1 = mi @ np.array([q[0], q[1], 1.0]), mi @ np.array([q[2], q[3], 1.0])
    return line_dist((p0 + p1) / 2, centre_line), math.degrees(
        math.atan2(p1[1] - p0[1], p1[0] - p0[0])) % 180


def main(n=300, seed=800000):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    # 0.40 for every box, as before the near-axis threshold this measurement led to
    det = lp.LedgeDetector.from_pretrained(threads=1, axis_score_threshold=None)
    rows = []
    for i in range(n):
        sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
        t = sc.ledge
        centre = (np.array(t.edges[0]) + np.array(t.edges[1])) / 2
        d = det(sc.frame)
        top = d[0] if d else None
        off = math.inf if top is None else line_dist(
            ((top.box[0] + top.box[2]) / 2, (top.box[1] + top.box[3]) / 2), centre)
        r_off, r_ang = rotated_pass(det, sc.frame, centre)
        rows.append({"ax": min(t.orientation_deg % 90, 90 - t.orientation_deg % 90),
                     "found": bool(d), "iou": iou(top.box, t.box) if top else 0.0,
                     "best_iou": max([iou(x.box, t.box) for x in d], default=0.0),
                     "score": top.score if top else 0.0, "off": off, "rot_off": r_off,
                     "rot_ang_err": math.inf if math.isinf(r_ang)
                     else float(adiff(r_ang, t.orientation_deg))})
    for lo, hi in BUCKETS:
        s = [r for r in rows if lo <= r["ax"] < hi]
        right = [r for r in s if r["iou"] >= 0.5]

        def frac(k, v, s=s):
            return np.mean([r[k] < v for r in s])

        missed = sum(not r["found"] for r in s)
        print(f"{lo}-{hi} deg from an axis: {len(s)} ledges; no box {missed}"
              f"; top box IoU >= 0.5 {len(right) / len(s):.2f} (any box "
              f"{np.mean([r['best_iou'] >= 0.5 for r in s]):.2f}); right top boxes: score "
              f"median {np.median([r['score'] for r in right]):.2f}, IoU median "
              f"{np.median([r['iou'] for r in right]):.2f}")
        print(f"    box centre within 3 / 6 / 12 px of the centre line {frac('off', 3):.2f} / "
              f"{frac('off', 6):.2f} / {frac('off', 12):.2f}; rotated pass's diagonal "
              f"{frac('rot_off', 3):.2f} / {frac('rot_off', 6):.2f} / {frac('rot_off', 12):.2f},"
              f" its angle within 2 deg {frac('rot_ang_err', 2):.2f}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
