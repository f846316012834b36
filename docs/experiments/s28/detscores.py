"""The detector's best box score on the pipeline bench's frames of a cached set (`--cache`
of `ledgepose bench pipeline`): the share of empty frames and of ledge frames with a box at
each threshold (the cache holds no truth boxes: any box of a ledge frame counts).

usage: python detscores.py CACHE.npz [WEIGHTS.pt]   (default: the shipped detector)
"""

from __future__ import annotations

import json
import sys

import numpy as np

from ledgepose.detector import LedgeDetector


def main() -> None:
    z = np.load(sys.argv[1], allow_pickle=False)
    frames, meta = z["frames"], json.loads(str(z["meta"]))
    pos = np.array(meta["positive"])
    det = LedgeDetector.from_pretrained(runtime="onnx")
    if len(sys.argv) > 2:
        det = LedgeDetector.from_weights(sys.argv[2], runtime="onnx", config=det.config)
    neg_max, hit = [], []
    for i in range(len(frames)):
        d = det(frames[i])
        if pos[i]:
            hit.append(max([x.score for x in d], default=0.0))
        else:
            neg_max.append(max([x.score for x in d], default=0.0))
    neg_max, hit = np.array(neg_max), np.array(hit)
    for t in (0.4, 0.5, 0.6, 0.7, 0.8, 0.9):
        print(f"score >= {t}: empty frames with a box {np.mean(neg_max >= t):.3f}, "
              f"ledge frames with a box {np.mean(hit >= t):.3f}")


if __name__ == "__main__":
    main()
