"""Near-axis ledges: does the detector pick the ledge's band better in the frame turned by
45 degrees (where its ledges run diagonally)? For rendered ledge frames whose ledge lies
within MAXDEV deg of an image axis, the top box of the frame and the top box of the frame
turned by 45 deg about its centre (expanded so nothing is cut, the box centre turned back):
is the box centre on the ledge (its distance from the true centre line under half the true
width + 2 px), and how far is it, in true widths?

usage: python rot_probe.py SEED N [MAXDEV]   (e.g. 930000 400 10)
"""

from __future__ import annotations

import sys

import cv2
import numpy as np

from ledgepose.detector import LedgeDetector
from ledgepose.synth.thermal import render_scene

_PRESETS = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80")


def axis_dev(a: float) -> float:
    return min(a % 90.0, 90.0 - a % 90.0)


def turned(frame: np.ndarray, deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The frame turned by ``deg`` about its centre on an expanded canvas (the frame's median
    outside), and the 2x3 map from turned pixels back to the frame's."""
    h, w = frame.shape
    m = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), deg, 1.0)
    c, s = abs(m[0, 0]), abs(m[0, 1])
    nw, nh = int(np.ceil(w * c + h * s)), int(np.ceil(w * s + h * c))
    m[0, 2] += (nw - w) / 2
    m[1, 2] += (nh - h) / 2
    out = cv2.warpAffine(frame.astype(np.float32), m, (nw, nh), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=float(np.median(frame)))
    return out, cv2.invertAffineTransform(m)


def near_axis_scenes(seed: int, maxdev: float):
    """Rendered ledge scenes (seeds ``seed``, ``seed + 1``, ..., the 382x288 lenses in
    turn) whose ledge lies within ``maxdev`` deg of an image axis, without end."""
    i = 0
    while True:
        sc = render_scene(seed + i, preset=_PRESETS[i % 3], negative=False)
        i += 1
        if sc.ledge is not None and axis_dev(sc.ledge.orientation_deg) <= maxdev:
            yield sc


def main() -> None:
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    maxdev = float(sys.argv[3]) if len(sys.argv) > 3 else 10.0
    det = LedgeDetector.from_pretrained(runtime="onnx", threads=1, score_threshold=0.05)
    rows = []
    for sc in near_axis_scenes(seed, maxdev):
        if len(rows) >= n:
            break
        e = np.asarray(sc.ledge.edges, np.float64)
        mid = 0.5 * (e[0] + e[1])  # centre line (undistorted px; distortion ignored here)
        p, q = mid[:2], mid[2:]
        nrm = np.array([-(q - p)[1], (q - p)[0]]) / np.linalg.norm(q - p)

        def dist(c: np.ndarray, p: np.ndarray = p, nrm: np.ndarray = nrm) -> float:
            return abs(float((c - p) @ nrm))

        got = []
        for deg in (0.0, 45.0):
            img, back = (sc.frame.astype(np.float32), None) if deg == 0 else turned(sc.frame, deg)
            d = det(img)
            if not d:
                got.append(np.nan)
                continue
            b = d[0].box
            c = np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])
            if back is not None:
                c = back[:, :2] @ c + back[:, 2]
            got.append(dist(c))
        rows.append((sc.ledge.width_px, *got))
    r = np.asarray(rows)
    w = r[:, 0]
    for k, name in ((1, "frame"), (2, "turned 45 deg")):
        on = np.nan_to_num(r[:, k], nan=1e9) < w / 2 + 2
        print(f"{name:14s} top box centre on the ledge {on.sum()} / {len(r)}; "
              f"distance / width median {np.nanmedian(r[:, k] / w):.2f}, "
              f"no box {np.isnan(r[:, k]).sum()}")
    a = np.nan_to_num(r[:, 1], nan=1e9) < w / 2 + 2
    b = np.nan_to_num(r[:, 2], nan=1e9) < w / 2 + 2
    print(f"on in both {np.sum(a & b)}, frame only {np.sum(a & ~b)}, turned only {np.sum(~a & b)}")


if __name__ == "__main__":
    main()
