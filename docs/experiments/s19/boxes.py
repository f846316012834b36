"""Would the verifier gain by choosing among every box's poses, not only among the pairs of
the box the detector x geometry score ranks first? The validation poses of a `train
pose-verifier --alternatives 2 --cache F` run (all boxes, both pairs), the shipped verifier.
usage: python boxes.py CACHE.npz"""
import sys

import numpy as np

from ledgepose.train.pose_verifier import frame_picks
from ledgepose.verifier import default_verifier

with np.load(sys.argv[1]) as z:
    va = {k[3:]: z[k] for k in z.files if k.startswith("va_")}
s = default_verifier()(va["features"], va["patch"])
nf, pos = len(va["positive"]), va["positive"]
pick_s, pick_y = np.full(nf, -np.inf), np.zeros(nf, bool)
for k in range(len(s)):  # the verifier's best pose of the frame, any box
    f = va["frame"][k]
    if s[k] > pick_s[f]:
        pick_s[f], pick_y[f] = s[k], va["label"][k]
cur_s, cur_y, _ = frame_picks(s, va)
boxes = np.bincount(va["frame"][va["alt"] == 0], minlength=nf)
print(f"frames with poses in more than one box: {int((boxes > 1).sum())} of {nf}")
for t in (0.497, 0.549):
    for name, ps, py in (("the pipeline's pick", cur_s, cur_y), ("any box", pick_s, pick_y)):
        keep = ps >= t
        print(f"{t} {name}: {100 * (keep & py & pos).sum() / pos.sum():.1f} % right, "
              f"{100 * (keep & ~pos).sum() / (~pos).sum():.2f} % false")
