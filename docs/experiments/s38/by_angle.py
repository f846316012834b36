"""Pipeline success by the ledge's angle to the nearest image axis, from a
`ledgepose bench pipeline ... --out R.json --cache C.npz` run (the cache holds the truth).

usage: python by_angle.py R.json C.npz
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main() -> None:
    res = json.load(open(sys.argv[1]))["results"][0]["per_frame"]
    meta = json.loads(str(np.load(sys.argv[2], allow_pickle=True)["meta"]))
    pos = np.array(meta["positive"], bool)
    o = np.array(meta["orientation_deg"], float)[pos]
    ok = np.array([p["ok"] for p in res], bool)[pos]
    found = np.array([p["found"] for p in res], bool)[pos]
    ax = np.minimum(o % 90.0, 90.0 - o % 90.0)
    print("| deg from the nearest axis | frames | success | a pose returned |")
    print("|---|---|---|---|")
    for lo, hi in ((0, 5), (5, 10), (10, 20), (20, 30), (30, 45.01)):
        s = (ax >= lo) & (ax < hi)
        print(f"| {lo}-{hi:g} | {s.sum()} | {100 * ok[s].mean():.1f} % | "
              f"{100 * found[s].mean():.1f} % |")
    print(f"| all | {len(ok)} | {100 * ok.mean():.1f} % | {100 * found.mean():.1f} % |")


if __name__ == "__main__":
    main()
