"""A frame's two detector boxes searched one after the other against in two Python threads
(each with its own OpenCV detectors), on the frames of a cached pipeline-bench set where the
shipped detector gives two boxes; checks the poses are the same.

usage: python par_looks.py CACHE.npz
"""

from __future__ import annotations

import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

os.environ["LEDGEPOSE_THREADS"] = "2"

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from ledgepose.geometry import estimate  # noqa: E402
from tail import load  # noqa: E402

from ledgepose.batch import default_estimator  # noqa: E402
from ledgepose.workers import pin_to_cores  # noqa: E402


def per_thread_detectors() -> None:
    """OpenCV's LSD / FLD objects are cached per configuration; give each thread its own."""
    seg = sys.modules["ledgepose.geometry.segments"]
    make, local = seg._detector, threading.local()

    def detector(config):
        saved, seg._DETECTORS = seg._DETECTORS, local.__dict__.setdefault("d", {})
        try:
            return make(config)
        finally:
            seg._DETECTORS = saved

    seg._detector = detector


def main() -> None:
    pin_to_cores(0, 2)
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    per_thread_detectors()
    frames, meta, cams = load(sys.argv[1])
    est = default_estimator(runtime="onnx", threads=1)
    jobs = []
    for i in range(len(frames)):
        dets = [d for d in est.detector(frames[i])
                if d.score >= est.config.min_detection_score][:2]
        if len(dets) == 2:
            jobs.append((i, dets))

    def look(i, d):
        alt = meta["altitude_m"][i]
        return estimate(frames[i], d.box, camera=cams[i], altitude_m=alt,
                        config=est._geometry_config(cams[i], alt), prior_deg=d.angle_deg)

    pool = ThreadPoolExecutor(2)
    for i, dets in jobs[:5]:
        list(pool.map(lambda d, i=i: look(i, d), dets))
    seq, par, same = [], [], True
    for _ in range(2):
        for i, dets in jobs:
            t = time.perf_counter()
            a = [look(i, d) for d in dets]
            seq.append(time.perf_counter() - t)
            t = time.perf_counter()
            b = list(pool.map(lambda d, i=i: look(i, d), dets))
            par.append(time.perf_counter() - t)
            same &= all((x is None) == (y is None) and (x is None or x.edges == y.edges)
                        for x, y in zip(a, b, strict=True))
    seq, par = 1e3 * np.array(seq), 1e3 * np.array(par)
    print(f"{len(jobs)} frames with two boxes; in turn: median {np.median(seq):.1f}, mean "
          f"{seq.mean():.1f} ms; two threads: median {np.median(par):.1f}, mean "
          f"{par.mean():.1f} ms; the same poses: {same}")


if __name__ == "__main__":
    main()
