"""Milliseconds to score one frame's poses with a pose-verifier file in onnxruntime on one
thread (as the pipeline runs it): ``N`` poses at once (the pipeline scores the pair search's
best three pairs of each of two boxes: up to 6), median of 200 calls after 20 warm-up ones,
each file in turn, over ROUNDS interleaved rounds.

usage: python infer_time.py N ROUNDS NAME=FILE.pt [NAME=FILE.pt ...]
(shipped=shipped: the shipped verifier)
"""

from __future__ import annotations

import sys
import time

import numpy as np

from ledgepose.verifier import FEATURES, PATCH_HW, default_verifier, load_verifier


def main() -> None:
    n, rounds = int(sys.argv[1]), int(sys.argv[2])
    vers = {}
    for arg in sys.argv[3:]:
        name, path = arg.split("=", 1)
        vers[name] = default_verifier() if path == "shipped" else load_verifier(path)
    rng = np.random.default_rng(0)
    times: dict[str, list[float]] = {k: [] for k in vers}
    for _ in range(rounds):
        for name, ver in vers.items():
            x = rng.normal(size=(n, len(FEATURES)))
            p = rng.normal(size=(n, len(ver.contexts), *PATCH_HW)).astype(np.float32)
            t = []
            for i in range(220):
                t0 = time.perf_counter()
                ver(x, p)
                if i >= 20:
                    t.append(time.perf_counter() - t0)
            times[name].append(1000 * float(np.median(t)))
    print(f"| verifier | ms to score {n} poses (median per round) |")
    print("|---|---|")
    for name, t in times.items():
        print(f"| {name} ({vers[name].members} networks, "
              f"{sum(q.numel() for q in vers[name].nets[0].parameters())} parameters each) | "
              + " / ".join(f"{v:.2f}" for v in t) + " |")


if __name__ == "__main__":
    main()
