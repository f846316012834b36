"""Offline: the verifier chooses between the search's best and second pair only when the
best pair's verifier score is below SKIP (rank_SEED_rank{0,1}.json from the first
version of the experiment: the pair search's K-th candidate, every pose returned).
usage: python skip.py DIR SEED"""
import sys

import numpy as np
from runs import load

d, seed = sys.argv[1], sys.argv[2]
pos, sc, ok = load([f"{d}/rank_{seed}_rank{k}.json" for k in (0, 1)])
thr = 0.497
print("skip at | right | false | frames measuring the second pair")
for skip in (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.01):
    look = (sc[0] < skip) & (sc[0] >= 0)
    use = np.where(look & (sc[1] > sc[0]), 1, 0)
    s = sc[use, np.arange(len(pos))]
    o = ok[use, np.arange(len(pos))]
    print(f"{skip:.2f} | {int((o & pos & (s >= thr)).sum())} | {int((~pos & (s >= thr)).sum())}"
          f" | {int(look.sum())} of {int((sc[0] >= 0).sum())} with a pose")
