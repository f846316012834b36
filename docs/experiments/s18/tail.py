"""Where the pipeline's latency tail comes from: geometry passes per frame, crop areas and
the slowest frames' stages, on the pipeline bench's frames (its ``--cache`` file).

usage: python tail.py [bench_cache.npz]
"""

import sys
import time

import cv2
import numpy as np
import torch

import ledgepose as lp
from ledgepose.bench.pipeline import _cached_set

torch.set_num_threads(1)
cv2.setNumThreads(1)
cache = sys.argv[1] if len(sys.argv) > 1 else "bp_900000_300_100.npz"
d = _cached_set(cache, 300, 100, 900000)
est = lp.LedgePoseEstimator.from_pretrained(threads=1)
cams = [lp.Camera(**{k: v for k, v in c.items() if k != "dist"}, dist=tuple(c["dist"]))
        for c in d["cameras"]]
for i in range(10):
    est(d["frames"][i], camera=cams[i], altitude_m=d["altitude_m"][i])
rows = []
for i, f in enumerate(d["frames"]):
    t = time.perf_counter()
    pose, dbg = est(f, camera=cams[i], altitude_m=d["altitude_m"][i], return_debug=True)
    ms = 1e3 * (time.perf_counter() - t)
    crops = [c for c in dbg.crops if c is not None]
    area = sum((c[2] - c[0]) * (c[3] - c[1]) for c in crops)
    rows.append((ms, len(crops), area, dict(est.last_timings), bool(d["positive"][i])))
ms = np.array([r[0] for r in rows])
n = np.array([r[1] for r in rows])
area = np.array([r[2] for r in rows])
print(f"p50 {np.percentile(ms, 50):.1f} p90 {np.percentile(ms, 90):.1f} "
      f"p99 {np.percentile(ms, 99):.1f}")
for k in range(5):
    m = n == k
    if m.any():
        print(f"{k} passes: {m.sum()} frames, mean {ms[m].mean():.1f} ms, p90 "
              f"{np.percentile(ms[m], 90):.1f}, mean crop area {area[m].mean() / max(k, 1):.0f}"
              f" px per pass")
for j in np.argsort(ms)[::-1][:8]:
    stages = {k: round(v, 1) for k, v in rows[j][3].items()}
    print(j, f"{ms[j]:.1f} ms", n[j], area[j], stages, rows[j][4])
print("correlation of latency and crop area", np.corrcoef(ms, area)[0, 1])
