"""Where the estimator's slow frames come from: the shipped estimator (onnxruntime, one
thread, torch on one thread) on N rendered Optris frames (the pipeline bench's kind, seeds
from 900000), per frame its time, how many boxes the geometry stage looked in, the crops'
area, the segments found, and the stage times; the slowest frames and the median by the
number of looks.

usage: python latency_looks.py N
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch

import ledgepose as lp
from ledgepose.synth.thermal import render_scene

PRESETS = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80")


def main() -> None:
    torch.set_num_threads(1)
    est = lp.LedgePoseEstimator.from_pretrained(runtime="onnx", threads=1)
    n = int(sys.argv[1])
    scenes = [render_scene(900000 + i, preset=PRESETS[i % 3], negative=False) for i in range(n)]
    for sc in scenes[:5]:  # warm-up: sessions, lazy imports
        est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m)
    rows = []
    for sc in scenes:
        t = time.perf_counter()
        _, dbg = est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m, return_debug=True)
        ms = 1e3 * (time.perf_counter() - t)
        crops = [c for c in dbg.crops if c is not None]
        area = sum((c[2] - c[0]) * (c[3] - c[1]) for c in crops) / 1e3
        nseg = sum(len(g.get("segments", [])) for g in dbg.geometry if isinstance(g, dict))
        tm = dbg.timings_ms
        rows.append((ms, len(dbg.crops), area, nseg, tm.get("segments", 0.0),
                     tm.get("search", 0.0), tm.get("refine", 0.0), tm.get("detector", 0.0)))
    a = np.array(rows)
    head = "ms looks crop_kpx segments segments_ms search_ms refine_ms detector_ms"
    print("slowest frames:\n" + head)
    for i in np.argsort(-a[:, 0])[:10]:
        print(" ".join(f"{v:8.1f}" for v in a[i]))
    print("median:\n" + " ".join(f"{v:8.1f}" for v in np.median(a, 0)))
    print(f"p50 {np.percentile(a[:, 0], 50):.1f} ms, p99 {np.percentile(a[:, 0], 99):.1f} ms")
    for k in sorted(set(a[:, 1].astype(int))):
        m = a[:, 1] == k
        print(f"{k} look(s): {m.sum()} frames, median {np.median(a[m, 0]):.1f} ms, "
              f"p99 {np.percentile(a[m, 0], 99):.1f} ms")


if __name__ == "__main__":
    main()
