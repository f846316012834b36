"""The verifier shipped before this session and the wide-patch one on the same held-out
poses (`wide.py collect 500 2000 880000 F.npz`: the fifteenth session's held-out frames),
each at its own threshold and at the thresholds its validation chose for <= 5 / 10 %.

usage: python heldout.py POSES.npz PREVIOUS.pt NEW.pt
"""

import sys

import numpy as np

from ledgepose.train.pose_verifier import frame_picks, rates_at
from ledgepose.verifier import load_verifier

d = dict(np.load(sys.argv[1]))
matched = []
for name, path in (("previous", sys.argv[2]), ("wide patch", sys.argv[3])):
    v = load_verifier(path)
    p = d["patch"] if len(v.contexts) == 1 else np.stack([d["patch"], d["wide"]], 1)
    s = v(d["features"], p)
    rows = {r["max_false"]: r["verifier_threshold"] for r in v.meta["validation"]["rows"]}
    out = []
    for mf in (0.02, 0.05, 0.10):
        ok, fp = rates_at(s, d, rows[mf])
        out.append(f"<= {mf:.0%} (thr {rows[mf]:.3f}): {100 * ok:.1f} % ({100 * fp:.1f} %)")
    print(f"{name:12s}", " | ".join(out))
    # at the same number of false poses (the threshold just above the k-th best negative)
    ps, py, pos = frame_picks(s, d)
    neg = np.sort(ps[~pos])[::-1]
    line = [f"{k} false: {int((py & pos & (ps >= np.nextafter(neg[k], np.inf))).sum())}"
            for k in (10, 20, 40, 100)]
    matched.append(f"{name:12s} right poses of {int(pos.sum())} at " + ", ".join(line))
print("\n".join(matched))
