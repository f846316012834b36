"""Bias or scatter? The width errors of poses on the right ledge (orientation within 2 deg,
width within 30 %) by the ledge's true width in pixels, from `ledgepose bench track --json`
reports (every pose the estimator returned).

usage: python width_scatter.py REPORT.json [REPORT.json ...]
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main() -> None:
    for path in sys.argv[1:]:
        rep = json.load(open(path))
        rows = []
        for s in rep["data"]:
            for f in s["frames"]:
                p = f["pose"]
                if p is None:
                    continue
                e = p["width_m"] / f["truth"]["width_m"] - 1
                d = abs(p["orientation_deg"] - f["truth"]["orientation_deg"]) % 180
                if min(d, 180 - d) <= 2 and abs(e) <= 0.3:
                    rows.append((f["truth"]["width_px"], e))
        r = np.array(rows)
        print(f"{path}: {len(r)} poses on the right ledge")
        for lo, hi in ((0, 4), (4, 6), (6, 8), (8, 12), (12, 20), (20, 40), (40, np.inf)):
            m = (r[:, 0] >= lo) & (r[:, 0] < hi)
            if m.sum() >= 5:
                far = np.mean(np.abs(r[m, 1]) > 0.1)
                print(f"  {lo}-{hi} px: {m.sum():4d} poses, width error median "
                      f"{np.median(r[m, 1]):+.3f}, beyond 10 % {far:.2f}")


if __name__ == "__main__":
    main()
