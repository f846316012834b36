"""The shipped estimator (every pose returned) on the pipeline bench's kind of frames from
other sensors than its 382x288 ones: right / wrong / false poses at thresholds.

usage: python sensors.py PRESET SEED N NEG [THR,...]   (e.g. flir-boson-640 970000 300 300)
Also: right / wrong poses at the shipped threshold by the ledge's true width in pixels.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import torch

from ledgepose.batch import default_estimator, with_overrides
from ledgepose.bench.pipeline import pose_is_right
from ledgepose.synth.thermal import render_scene


def main() -> None:
    torch.set_num_threads(1)
    preset, seed, n, neg = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    thrs = [float(t) for t in (sys.argv[5] if len(sys.argv) > 5 else "0.3,0.42,0.5008,0.6"
                               ).split(",")]
    est = with_overrides(default_estimator(runtime="onnx", threads=1), 0.0)
    pos, score, ok, wpx = [], [], [], []
    for i in range(n + neg):
        sc = render_scene(seed + i, preset=preset, negative=i >= n)
        pose = est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m)
        led = sc.ledge
        pos.append(led is not None)
        wpx.append(np.nan if led is None else led.width_px)
        score.append(-math.inf if pose is None else pose.score)
        ok.append(pose is not None and led is not None and pose_is_right(
            pose.orientation_deg, pose.width_m, led.orientation_deg, led.width_m))
    pos, score, ok, wpx = np.array(pos), np.array(score), np.array(ok), np.array(wpx)
    for t in thrs:
        keep = score >= t
        print(f"{preset} seed {seed}, threshold {t:.4f}: right {(keep & ok).sum()} of {n} "
              f"({100 * (keep & ok).sum() / n:.1f} %), wrong {(keep & pos & ~ok).sum()}, false "
              f"{(keep & ~pos).sum()} of {neg} ({100 * (keep & ~pos).sum() / max(neg, 1):.1f} %)")

    t = 0.5008  # the shipped threshold: right / wrong poses by the ledge's true width in pixels
    for lo, hi in ((0, 4), (4, 6), (6, 8), (8, 12), (12, 20), (20, 40), (40, 1e9)):
        m = pos & (wpx >= lo) & (wpx < hi)
        if m.any():
            keep = score >= t
            print(f"  width {lo}-{hi:g} px: {m.sum()} frames, right {(m & keep & ok).sum()}, "
                  f"wrong {(m & keep & ~ok).sum()}, any score right {(m & ok).sum()}")


if __name__ == "__main__":
    main()
