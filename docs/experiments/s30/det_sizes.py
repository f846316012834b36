"""The shipped detector's accuracy at other input sizes, on the detector bench's main frames
(its thresholds; AP50 by the ledge's angle to the nearest image axis too).

usage: python det_sizes.py N HxW [HxW ...]   (e.g. 550 192x256 288x384)
"""

from __future__ import annotations

import sys

import torch

from ledgepose.bench.detector import evaluate_samples, render_samples
from ledgepose.detector import LedgeDetector


def main() -> None:
    torch.set_num_threads(2)
    n = int(sys.argv[1])
    sizes = [tuple(int(v) for v in s.split("x")) for s in sys.argv[2:]]
    samples = render_samples(n, 0, 0)
    base = LedgeDetector.from_pretrained()
    for hw in sizes:
        det = LedgeDetector(base.model, hw, "onnx", base.config, key=f"s30-{hw[0]}x{hw[1]}")
        rep = evaluate_samples(det, samples)
        m = rep["source:main"]
        axes = {k: round(v["ap50"], 3) for k, v in rep.items() if k.startswith("axis")}
        print(f"{hw[0]}x{hw[1]}: AP50 {m['ap50']:.3f} recall {m['recall']:.3f} false positives "
              f"per negative {m['fp_per_negative']:.3f}; AP50 by axis group {axes}", flush=True)


if __name__ == "__main__":
    main()
