"""How far the width of the shipped estimator's poses misses, in pixels, on ledge frames whose
pose has its orientation right (every pose returned): the error (estimated - true, px, in
the undistorted image at the ledge) by the ledge's true width in pixels, and how many
poses a constant pixel offset would carry inside the 10 % criterion.

usage: python width_errors.py SEED N   (the pipeline bench's ledge frames of SEED)
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from ledgepose.geometry.lines import angle_diff_deg

from ledgepose.batch import default_estimator, with_overrides
from ledgepose.bench.pipeline import _PRESETS_382
from ledgepose.synth.thermal import render_scene


def main() -> None:
    torch.set_num_threads(1)
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    est = with_overrides(default_estimator(runtime="onnx", threads=1), 0.0)
    rows = []  # true width px, estimated / true width, score
    for i in range(n):
        sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
        pose = est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m)
        if pose is None or angle_diff_deg(pose.orientation_deg, sc.ledge.orientation_deg) >= 2:
            continue
        rows.append((sc.ledge.width_px, pose.width_m / sc.ledge.width_m, pose.score))
    w, r, s = (np.array(c) for c in zip(*rows, strict=True))
    err = (r - 1.0) * w
    print(f"{len(rows)} of {n} poses with the orientation right; right width "
          f"{np.mean(abs(r - 1) < 0.1):.3f}")
    for lo, hi in ((0, 8), (8, 12), (12, 20), (20, 40), (40, 1e9)):
        m = (w >= lo) & (w < hi)
        if m.any():
            e, d = err[m], r[m] - 1.0
            print(f"  width {lo}-{hi:g} px: {m.sum()} poses, error px median {np.median(e):+.2f}, "
                  f"p25 {np.percentile(e, 25):+.2f}, p75 {np.percentile(e, 75):+.2f}; "
                  f"right {np.mean(abs(d) < 0.1):.3f}; 10-25 % wide "
                  f"{np.mean((d >= 0.1) & (d < 0.25)):.3f}, narrow "
                  f"{np.mean((-d >= 0.1) & (-d < 0.25)):.3f}")
    for off in (-1.0, -0.5, 0.5, 1.0):
        print(f"  width px {off:+.1f}: right {np.mean(abs((w * r + off) / w - 1) < 0.1):.3f}")


if __name__ == "__main__":
    main()
