"""What the cross-section re-ranking costs, one thread: the profile of a 200 x 300 crop and
the network on it (200 calls each), then the pipeline with and without it (xs.py `on` /
`off`, every pose returned) on 100 of the pipeline bench's frames (80 ledge + 20 empty,
seed 900000), interleaved twice, with the mean per-stage times.

usage: PYTHONPATH=docs/experiments/s25 python docs/experiments/s25/cost.py
"""

import time

import cv2
import numpy as np
import torch
import xs
from ledgepose.geometry.cross_section import cross_section, default_cross_section_model

from ledgepose.bench.pipeline import _PRESETS_382
from ledgepose.synth.thermal import render_scene


def per_call_ms(f, n=200):
    f()
    t = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t) / n * 1e3


def main():
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    model = default_cross_section_model()
    img = np.random.default_rng(0).random((200, 300)).astype(np.float32)
    prof, _ = cross_section(img, (150, 100), 30.0, (10, 10))
    print(f"profile {per_call_ms(lambda: cross_section(img, (150, 100), 30.0, (10, 10))):.2f} "
          f"ms, network {per_call_ms(lambda: model.log_probs(prof[None])):.2f} ms")
    ests = {"off": xs.off(), "on": xs.on()}
    scs = [render_scene(900000 + i, preset=_PRESETS_382[i % 3], negative=i >= 80)
           for i in range(100)]
    times = {k: [] for k in ests}
    stages = {k: {} for k in ests}
    for _ in range(2):
        for name, est in ests.items():
            for sc in scs:
                t = time.perf_counter()
                est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m)
                times[name].append(time.perf_counter() - t)
                for k, v in est.last_timings.items():
                    stages[name].setdefault(k, []).append(v)
    for name in ests:
        print(f"{name}: median {1e3 * np.median(times[name]):.1f} ms, mean "
              f"{1e3 * np.mean(times[name]):.1f} ms;",
              {k: round(float(np.mean(v)), 2) for k, v in stages[name].items()})


if __name__ == "__main__":
    main()
