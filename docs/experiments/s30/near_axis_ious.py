"""Near-axis ledges (within 5 deg of an image axis) on the detector bench's main frames: the
shipped detector's top box against the best of its boxes down to score 0.05 (IoU with the
truth, score, and the box's offset from the true one), then counts.

usage: python near_axis_ious.py
"""

from __future__ import annotations

import numpy as np
import torch
from _boxes import iou, near_axis_samples

from ledgepose.detector import DetectorConfig, LedgeDetector


def main() -> None:
    torch.set_num_threads(2)
    base = LedgeDetector.from_pretrained()
    low = LedgeDetector(base.model, base.input_hw, "onnx", DetectorConfig(score_threshold=0.05))
    top, best = [], []
    for s in near_axis_samples():
        truth = s.boxes[0]
        dets = low(s.frame)
        if not dets:
            print("no box", np.round(truth))
            top.append(0.0)
            best.append(0.0)
            continue
        ious = [iou(d.box, truth) for d in dets]
        k = int(np.argmax(ious))
        top.append(ious[0])
        best.append(ious[k])
        print(f"{s.preset:18s} angle {s.angles[0]:6.1f}: top box score {dets[0].score:.2f} IoU "
              f"{ious[0]:.2f}; best box #{k} score {dets[k].score:.2f} IoU {ious[k]:.2f}, "
              f"offset {np.round(np.asarray(dets[k].box) - truth, 1)}")
    top, best = np.array(top), np.array(best)
    print(f"{len(top)} ledges: top box IoU >= 0.5 {(top >= 0.5).sum()}; another box "
          f"{((top < 0.5) & (best >= 0.5)).sum()}; none {(best < 0.5).sum()}; top box IoU < 0.2 "
          f"{(top < 0.2).sum()}")


if __name__ == "__main__":
    main()
