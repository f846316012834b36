"""Where the returned pose's centre line lies in its detector box: the distance (px) of the
box centre from the pose's centre line, for right and wrong poses (every pose returned), by
the ledge's angle to the nearest image axis; and from the true centre line.

usage: python diag.py SEED N   (the pipeline bench's ledge frames of SEED)
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from ledgepose.batch import default_estimator, with_overrides
from ledgepose.bench.pipeline import _PRESETS_382, pose_is_right
from ledgepose.synth.thermal import render_scene


def line_distance(edges, point) -> float:
    """Distance of ``point`` from the centre line of two edges ``((x1, y1, x2, y2), ...)``."""
    e = np.asarray(edges, np.float64).reshape(2, 4)
    p1, p2 = 0.5 * (e[0, :2] + e[1, :2]), 0.5 * (e[0, 2:] + e[1, 2:])
    if np.dot(e[0, 2:] - e[0, :2], e[1, 2:] - e[1, :2]) < 0:  # opposite directions
        p1, p2 = 0.5 * (e[0, :2] + e[1, 2:]), 0.5 * (e[0, 2:] + e[1, :2])
    t = (p2 - p1) / max(np.linalg.norm(p2 - p1), 1e-12)
    d = np.asarray(point, np.float64) - p1
    return float(abs(d[0] * t[1] - d[1] * t[0]))


def main() -> None:
    torch.set_num_threads(1)
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    est = with_overrides(default_estimator(runtime="onnx", threads=1), 0.0)
    rows = []
    for i in range(n):
        sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
        led = sc.ledge
        pose, dbg = est(sc.frame, return_debug=True, camera=sc.camera, altitude_m=sc.altitude_m)
        if pose is None:
            continue
        b = np.asarray(pose.box, np.float64)
        c = 0.5 * (b[:2] + b[2:])
        true_edges = np.asarray(led.edges, np.float64)
        rows.append({"ok": pose_is_right(pose.orientation_deg, pose.width_m, led.orientation_deg,
                                         led.width_m),
                     "d": line_distance(pose.edges, c), "w": pose.width_px,
                     "d_true": line_distance(true_edges, c),
                     "angle": float(abs((led.orientation_deg + 45.0) % 90.0 - 45.0)),
                     "score": pose.score, "box": float(np.hypot(*(b[2:] - b[:2])))})
    for lo, hi in ((0, 15), (15, 30), (30, 46)):
        sel = [r for r in rows if lo <= r["angle"] < hi]
        for ok in (True, False):
            s = [r for r in sel if r["ok"] == ok]
            if not s:
                continue
            d = np.array([r["d"] for r in s])
            rel = np.array([r["d"] / r["box"] for r in s])
            dt = [r["d_true"] for r in s if r["d_true"] is not None]
            print(f"{lo}-{hi} deg {'right' if ok else 'wrong'}: {len(s)} poses; box centre to "
                  f"the pose's centre line px median {np.median(d):.1f} p90 "
                  f"{np.percentile(d, 90):.1f} max {d.max():.1f}; / box diagonal median "
                  f"{np.median(rel):.3f} p90 {np.percentile(rel, 90):.3f}"
                  + (f"; to the true line median {np.median(dt):.1f}" if dt else ""))


if __name__ == "__main__":
    main()
