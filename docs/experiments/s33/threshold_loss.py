"""Which right poses the verifier's threshold drops: on pipeline-bench JSONs (every pose
returned) and their frame caches, the share of right poses (any score) at or above the
threshold, by camera preset and by the ledge's width in pixels (focal length x width /
altitude).

usage: python threshold_loss.py THRESHOLD RESULTS.json=CACHE.npz ...
"""

import json
import sys

import numpy as np

thr = float(sys.argv[1])
rows = []
for arg in sys.argv[2:]:
    res, cache = arg.split("=")
    per = json.load(open(res))["results"][0]["per_frame"]
    meta = json.loads(str(np.load(cache)["meta"]))
    for i, p in enumerate(per):
        if not p["positive"] or not p["ok"]:
            continue
        cam = meta["cameras"][i]
        wpx = cam["fx"] * meta["width_m"][i] / meta["altitude_m"][i]
        rows.append((cam["name"], wpx, p["score"] >= thr))
names = sorted({r[0] for r in rows})
print(f"{len(rows)} right poses (any score), {sum(r[2] for r in rows)} at or above {thr}")
for n in names:
    k = [r[2] for r in rows if r[0] == n]
    print(f"  {n:18s} {len(k):4d} right, {np.mean(k):.1%} pass")
w = np.array([r[1] for r in rows])
ok = np.array([r[2] for r in rows])
for lo, hi in [(0, 6), (6, 10), (10, 15), (15, 25), (25, 40), (40, 1e9)]:
    m = (w >= lo) & (w < hi)
    print(f"  width {lo:>3}-{hi if hi < 1e9 else 'inf':>3} px {m.sum():4d} right, "
          f"{ok[m].mean() if m.any() else float('nan'):.1%} pass")
