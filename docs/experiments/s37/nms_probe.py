"""The detector bench's accuracy at other NMS IoU thresholds (the bench's own low-threshold
detector takes ``DetectorConfig``'s default, so the default is swapped here).

usage: python nms_probe.py   (the detector bench's 550 + 100 + 100 frames, seed 777)
"""

from __future__ import annotations

import functools

import ledgepose.bench.detector as bd
from ledgepose.detector import DetectorConfig, LedgeDetector


def main() -> None:
    samples = bd.render_samples(550, 100, 100)
    det = LedgeDetector.from_pretrained(runtime="onnx", threads=2)
    for iou in (0.2, 0.3, 0.45, 0.6):
        bd.DetectorConfig = functools.partial(DetectorConfig, iou_threshold=iou)
        rep = bd.evaluate_samples(det, samples)
        for g, m in rep.items():
            if g.startswith(("source", "axis:0")):
                print(f"iou {iou}: {g}: AP50 {m['ap50']:.3f} recall {m['recall']:.3f} "
                      f"fp/negative {m.get('fp_per_negative', float('nan')):.3f}")


if __name__ == "__main__":
    main()
