"""Is the detector's top box biased? On the detector bench's main frames with a ledge, the
top box matched to the truth (IoU >= 0.3): each side's error (predicted - true, pixels) and
the box's thickness across its thin side against the truth's, by how thin the true box is
(its short side over its long side).

usage: python box_bias.py   (the detector bench's 550 main frames, seed 777)
"""

from __future__ import annotations

import numpy as np

from ledgepose.bench.detector import render_samples
from ledgepose.detector import LedgeDetector


def iou(a: np.ndarray, b: np.ndarray) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def main() -> None:
    samples = [s for s in render_samples(550, 0, 0) if len(s.boxes)]
    det = LedgeDetector.from_pretrained(runtime="onnx", threads=2)
    rows = []
    for s in samples:
        d = det(s.frame)
        if not d:
            continue
        b, t = np.asarray(d[0].box), np.asarray(s.boxes[0])
        if iou(b, t) < 0.3:
            continue
        tw, th = t[2] - t[0], t[3] - t[1]
        thin_x = tw < th  # the thin side is along x
        aspect = min(tw, th) / max(tw, th)
        thick_pred = (b[2] - b[0]) if thin_x else (b[3] - b[1])
        thick_true = tw if thin_x else th
        rows.append((aspect, thick_pred / thick_true, iou(b, t), *(b - t)))
    r = np.asarray(rows)
    print(f"{len(r)} matched top boxes of {len(samples)} ledge frames")
    for lo, hi in ((0, 0.1), (0.1, 0.25), (0.25, 0.5), (0.5, 1.01)):
        m = (r[:, 0] >= lo) & (r[:, 0] < hi)
        if not m.any():
            continue
        q = r[m]
        print(f"aspect {lo:.2f}-{hi:.2f}: {m.sum():3d} boxes; thickness pred / true median "
              f"{np.median(q[:, 1]):.2f} (p25 {np.percentile(q[:, 1], 25):.2f}, p75 "
              f"{np.percentile(q[:, 1], 75):.2f}); IoU median {np.median(q[:, 2]):.2f}; side "
              f"errors median x1 {np.median(q[:, 3]):+.1f} y1 {np.median(q[:, 4]):+.1f} x2 "
              f"{np.median(q[:, 5]):+.1f} y2 {np.median(q[:, 6]):+.1f} px")


if __name__ == "__main__":
    main()
