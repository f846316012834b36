"""Near-axis ledges: the detector run a second time on a zoomed window around its top box.
For rendered ledge frames whose ledge lies within MAXDEV deg of an image axis: the top box,
then the detector on a window of 1/ZOOM of the frame's size centred on the box (clamped
inside the frame; the network sees it at ZOOM x the resolution), its top box mapped back;
the across-axis extent of the zoomed box (rows for a horizontal ledge, columns for a
vertical one) replaces the first box's. Is the box's centre on the ledge (within half the
true width + 2 px of the centre line), and its IoU with the true box?

usage: python zoom_probe.py SEED N [MAXDEV] [ZOOM]   (e.g. 930000 300 10 2)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ledgepose.detector import LedgeDetector

sys.path.insert(0, str(Path(__file__).parent))
from rot_probe import axis_dev, near_axis_scenes  # noqa: E402


def iou(a: np.ndarray, b: np.ndarray) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def zoomed(det: LedgeDetector, frame: np.ndarray, box: np.ndarray, angle: float, zoom: float
           ) -> np.ndarray | None:
    h, w = frame.shape
    cw, ch = int(round(w / zoom)), int(round(h / zoom))
    cx, cy = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
    x0 = int(np.clip(round(cx - cw / 2), 0, w - cw))
    y0 = int(np.clip(round(cy - ch / 2), 0, h - ch))
    d = det(frame[y0:y0 + ch, x0:x0 + cw])
    if not d:
        return None
    b = np.asarray(d[0].box) + [x0, y0, x0, y0]
    out = box.copy()
    if axis_dev(angle) == angle % 90.0 and (angle % 180.0) < 45 or angle % 180.0 > 135:
        out[1], out[3] = b[1], b[3]  # near-horizontal: rows from the zoomed box
    else:
        out[0], out[2] = b[0], b[2]
    return out


def main() -> None:
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    maxdev = float(sys.argv[3]) if len(sys.argv) > 3 else 10.0
    zoom = float(sys.argv[4]) if len(sys.argv) > 4 else 2.0
    det = LedgeDetector.from_pretrained(runtime="onnx", threads=1, score_threshold=0.05)
    rows = []
    for sc in near_axis_scenes(seed, maxdev):
        if len(rows) >= n:
            break
        d = det(sc.frame)
        if not d:
            continue
        e = np.asarray(sc.ledge.edges, np.float64)
        mid = 0.5 * (e[0] + e[1])
        p, q = mid[:2], mid[2:]
        nrm = np.array([-(q - p)[1], (q - p)[0]]) / np.linalg.norm(q - p)
        tb = np.asarray(sc.ledge.box, np.float64)
        b0 = np.asarray(d[0].box, np.float64)
        b1 = zoomed(det, sc.frame, b0, d[0].angle_deg, zoom)
        row = [sc.ledge.width_px]
        for b in (b0, b1):
            if b is None:
                row += [np.nan, 0.0]
                continue
            c = np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])
            row += [abs(float((c - p) @ nrm)), iou(b, tb)]
        rows.append(row)
    r = np.asarray(rows)
    w = r[:, 0]
    for k, name in ((1, "top box"), (3, f"zoomed x{zoom:g}")):
        on = np.nan_to_num(r[:, k], nan=1e9) < w / 2 + 2
        print(f"{name:12s} centre on the ledge {on.sum()} / {len(r)}; IoU median "
              f"{np.median(r[:, k + 1]):.2f}, >= 0.5 {np.sum(r[:, k + 1] >= 0.5)}; "
              f"no box {np.isnan(r[:, k]).sum()}")


if __name__ == "__main__":
    main()
