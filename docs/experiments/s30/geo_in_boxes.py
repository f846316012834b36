"""The geometry stage (the pipeline's settings, three pairs measured, the box's angle prior) in
the top box of the shipped detector and of a training run's weights, on the pipeline bench's
ledge frames: first pair right / any of the three right, in the frames whose top box has IoU
>= 0.5 and in all; the boxes' size against the truth.

usage: python geo_in_boxes.py SEED N WEIGHTS.pt
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import torch
from _boxes import iou
from ledgepose.geometry import estimate

from ledgepose.bench.pipeline import _PRESETS_382, pose_is_right
from ledgepose.detector import LedgeDetector
from ledgepose.pipeline import default_geometry_config
from ledgepose.synth.thermal import render_scene


def _in_top_box(det, sc, cfg) -> tuple[float, ...]:
    """(IoU, first pair right, any of three right, width / true, height / true)."""
    dets = det(sc.frame)
    if not dets:
        return (0.0, 0.0, 0.0, np.nan, np.nan)
    d, led = dets[0], sc.ledge
    pose, dbg = estimate(sc.frame, d.box, prior_deg=d.angle_deg, config=cfg, camera=sc.camera,
                         altitude_m=sc.altitude_m, return_debug=True)

    def right(p) -> bool:
        return p is not None and pose_is_right(p.orientation_deg, p.width_m,
                                               led.orientation_deg, led.width_m)

    first = right(pose)
    anyk = first or any(right(alt["pose"]) for alt in dbg["alternatives"])
    b, g = np.asarray(d.box, float), np.asarray(led.box, float)
    return (iou(b, g), float(first), float(anyk), (b[2] - b[0]) / (g[2] - g[0]),
            (b[3] - b[1]) / (g[3] - g[1]))


def main() -> None:
    torch.set_num_threads(2)
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    a = LedgeDetector.from_pretrained()
    b = LedgeDetector.from_weights(sys.argv[3], runtime="onnx", config=a.config)
    cfg = replace(default_geometry_config(), alternatives=3)
    res: dict[str, list] = {"shipped": [], "other": []}
    for i in range(n):
        sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
        res["shipped"].append(_in_top_box(a, sc, cfg))
        res["other"].append(_in_top_box(b, sc, cfg))
    for name, rows in res.items():
        r = np.array(rows, float)
        good = r[:, 0] >= 0.5
        print(f"{name}: top IoU >= 0.5 in {good.sum()}; there first pair right "
              f"{int(r[good, 1].sum())}, any of three {int(r[good, 2].sum())}; all frames "
              f"{int(r[:, 1].sum())} / {int(r[:, 2].sum())}; box width / true median "
              f"{np.nanmedian(r[good, 3]):.3f}, height {np.nanmedian(r[good, 4]):.3f}")


if __name__ == "__main__":
    main()
