"""Re-choose UNVERIFIED_MIN_SCORE: poses found without a camera (or without an altitude),
scored detector x geometry, judged by back-projecting their raw-pixel edges with the true
camera and altitude (the bench's criterion: orientation < 2 deg, width < 10 %).

usage: python unverified.py N NEG SEED OUT.json
"""
import json
import sys
import time

import numpy as np
from ledgepose.geometry.projection import back_project

import ledgepose as lp
from ledgepose.bench.pipeline import pose_is_right, render_bench_set
from ledgepose.pipeline import PipelineConfig

n, neg, seed, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
t0 = time.time()
data = render_bench_set(n, neg, seed)
print(f"rendered {n}+{neg} frames of seed {seed} in {time.time() - t0:.0f} s", flush=True)
est = lp.LedgePoseEstimator.from_pretrained(config=PipelineConfig(min_score=0.0))
rows = []
for i, frame in enumerate(data["frames"]):
    c = data["cameras"][i]
    cam = lp.Camera(**{k: v for k, v in c.items() if k != "dist"}, dist=tuple(c["dist"]))
    alt = float(data["altitude_m"][i])
    row = {"positive": bool(data["positive"][i])}
    for mode, kw in (("nocam", {}), ("noalt", {"camera": cam})):
        pose = est(frame, **kw)
        if pose is None:
            row[mode] = None
            continue
        edges = np.asarray(pose.edges, np.float64)
        und = mode == "noalt"  # with a camera the edges are undistorted pixels already
        bp = back_project(edges, cam, alt, undistorted=und)
        ok = row["positive"] and pose_is_right(float(bp.orientation_deg), float(bp.width_m),
                                               data["orientation_deg"][i], data["width_m"][i])
        row[mode] = [float(pose.score), bool(ok)]
    rows.append(row)
    if (i + 1) % 100 == 0:
        print(f"  {i + 1}/{len(data['frames'])} frames, {time.time() - t0:.0f} s", flush=True)
json.dump(rows, open(out, "w"))
pos = np.array([r["positive"] for r in rows])
for mode in ("nocam", "noalt"):
    print(f"\n{mode}: threshold | right of {pos.sum()} | false of {(~pos).sum()}")
    for thr in (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5):
        right = sum(1 for r in rows if r["positive"] and r[mode] and r[mode][0] >= thr
                    and r[mode][1])
        false = sum(1 for r in rows if not r["positive"] and r[mode] and r[mode][0] >= thr)
        print(f"  {thr:.2f} | {right} ({100 * right / pos.sum():.1f} %) | {false} "
              f"({100 * false / (~pos).sum():.1f} %)")
