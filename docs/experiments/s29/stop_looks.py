"""With `confident_stop.patch` applied (`git apply docs/experiments/s29/confident_stop.patch`):
boxes searched and time per frame of the shipped estimator without and with
`PipelineConfig(confident_stop=S)` on every frame of a cached pipeline-bench set, one core,
the estimators in turn on each frame.

usage: python stop_looks.py CACHE.npz
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import torch

from ledgepose.camera import Camera
from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig


def main() -> None:
    torch.set_num_threads(1)
    z = np.load(sys.argv[1], allow_pickle=False)
    frames, meta = z["frames"], json.loads(str(z["meta"]))
    cams = [Camera(**c) for c in meta["cameras"]]
    ests = {s: LedgePoseEstimator.from_pretrained(
        runtime="onnx", threads=1, config=PipelineConfig(confident_stop=s))
        for s in (None, 0.8, 0.7, 0.5)}
    looks: dict = {s: [] for s in ests}
    ms: dict = {s: [] for s in ests}
    for i in range(len(frames)):
        for s, est in ests.items():
            t = time.perf_counter()
            _, dbg = est(frames[i], camera=cams[i], altitude_m=meta["altitude_m"][i],
                         return_debug=True)
            ms[s].append(1e3 * (time.perf_counter() - t))
            looks[s].append(len(dbg.geometry))
    for s in ests:
        n, t = np.array(looks[s]), np.array(ms[s])
        print(f"confident_stop {s}: boxes searched {n.sum()}, frames with two {(n >= 2).sum()}, "
              f"ms mean {t.mean():.2f}, p99 {np.percentile(t, 99):.1f}")


if __name__ == "__main__":
    main()
