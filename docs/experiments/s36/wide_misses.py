"""The pipeline bench's ledge frames whose ledge is wide (>= MIN_PX true pixels) but whose
returned pose (every pose returned) is wrong: what the detector boxed, and a contact sheet
(the frame with the true edges green, the pose's edges red, the detector boxes orange, the
searched crop magenta).

usage: python wide_misses.py SEED N MIN_PX OUT.png   (the bench's frames: seed 900000, 300)
"""

from __future__ import annotations

import sys

import cv2
import numpy as np

from ledgepose.bench.pipeline import _PRESETS_382, pose_is_right
from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig
from ledgepose.synth.thermal import render_scene


def iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - ix * iy
    return ix * iy / u if u > 0 else 0.0


def tile(sc, pose, dbg) -> np.ndarray:
    img = sc.frame.astype(np.float32)
    lo, hi = np.percentile(img, [1, 99])
    img = (255 * np.clip((img - lo) / max(hi - lo, 1), 0, 1)).astype(np.uint8)
    big = cv2.cvtColor(cv2.resize(img, None, fx=1.5, fy=1.5), cv2.COLOR_GRAY2BGR)

    def seg(e, col, th):
        p = (np.asarray(e, np.float64).reshape(2, 2) * 1.5).astype(int)
        cv2.line(big, tuple(p[0]), tuple(p[1]), col, th, cv2.LINE_AA)

    for d in dbg.detections[:2]:
        b = (np.asarray(d.box) * 1.5).astype(int)
        cv2.rectangle(big, tuple(b[:2]), tuple(b[2:]), (0, 150, 255), 1)
    for c in dbg.crops:
        b = (np.asarray(c) * 1.5).astype(int)
        cv2.rectangle(big, tuple(b[:2]), tuple(b[2:]), (230, 0, 230), 1)
    cam = sc.camera
    for e in sc.ledge.edges:  # undistorted px -> raw for drawing
        pts = cam.distort_points(np.asarray(e, np.float64).reshape(2, 2))
        seg(pts.reshape(-1), (0, 200, 0), 2)
    if pose is not None:
        for e in pose.edges:
            pts = cam.distort_points(np.asarray(e, np.float64).reshape(2, 2))
            seg(pts.reshape(-1), (0, 0, 255), 1)
    return big


def main() -> None:
    seed, n, min_px, out = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    est = LedgePoseEstimator.from_pretrained(runtime="onnx", threads=1,
                                             config=PipelineConfig(min_score=0.0))
    tiles = []
    for i in range(n):
        sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
        t = sc.ledge
        if t.width_px < min_px:
            continue
        pose, dbg = est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m,
                        return_debug=True)
        ok = pose is not None and pose_is_right(pose.orientation_deg, pose.width_m,
                                                t.orientation_deg, t.width_m)
        if ok:
            continue
        ious = [iou(d.box, t.box) for d in dbg.detections[:2]]
        werr = None if pose is None else (pose.width_m - t.width_m) / t.width_m
        print(f"frame {i}: {sc.camera.name} width {t.width_px:.0f} px, box IoU "
              f"{[round(v, 2) for v in ious]}, pose width err "
              f"{'-' if werr is None else f'{werr:+.2f}'}, score "
              f"{'-' if pose is None else f'{pose.score:.2f}'}, family {sc.family}")
        tiles.append(tile(sc, pose, dbg))
    if tiles:
        while len(tiles) % 4:
            tiles.append(np.zeros_like(tiles[0]))
        cv2.imwrite(out, np.vstack([np.hstack(tiles[k:k + 4]) for k in range(0, len(tiles), 4)]))
        print(f"{len(tiles)} tiles -> {out}")


if __name__ == "__main__":
    main()
