"""What a perfect choice among a box's pairs would give: on ``choice_collect.py`` files, the
verifier's own choice against a right pair (the verifier's likeliest of them) wherever the box
has one, each scored by the verifier's probability of the pair chosen.

usage: python choice_oracle.py F.npz ...
"""

import sys

import numpy as np

KS = (3, 6, 10, 20)

for f in sys.argv[1:]:
    d = np.load(f)
    p, r, pos = d["prob"], d["right"], d["positive"]
    found = np.isfinite(p[:, 0])
    pr = np.where(np.isfinite(p), p, -1.0)
    k0 = np.argmax(pr, 1)
    kr = np.where(r.any(1), np.argmax(np.where(r, pr, -2.0), 1), k0)
    for name, k in (("verifier's choice", k0), ("a right pair when there is one", kr)):
        i = np.arange(len(k))
        sc = np.where(found, pr[i, k], -1.0)
        ok = r[i, k] & pos & found
        neg = np.sort(sc[~pos])[::-1]
        print(f"{f} {name}: right at any score {ok.sum()}, at 0.5008 {(ok & (sc >= 0.5008)).sum()}"
              f", at {KS} false {[int((ok & (sc > neg[j])).sum()) for j in KS]}")
