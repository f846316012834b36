"""The detector's per-frame normalisation before (OLD.py: `git show
523e9f9:ledgepose/preprocess.py`) and after this session's shortcut (no `torch.isfinite`
mask when the frame is finite and not flat): the same output, and the time for one 382x288
frame, best of 50, on one core.

usage: python normalize_cost.py OLD.py
"""

from __future__ import annotations

import importlib.util
import sys
import time

import numpy as np
import torch

from ledgepose.preprocess import normalize_batch


def best_ms(fn, x) -> float:
    ts = []
    for _ in range(50):
        t = time.perf_counter()
        fn(x)
        ts.append(time.perf_counter() - t)
    return 1e3 * min(ts)


def main() -> None:
    torch.set_num_threads(1)
    spec = importlib.util.spec_from_file_location("old_pre", sys.argv[1])
    old = importlib.util.module_from_spec(spec)
    sys.modules["old_pre"] = old  # dataclasses look their module up
    spec.loader.exec_module(old)
    x = torch.from_numpy(np.random.default_rng(0).integers(2000, 9000, (1, 1, 288, 382))
                         .astype(np.float32))
    assert torch.equal(old.normalize_batch(x), normalize_batch(x))
    print(f"the same output; before {best_ms(old.normalize_batch, x):.3f} ms, "
          f"after {best_ms(normalize_batch, x):.3f} ms")


if __name__ == "__main__":
    main()
