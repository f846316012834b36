"""Is `pose.score` a probability? The estimator with every pose returned
(`PipelineConfig(min_score=0)`) on a cached pipeline-bench set: per score bin, how many of
the returned poses are right (a pose on a frame without a ledge is never right).

usage: python score_cal.py CACHE.npz OUT.json
"""

from __future__ import annotations

import json
import os
import sys

os.environ.setdefault("LEDGEPOSE_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from ledgepose.bench.pipeline import pose_is_right  # noqa: E402
from ledgepose.camera import Camera  # noqa: E402
from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig  # noqa: E402


def table(rows: list[dict]) -> None:
    s = np.array([r["score"] for r in rows])
    ok = np.array([r["right"] for r in rows])
    edges = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0001]
    print("| score | poses | right | mean score |")
    print("|---|---|---|---|")
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        m = (s >= lo) & (s < hi)
        if m.any():
            print(f"| {lo:.1f}-{min(hi, 1.0):.1f} | {m.sum()} | {ok[m].mean():.1%} | "
                  f"{s[m].mean():.3f} |")
    ece = sum(abs(ok[m].mean() - s[m].mean()) * m.sum()
              for lo, hi in zip(edges[:-1], edges[1:], strict=True)
              if (m := (s >= lo) & (s < hi)).any()) / len(s)
    print(f"{len(s)} poses, {ok.sum()} right; expected calibration error {ece:.3f}; "
          f"Brier {np.mean((s - ok) ** 2):.4f}")


def main() -> None:
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    z = np.load(sys.argv[1], allow_pickle=False)
    meta = json.loads(str(z["meta"]))
    est = LedgePoseEstimator.from_pretrained(runtime="onnx", threads=1,
                                             config=PipelineConfig(min_score=0.0))
    rows = []
    for i, frame in enumerate(z["frames"]):
        cam = Camera(**meta["cameras"][i])
        pose = est(frame, camera=cam, altitude_m=meta["altitude_m"][i])
        if pose is None:
            continue
        right = bool(meta["positive"][i]) and pose_is_right(
            pose.orientation_deg, pose.width_m, meta["orientation_deg"][i], meta["width_m"][i])
        rows.append({"i": i, "score": float(pose.score), "right": right,
                     "positive": bool(meta["positive"][i])})
    with open(sys.argv[2], "w") as f:
        json.dump(rows, f)
    table(rows)


if __name__ == "__main__":
    main()
