"""The angle pairs formed in chunks (this session's `close_angle_pairs`) against all at once
(OLD.py: `git show 7de400e:geometry/lines.py`), through the shipped estimator on every
frame of a cached pipeline-bench set, one core: the same poses; the peak of Python-tracked
memory of each frame's estimate (`tracemalloc`, numpy's arrays included), and the time per
frame (best of 2, interleaved, without tracemalloc).

usage: python pairs_chunk.py OLD.py CACHE.npz
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
import tracemalloc

import numpy as np
import torch
from ledgepose.geometry import merge, search

from ledgepose.batch import default_estimator
from ledgepose.camera import Camera


def main() -> None:
    torch.set_num_threads(1)
    spec = importlib.util.spec_from_file_location("old_lines", sys.argv[1])
    old = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old)
    z = np.load(sys.argv[2], allow_pickle=False)
    frames, meta = z["frames"], json.loads(str(z["meta"]))
    cams = [Camera(**c) for c in meta["cameras"]]
    est = default_estimator(runtime="onnx", threads=1)
    new_fn = search.close_angle_pairs
    variants = {"all at once": old.close_angle_pairs, "in chunks": new_fn}

    def run(name: str, i: int):
        merge.close_angle_pairs = search.close_angle_pairs = variants[name]
        return est(frames[i], camera=cams[i], altitude_m=meta["altitude_m"][i])

    for i in range(5):  # warm up
        run("in chunks", i)
    peak = {k: [] for k in variants}
    ms = {k: [np.inf] * len(frames) for k in variants}
    same = 0
    for i in range(len(frames)):
        poses = []
        for name in variants:
            tracemalloc.start()
            poses.append(run(name, i))
            peak[name].append(tracemalloc.get_traced_memory()[1] / 2**20)
            tracemalloc.stop()
        a, b = poses
        same += (a is None and b is None) or (a is not None and b is not None and (
            a.orientation_deg, a.width_m, a.score) == (b.orientation_deg, b.width_m, b.score))
    for _ in range(2):
        for i in range(len(frames)):
            for name in variants:
                t = time.perf_counter()
                run(name, i)
                ms[name][i] = min(ms[name][i], 1e3 * (time.perf_counter() - t))
    merge.close_angle_pairs = search.close_angle_pairs = new_fn
    print(f"{len(frames)} frames {frames.shape[2]}x{frames.shape[1]}, the same pose on {same}")
    print("| pairs | tracked peak MiB: median | p99 | max | ms/frame: mean | p99 | max |")
    print("|---|---|---|---|---|---|---|")
    for name in variants:
        p, t = np.array(peak[name]), np.array(ms[name])
        print(f"| {name} | {np.median(p):.1f} | {np.percentile(p, 99):.1f} | {p.max():.1f} | "
              f"{t.mean():.2f} | {np.percentile(t, 99):.1f} | {t.max():.1f} |")


if __name__ == "__main__":
    main()
