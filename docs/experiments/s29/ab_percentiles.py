"""The shipped estimator with the installed percentiles against earlier ones (OLD.py ...:
`git show 8cfd36f:ledgepose/io.py`, the full sort; `git show 6cf3f23:ledgepose/io.py`, one
`np.partition`) on every frame of a cached pipeline-bench set, one core: the same poses, and
the time per frame and of the geometry stage (best of 2 rounds, interleaved frame by frame).

usage: python ab_percentiles.py OLD.py [OLD2.py ...] CACHE.npz
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time

import numpy as np
import torch

import ledgepose.io as lio
import ledgepose.preprocess as pre
from ledgepose.batch import default_estimator
from ledgepose.camera import Camera


def main() -> None:
    torch.set_num_threads(1)
    variants = {}
    for k, path in enumerate(sys.argv[1:-1]):
        spec = importlib.util.spec_from_file_location(f"old_io{k}", path)
        old = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(old)
        variants[path] = old.percentiles
    variants["installed"] = lio.percentiles
    z = np.load(sys.argv[-1], allow_pickle=False)
    frames, meta = z["frames"], json.loads(str(z["meta"]))
    cams = [Camera(**c) for c in meta["cameras"]]
    est = default_estimator(runtime="onnx", threads=1)

    def run(name: str, i: int):
        lio.percentiles = pre.percentiles = variants[name]
        return est(frames[i], camera=cams[i], altitude_m=meta["altitude_m"][i])

    for i in range(5):
        run("installed", i)
    ms = {k: np.full(len(frames), np.inf) for k in variants}
    geo = {k: np.full(len(frames), np.inf) for k in variants}
    same = 0
    for r in range(2):
        for i in range(len(frames)):
            out = []
            for name in variants:
                t = time.perf_counter()
                out.append(run(name, i))
                ms[name][i] = min(ms[name][i], 1e3 * (time.perf_counter() - t))
                geo[name][i] = min(geo[name][i], est.last_timings.get("geometry", 0.0))
            if r == 0:
                same += len({None if p is None else (p.orientation_deg, p.width_m, p.score)
                             for p in out}) == 1
    lio.percentiles = pre.percentiles = variants["installed"]
    print(f"{len(frames)} frames {frames.shape[2]}x{frames.shape[1]}, same pose from all {same}")
    print("| percentiles | ms/frame: mean | p99 | geometry ms: mean | p99 |")
    print("|---|---|---|---|---|")
    for name in variants:
        print(f"| {name} | {ms[name].mean():.2f} | {np.percentile(ms[name], 99):.1f} | "
              f"{geo[name].mean():.2f} | {np.percentile(geo[name], 99):.1f} |")


if __name__ == "__main__":
    main()
