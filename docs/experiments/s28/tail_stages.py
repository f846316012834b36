"""Stage timings of `tail.py`'s output by slice: all frames, ledge / empty frames, the
slowest 10 % and 2 %; latency by the number of boxes searched.

usage: python tail_stages.py OUT.json [OTHER.json]   (OTHER: also check the same poses)
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main() -> None:
    rows = json.load(open(sys.argv[1]))
    lat = np.array([r["ms"] for r in rows])
    keys = sorted({k for r in rows for k in r["st"]})
    o = np.argsort(lat)
    n = len(rows)
    for name, sel in [("all", rows), ("ledge", [r for r in rows if r["pos"]]),
                      ("empty", [r for r in rows if not r["pos"]]),
                      ("slowest 10 %", [rows[i] for i in o[-n // 10:]]),
                      ("slowest 2 %", [rows[i] for i in o[-n // 50:]])]:
        st = {k: np.mean([r["st"].get(k, 0.0) for r in sel]) for k in keys}
        print(f"{name:13s} n={len(sel):3d} ms={np.mean([r['ms'] for r in sel]):5.1f} "
              f"boxes={np.mean([r['ncand'] for r in sel]):.2f} "
              f"segments={np.mean([sum(r['seg']) for r in sel]):5.0f} "
              f"crop px={np.mean([sum(r['area']) for r in sel]):7.0f} "
              + " ".join(f"{k}={v:.1f}" for k, v in st.items() if v > 0.2))
    for c in sorted({r["ncand"] for r in rows}):
        s = np.array([r["ms"] for r in rows if r["ncand"] == c])
        print(f"{c} boxes searched: {len(s)} frames, median {np.median(s):.1f} ms, "
              f"p99 {np.percentile(s, 99):.1f}")
    if len(sys.argv) > 2:
        other = json.load(open(sys.argv[2]))
        print("same poses:", all(a["pose"] == b["pose"] for a, b in zip(rows, other,
                                                                      strict=True)))


if __name__ == "__main__":
    main()
