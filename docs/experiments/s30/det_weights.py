"""Detectors on the detector bench's main frames (accuracy only) at the shipped thresholds:
AP50, recall, the share of ledges with a box of IoU >= 0.5 at any score, false positives per
negative frame, AP50 by the ledge's angle to the nearest image axis and by scene family.

usage: python det_weights.py N shipped|WEIGHTS.pt [...]   (a `train ledge` run's best.pt runs
at its own input size)
"""

from __future__ import annotations

import sys

import torch

from ledgepose.bench.detector import evaluate_samples, render_samples
from ledgepose.detector import LedgeDetector


def main() -> None:
    torch.set_num_threads(2)
    samples = render_samples(int(sys.argv[1]), 0, 0)
    base = LedgeDetector.from_pretrained()
    for w in sys.argv[2:]:
        det = base if w == "shipped" else LedgeDetector.from_weights(w, runtime="onnx",
                                                                     config=base.config)
        rep = evaluate_samples(det, samples)
        m = rep["source:main"]
        axes = {k[5:]: round(v["ap50"], 3) for k, v in rep.items() if k.startswith("axis")}
        fam = {k[7:]: round(v["ap50"], 3) for k, v in rep.items() if k.startswith("family")}
        print(f"{w} {det.input_hw}: AP50 {m['ap50']:.3f} recall {m['recall']:.3f} best IoU >= 0.5 "
              f"{m['max_recall']:.3f} false positives per negative {m['fp_per_negative']:.3f}",
              flush=True)
        print(f"  AP50 by axis group {axes}\n  by family {fam}", flush=True)


if __name__ == "__main__":
    main()
