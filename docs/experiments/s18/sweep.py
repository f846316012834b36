"""Right / false poses of bench-pipeline JSONs at score thresholds.
usage: python sweep.py A.json[:THR] B.json[:THR] ..."""
import json
import sys

import numpy as np

for arg in sys.argv[1:]:
    path, _, thr = arg.partition(":")
    d = json.load(open(path))
    for row in d["results"]:
        pf = row["per_frame"]
        pos = np.array([p["positive"] for p in pf])
        sc = np.array([-1.0 if p["score"] is None else p["score"] for p in pf])
        ok = np.array([p["ok"] for p in pf])
        thrs = [float(thr)] if thr else []
        thrs += [0.2, 0.3, 0.4, 0.5, 0.6]
        # thresholds that allow k false poses
        neg = np.sort(sc[~pos])[::-1]
        print(f"{path} {row.get('runtime')} ({pos.sum()} + {(~pos).sum()} frames)")
        for t in thrs:
            r, f = int((ok & (sc >= t)).sum()), int((~pos & (sc >= t)).sum())
            print(f"  thr {t:.3f}: right {r} ({100 * r / pos.sum():.1f} %), false {f} "
                  f"({100 * f / (~pos).sum():.1f} %)")
        for k in (3, 6, 15):
            if k < len(neg):
                t = neg[k] + 1e-9
                r = int((ok & (sc >= t)).sum())
                print(f"  at {k} false (thr {t:.3f}): right {r} ({100 * r / pos.sum():.1f} %)")
