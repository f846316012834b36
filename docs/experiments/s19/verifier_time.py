"""The shipped patch verifier's time per call in onnxruntime and torch eager (one thread),
for 1, 2 and 500 poses of random inputs. Random features saturate the networks, so the
agreement of the two runtimes is checked on real poses by tests/test_verifier.py (and was
4e-8 on 50 collected poses). usage: python verifier_time.py"""
import time

import numpy as np
import torch

from ledgepose.verifier import FEATURES, PATCH_HW, default_verifier

torch.set_num_threads(1)
v = default_verifier()
rng = np.random.default_rng(0)


def inputs(n):
    x = rng.normal(size=(n, len(FEATURES)))
    p = rng.normal(size=(n, *PATCH_HW)).astype(np.float32) * 50 + 1200
    return x, p


t = time.perf_counter()
v(*inputs(1))
print(f"first call (the ONNX export): {time.perf_counter() - t:.2f} s")
for runtime in ("onnx", "torch"):
    v.runtime = runtime
    for n in (1, 2, 500):
        x, p = inputs(n)
        for _ in range(5):
            v(x, p)
        reps = 200 if n < 10 else 5
        t = time.perf_counter()
        for _ in range(reps):
            v(x, p)
        print(f"{runtime} {n} poses: {1e3 * (time.perf_counter() - t) / reps:.2f} ms")
