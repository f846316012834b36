"""Two detectors on the pipeline bench's ledge frames: the IoU of each one's top box and the
best of its top two, against the pipeline's outcome with each (two bench JSONs, every pose
returned): the frames right at any score with one detector and not with the other.

usage: python box_compare.py SEED N WEIGHTS.pt SHIPPED.json OTHER.json
"""

from __future__ import annotations

import json
import sys

import numpy as np
import torch
from _boxes import iou

from ledgepose.bench.pipeline import _PRESETS_382
from ledgepose.detector import LedgeDetector
from ledgepose.synth.thermal import render_scene


def _ious(det: LedgeDetector, frame: np.ndarray, truth) -> tuple[float, float, int]:
    dets = det(frame)
    ious = [iou(d.box, truth) for d in dets[:2]]
    return (ious[0], max(ious), len(dets)) if ious else (0.0, 0.0, 0)


def main() -> None:
    torch.set_num_threads(2)
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    a = LedgeDetector.from_pretrained()
    b = LedgeDetector.from_weights(sys.argv[3], runtime="onnx", config=a.config)
    ok = [np.array([p["ok"] for p in json.load(open(f))["results"][0]["per_frame"]][:n])
          for f in sys.argv[4:6]]
    rows = []
    for i in range(n):
        sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
        rows.append(_ious(a, sc.frame, sc.ledge.box) + _ious(b, sc.frame, sc.ledge.box))
    r = np.array(rows, float)
    for k, name in ((0, "shipped"), (3, "other")):
        print(f"{name}: top IoU >= 0.5 {(r[:, k] >= 0.5).sum()}, best of two "
              f"{(r[:, k + 1] >= 0.5).sum()}, no box {(r[:, k + 2] == 0).sum()}, median top IoU "
              f"{np.median(r[:, k]):.3f}")
    for sel, name in ((ok[0] & ~ok[1], "lost by the other"), (~ok[0] & ok[1], "gained")):
        print(f"{name}: {sel.sum()}")
        for i in np.where(sel)[0]:
            print(f"  {i:3d} shipped top {r[i, 0]:.2f} best of two {r[i, 1]:.2f} | other top "
                  f"{r[i, 3]:.2f} best of two {r[i, 4]:.2f}")


if __name__ == "__main__":
    main()
