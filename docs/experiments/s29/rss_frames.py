"""Which frames raise the peak RSS: the shipped estimator on one core over every frame of a
cached pipeline-bench set (`--cache` of `ledgepose bench pipeline`), printing each frame
after which the process's peak grew by more than 10 MiB, with its crops and segment counts
(the peak includes the cached set, loaded first: read the steps, not the level).

usage: python rss_frames.py CACHE.npz
"""

from __future__ import annotations

import json
import sys

import numpy as np
import torch

from ledgepose.batch import default_estimator
from ledgepose.bench.pipeline import peak_rss_mib
from ledgepose.camera import Camera


def main() -> None:
    torch.set_num_threads(1)
    z = np.load(sys.argv[1], allow_pickle=False)
    frames, meta = z["frames"], json.loads(str(z["meta"]))
    est = default_estimator(runtime="onnx", threads=1)
    prev = peak_rss_mib()
    print(f"start: {prev:.0f} MiB")
    for i in range(len(frames)):
        cam = Camera(**meta["cameras"][i])
        _, dbg = est(frames[i], camera=cam, altitude_m=meta["altitude_m"][i], return_debug=True)
        now = peak_rss_mib()
        if now > prev + 10.0:
            segs = [len(g.get("segments", [])) if isinstance(g, dict) else None
                    for g in dbg.geometry]
            crops = [None if b is None else tuple(round(v) for v in b) for b in dbg.crops]
            print(f"frame {i}: {now:.0f} MiB (+{now - prev:.0f}), crops {crops}, segments {segs}")
        prev = max(prev, now)


if __name__ == "__main__":
    main()
