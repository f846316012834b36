"""Per-frame latency and stage timings of the shipped estimator on a cached pipeline-bench
set, one process pinned to the first $T cores (default 1; `T` threads).

usage: T=1 python tail.py CACHE.npz OUT.json   (CACHE: `ledgepose bench pipeline --cache`)
"""

from __future__ import annotations

import json
import os
import sys
import time

T = int(os.environ.get("T", "1"))
os.environ["LEDGEPOSE_THREADS"] = str(T)

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from ledgepose.batch import default_estimator  # noqa: E402
from ledgepose.camera import Camera  # noqa: E402
from ledgepose.workers import pin_to_cores  # noqa: E402


def load(npz: str) -> tuple[np.ndarray, dict, list[Camera]]:
    z = np.load(npz, allow_pickle=False)
    meta = json.loads(str(z["meta"]))
    cams = [Camera(**c) for c in meta["cameras"]]
    return z["frames"], meta, cams


def main() -> None:
    pin_to_cores(0, T)
    torch.set_num_threads(T)
    cv2.setNumThreads(T)
    frames, meta, cams = load(sys.argv[1])
    est = default_estimator(runtime="onnx", threads=T)
    for i in range(10):
        est(frames[i], camera=cams[i], altitude_m=meta["altitude_m"][i])
    rows = []
    for i in range(len(frames)):
        t = time.perf_counter()
        pose, dbg = est(frames[i], camera=cams[i], altitude_m=meta["altitude_m"][i],
                        return_debug=True)
        ms = 1e3 * (time.perf_counter() - t)
        rows.append({"i": i, "ms": ms, "st": dict(est.last_timings),
                     "pos": bool(meta["positive"][i]), "ncand": len(dbg.crops),
                     "seg": [len(g["segments"]) if g else 0 for g in dbg.geometry],
                     "area": [(c[2] - c[0]) * (c[3] - c[1]) for c in dbg.crops],
                     "pose": None if pose is None else [pose.orientation_deg, pose.width_m,
                                                        pose.score,
                                                        [list(e) for e in pose.edges]]})
    with open(sys.argv[2], "w") as f:
        json.dump(rows, f)
    lat = np.array([r["ms"] for r in rows])
    p50, p90, p99 = np.percentile(lat, [50, 90, 99])
    print(f"median {p50:.1f} p90 {p90:.1f} p99 {p99:.1f} ms")


if __name__ == "__main__":
    main()
