"""How the shipped detector's boxes miss thin ledges (within AXIS deg of an image axis): for
each such ledge, the best-overlapping detection (score >= 0.05) against the truth: IoU, the
box's short side against the true one, the long side, and the offset of the centre across.

usage: python thin_boxes.py SEED N [AXIS]   (`ledgepose bench detector`'s main frames of
SEED, `render_samples(N, 0, 0, SEED)`; the bench uses 777: tune on another)
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from ledgepose.bench.detector import axis_group, render_samples
from ledgepose.detector import LedgeDetector


def iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - ix * iy
    return ix * iy / u if u > 0 else 0.0


def main() -> None:
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    axis = float(sys.argv[3]) if len(sys.argv) > 3 else 5.0
    det = LedgeDetector.from_pretrained(runtime="onnx")
    low = LedgeDetector.from_pretrained(runtime="onnx")
    low.config = replace(det.config, score_threshold=0.05, axis_score_threshold=None)
    rows = []
    for s in render_samples(n, 0, 0, seed):
        for box, ang in zip(s.boxes, s.angles, strict=True):
            dev = abs((ang + 45.0) % 90.0 - 45.0)
            if dev >= axis:
                continue
            dets = low(s.frame)
            if not dets:
                rows.append({"iou": 0.0})
                continue
            k = int(np.argmax([iou(d.box, box) for d in dets]))
            d = np.asarray(dets[k].box)
            horiz = (box[2] - box[0]) >= (box[3] - box[1])
            short_t = box[3] - box[1] if horiz else box[2] - box[0]
            short_p = d[3] - d[1] if horiz else d[2] - d[0]
            long_t = box[2] - box[0] if horiz else box[3] - box[1]
            long_p = d[2] - d[0] if horiz else d[3] - d[1]
            ct = 0.5 * ((box[1] + box[3]) if horiz else (box[0] + box[2]))
            cp = 0.5 * ((d[1] + d[3]) if horiz else (d[0] + d[2]))
            rows.append({"iou": iou(d, box), "score": dets[k].score, "short_t": short_t,
                         "short_ratio": short_p / short_t, "long_ratio": long_p / long_t,
                         "across": cp - ct, "group": axis_group(ang)})
    iou_ = np.array([r["iou"] for r in rows])
    print(f"{len(rows)} ledges within {axis} deg of an axis; best IoU >= 0.5: "
          f"{np.mean(iou_ >= 0.5):.3f}, >= 0.3: {np.mean(iou_ >= 0.3):.3f}")
    m = [r for r in rows if "short_ratio" in r]
    for name in ("short_t", "short_ratio", "long_ratio", "across", "score"):
        v = np.array([r[name] for r in m])
        print(f"  {name}: median {np.median(v):.3f}, p10 {np.percentile(v, 10):.3f}, "
              f"p90 {np.percentile(v, 90):.3f}")
    miss = [r for r in m if r["iou"] < 0.5]
    for name in ("short_t", "short_ratio", "long_ratio", "across"):
        v = np.array([r[name] for r in miss])
        if len(v):
            print(f"  IoU < 0.5 ({len(v)}): {name} median {np.median(v):.3f}, p10 "
                  f"{np.percentile(v, 10):.3f}, p90 {np.percentile(v, 90):.3f}")


if __name__ == "__main__":
    main()
