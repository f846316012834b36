"""The shipped verifier and a refit on the validation poses a `train pose-verifier
--alternatives 2 --cache F` run collected (both pairs of each box): success at <= 2 / 5 /
10 % false poses, the pipeline's pick (frame_picks), thresholds chosen on these frames.
usage: python val_compare.py CACHE.npz REFIT.pt"""
import sys

import numpy as np

from ledgepose.train.pose_verifier import choose_threshold, rates_at
from ledgepose.verifier import default_verifier, load_verifier

with np.load(sys.argv[1]) as z:
    va = {k[3:]: z[k] for k in z.files if k.startswith("va_")}
print(f"{len(va['label'])} validation poses, {int(va['positive'].sum())} + "
      f"{int((~va['positive']).sum())} frames; alternatives: {int((va['alt'] > 0).sum())}")
for name, v in (("shipped", default_verifier()), ("refit", load_verifier(sys.argv[2]))):
    s = v(va["features"], va["patch"])
    row = []
    for fp in (0.02, 0.05, 0.10):
        t = choose_threshold(s, va, fp)
        row.append(f"{100 * rates_at(s, va, t)[0]:.1f} % (thr {t:.3f})")
    # and at the verifier's own threshold
    own = rates_at(s, va, v.threshold)
    print(f"{name}: " + " / ".join(row) + f"; at its threshold {v.threshold:.3f}: "
          f"{100 * own[0]:.1f} % / {100 * own[1]:.1f} % false")
    one = {k: val[va["alt"] == 0] for k, val in va.items() if k != "positive"}
    one["positive"] = va["positive"]
    s1 = s[va["alt"] == 0]
    print("  best pair only: " + " / ".join(
        f"{100 * rates_at(s1, one, choose_threshold(s1, one, fp))[0]:.1f} %"
        for fp in (0.02, 0.05, 0.10)))
