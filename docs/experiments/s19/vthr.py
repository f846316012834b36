"""The shipped verifier at three thresholds on the validation poses of a `train
pose-verifier --alternatives 2 --cache F` run: success / false poses with the two-pair pick
and with the best pair only. usage: python vthr.py CACHE.npz"""
import sys

import numpy as np

from ledgepose.train.pose_verifier import rates_at
from ledgepose.verifier import default_verifier

with np.load(sys.argv[1]) as z:
    va = {k[3:]: z[k] for k in z.files if k.startswith("va_")}
v = default_verifier()
s = v(va["features"], va["patch"])
best = va["alt"] == 0
one = {k: val[best] for k, val in va.items() if k != "positive"}
one["positive"] = va["positive"]
for t in (0.497, 0.52, 0.549):
    a, b = rates_at(s, va, t), rates_at(s[best], one, t)
    print(f"{t}: two pairs {100 * a[0]:.1f} % / {100 * a[1]:.2f} % false, best pair "
          f"{100 * b[0]:.1f} % / {100 * b[1]:.2f} %")
