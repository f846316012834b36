"""Offline: the second pair taken only when the verifier rates it at least M above the
best pair (rank_SEED_rank{0,1}.json of the first, offline experiment; no gap gate).
usage: python margin.py DIR SEED"""
import sys

import numpy as np
from runs import load

d, seed = sys.argv[1], sys.argv[2]
pos, sc, ok = load([f"{d}/rank_{seed}_rank{k}.json" for k in (0, 1)])
thr = 0.497
print("margin | right | false | at 3 / 6 false")
for m in (0.0, 0.05, 0.1, 0.2, 0.3, np.inf):
    use = np.where(sc[1] > sc[0] + m, 1, 0)
    s, o = sc[use, np.arange(len(pos))], ok[use, np.arange(len(pos))]
    neg = np.sort(s[~pos])[::-1]
    at = [int((o & pos & (s >= neg[k] + 1e-9)).sum()) for k in (3, 6)]
    print(f"{m} | {int((o & pos & (s >= thr)).sum())} | {int((~pos & (s >= thr)).sum())} | "
          f"{at[0]} / {at[1]}")
