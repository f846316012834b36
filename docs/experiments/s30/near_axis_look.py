"""A picture of near-axis misses: the first 12 of the bench's ledges within 5 deg of an image
axis whose top box has IoU <= 0.3 with the truth (green the truth, red the top box, blue the
next three; the scores in the corner).

usage: python near_axis_look.py OUT.jpg
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
import torch
from _boxes import iou, near_axis_samples

from ledgepose.detector import DetectorConfig, LedgeDetector


def _draw(im: np.ndarray, box, colour: tuple[int, int, int], thickness: int = 1) -> None:
    cv2.rectangle(im, (int(box[0]), int(box[1])), (int(box[2]), int(box[3])), colour, thickness)


def _tile(frame: np.ndarray, truth, dets) -> np.ndarray:
    f = frame.astype(np.float32)
    lo, hi = np.percentile(f, [1, 99])
    im = cv2.cvtColor(np.clip((f - lo) / (hi - lo + 1e-6) * 255, 0, 255).astype(np.uint8),
                      cv2.COLOR_GRAY2BGR)
    _draw(im, truth, (0, 255, 0), 2)
    for d in dets[1:4]:
        _draw(im, d.box, (255, 128, 0))
    _draw(im, dets[0].box, (0, 0, 255), 2)
    scores = f"{dets[0].score:.2f} {[round(d.score, 2) for d in dets[1:4]]}"
    cv2.putText(im, scores, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 255, 255))
    return cv2.resize(im, (382, 288))


def main() -> None:
    torch.set_num_threads(2)
    base = LedgeDetector.from_pretrained()
    low = LedgeDetector(base.model, base.input_hw, "onnx", DetectorConfig(score_threshold=0.05))
    tiles = []
    for s in near_axis_samples():
        dets = low(s.frame)
        if dets and iou(dets[0].box, s.boxes[0]) <= 0.3:
            tiles.append(_tile(s.frame, s.boxes[0], dets))
        if len(tiles) == 12:
            break
    rows = [np.hstack(tiles[i:i + 3]) for i in range(0, len(tiles) - len(tiles) % 3, 3)]
    grid = np.vstack(rows)
    grid = cv2.resize(grid, (grid.shape[1] * 2 // 3, grid.shape[0] * 2 // 3),
                      interpolation=cv2.INTER_AREA)
    cv2.imwrite(sys.argv[1], grid, [cv2.IMWRITE_JPEG_QUALITY, 80])


if __name__ == "__main__":
    main()
