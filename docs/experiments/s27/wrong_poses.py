"""The shipped estimator's poses on the ledge frames of a pipeline-bench set: how many are
wrong, and how (orientation, or the width 10-25 %, 25-60 % or more off).

usage: python wrong_poses.py SEED N NEG   (frames: /work/runs/bp_SEED_N_NEG.npz, rendered when
missing)
"""

from __future__ import annotations

import os
import sys

import numpy as np
import torch

from ledgepose.batch import default_estimator
from ledgepose.bench.pipeline import _cached_set
from ledgepose.camera import Camera


def main() -> None:
    torch.set_num_threads(1)
    os.environ["LEDGEPOSE_THREADS"] = "1"
    seed, n, neg = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    data = _cached_set(f"/work/runs/bp_{seed}_{n}_{neg}.npz", n, neg, seed)
    est = default_estimator(runtime="onnx", threads=1)
    errs = []
    for i in range(n):
        c = data["cameras"][i]
        cam = Camera(**c)
        p = est(data["frames"][i], camera=cam, altitude_m=float(data["altitude_m"][i]))
        if p is not None:
            d = abs((p.orientation_deg - data["orientation_deg"][i] + 90.0) % 180.0 - 90.0)
            errs.append((d, abs(p.width_m - data["width_m"][i]) / data["width_m"][i]))
    e = np.array(errs)
    right = (e[:, 0] < 2.0) & (e[:, 1] < 0.10)
    w, o = e[~right, 1], e[~right, 0] < 2.0
    print(f"{n} ledge frames: a pose in {len(e)}, right {right.sum()}, wrong {(~right).sum()}: "
          f"orientation >= 2 deg {(~o).sum()}; orientation right and the width 10-25 % off "
          f"{(o & (w < 0.25)).sum()}, 25-60 % {(o & (w >= 0.25) & (w < 0.6)).sum()}, more "
          f"{(o & (w >= 0.6)).sum()}")


if __name__ == "__main__":
    main()
