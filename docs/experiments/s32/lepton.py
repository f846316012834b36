"""Is the FLIR Lepton's lower success at equal ledge widths the geometry stage's? The stage
(the true boxes' settings) in the true box of the pipeline bench's kind of frames, one
preset at a time, success by the true width in pixels; and the same frames' ledges with the
detector's top box (the pipeline's geometry settings and angle prior).

usage: python lepton.py SEED N PRESET [PRESET ...]
"""

import sys

import cv2
import numpy as np
import torch
from ledgepose.geometry import GeometryConfig, estimate

from ledgepose.batch import default_estimator
from ledgepose.bench.pipeline import pose_is_right
from ledgepose.pipeline import default_geometry_config
from ledgepose.synth.thermal import render_scene

BINS = (0, 4, 6, 8, 12, 20, 40, 1e9)


def main(seed, n, presets):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    est = default_estimator("onnx", threads=1)
    pipe_cfg = default_geometry_config()
    true_cfg = GeometryConfig()
    out = {}
    for pr in presets:
        rows = []
        for i in range(n):
            sc = render_scene(seed + i, preset=pr, negative=False)
            t = sc.ledge
            pose = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                            config=true_cfg)
            ok_true = pose is not None and pose_is_right(pose.orientation_deg, pose.width_m,
                                                         t.orientation_deg, t.width_m)
            dets = est.detector(sc.frame)
            ok_det = False
            if dets:
                p2 = estimate(sc.frame, dets[0].box, camera=sc.camera, altitude_m=sc.altitude_m,
                              config=pipe_cfg, prior_deg=dets[0].angle_deg)
                ok_det = p2 is not None and pose_is_right(p2.orientation_deg, p2.width_m,
                                                         t.orientation_deg, t.width_m)
            rows.append((t.width_px, ok_true, ok_det))
        out[pr] = np.array(rows, float)
    print(f"seed {seed}, {n} ledge frames a preset; right in the true box / in the detector's "
          f"top box, by true width px")
    head = "| width px | " + " | ".join(f"{p}: frames, true box, detector box" for p in presets)
    print(head + " |")
    print("|---" * (1 + len(presets)) + "|")
    for lo, hi in zip(BINS[:-1], BINS[1:], strict=True):
        cells = []
        for p in presets:
            a = out[p]
            m = (a[:, 0] >= lo) & (a[:, 0] < hi)
            cells.append(f"{m.sum()}, {a[m, 1].mean():.2f}, {a[m, 2].mean():.2f}" if m.any()
                         else "-")
        print(f"| {lo:g}-{hi:g} | " + " | ".join(cells) + " |")
    print("| all | " + " | ".join(f"{len(out[p])}, {out[p][:, 1].mean():.3f}, "
                                   f"{out[p][:, 2].mean():.3f}" for p in presets) + " |")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3:])
