"""Right / false poses of bench-pipeline JSONs (every pose returned), summed over the files
given for each estimator: at a threshold, and at the same numbers of false poses.

usage: python combine.py NAME=THRESHOLD:A.json,B.json ... [--k 10,20,30]"""

import json
import sys

import numpy as np

args = [a for a in sys.argv[1:] if not a.startswith("--k")]
ks = [10, 20, 30, 50]
for a in sys.argv[1:]:
    if a.startswith("--k"):
        ks = [int(x) for x in a.split("=", 1)[1].split(",")]
for arg in args:
    name, _, rest = arg.partition("=")
    thr, _, files = rest.partition(":")
    pos, sc, ok = [], [], []
    for f in files.split(","):
        for p in json.load(open(f))["results"][0]["per_frame"]:
            pos.append(p["positive"])
            sc.append(-1.0 if p["score"] is None else p["score"])
            ok.append(p["ok"])
    pos, sc, ok = np.array(pos), np.array(sc), np.array(ok)
    t = float(thr)
    neg = np.sort(sc[~pos])[::-1]
    at = ", ".join(f"{k}: {int((ok & (sc > neg[k])).sum())}" for k in ks if k < len(neg))
    print(f"{name:12s} ({pos.sum()} + {(~pos).sum()}) any score {int(ok.sum())}; at {t:.3f}: "
          f"right {int((ok & (sc >= t)).sum())}, false {int((~pos & (sc >= t)).sum())}; "
          f"right at k false: {at}")
