"""The robust normalisation's percentiles three ways on this CPU, in one run: a full sort
(`ledgepose.io.percentiles` until this session; OLD.py: `git show 8cfd36f:ledgepose/io.py`),
`np.partition` (this session's) and `np.percentile`; the same numbers, best of 9, on
float32 values like a crop's (normal, quarter-count steps).

usage: python percentile_cost.py OLD.py
"""

from __future__ import annotations

import importlib.util
import sys
import time

import numpy as np

from ledgepose.io import percentiles


def best_ms(fn, x) -> float:
    ts = []
    for _ in range(9):
        t = time.perf_counter()
        fn(x, (1.0, 99.0))
        ts.append(time.perf_counter() - t)
    return 1e3 * min(ts)


def main() -> None:
    spec = importlib.util.spec_from_file_location("old_io", sys.argv[1])
    old = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old)
    rng = np.random.default_rng(0)
    print(f"numpy {np.__version__}")
    print("| values | full sort ms | np.partition ms | np.percentile ms |")
    print("|---|---|---|---|")
    for n in (2_000, 27_000, 145_000):
        x = np.round(rng.normal(3000, 200, n) * 4).astype(np.float32) / 4
        assert np.array_equal(old.percentiles(x, (1.0, 99.0)), percentiles(x, (1.0, 99.0)))
        print(f"| {n:,} | {best_ms(old.percentiles, x):.3f} | {best_ms(percentiles, x):.3f} | "
              f"{best_ms(np.percentile, x):.3f} |")


if __name__ == "__main__":
    main()
