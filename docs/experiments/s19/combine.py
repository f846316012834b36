"""Top-K re-ranking by the verifier, offline: per frame, the pose of the highest verifier
score among the pair search's K best candidates (rank_SEED_rankK.json from rank_eval.sh).
usage: python combine.py DIR SEED [THR]"""
import os
import sys

import numpy as np
from runs import load

d, seed = sys.argv[1], sys.argv[2]
thr = float(sys.argv[3]) if len(sys.argv) > 3 else 0.497
paths = [f"{d}/rank_{seed}_rank{k}.json" for k in range(4)]
pos, sc, ok = load([q for q in paths if os.path.exists(q)])
print(f"{pos.sum()} ledge + {(~pos).sum()} empty frames, threshold {thr}")
print("K | any right among K (oracle) | verifier's best: right / false | at 6 false | at 10 false")
for K in range(1, len(sc) + 1):
    best = np.argmax(sc[:K], axis=0)
    s = sc[:K][best, np.arange(len(pos))]
    o = ok[:K][best, np.arange(len(pos))]
    anyok = (ok[:K] & (sc[:K] >= 0)).any(0) & pos
    right = int((o & pos & (s >= thr)).sum())
    false = int((~pos & (s >= thr)).sum())
    neg = np.sort(s[~pos])[::-1]
    at = []
    for n in (6, 10):
        t = neg[n] + 1e-9
        at.append(int((o & pos & (s >= t)).sum()))
    print(f"{K} | {int(anyok.sum())} | {right} / {false} | {at[0]} | {at[1]}")
for k in range(len(sc)):
    print(f"rank {k} alone: right {int((ok[k] & pos & (sc[k] >= thr)).sum())}, "
          f"false {int((~pos & (sc[k] >= thr)).sum())}, "
          f"right at any score {int((ok[k] & pos).sum())}")
print("fallback: the best pose's verifier score first; only below the threshold the K best "
      "candidates' highest")
for K in range(2, len(sc) + 1):
    best = np.argmax(sc[:K], axis=0)
    use = np.where(sc[0] >= thr, 0, best)
    s = sc[use, np.arange(len(pos))]
    o = ok[use, np.arange(len(pos))]
    need = int((sc[0] < thr).sum())
    print(f"K={K}: right {int((o & pos & (s >= thr)).sum())}, false "
          f"{int((~pos & (s >= thr)).sum())}; frames that look again {need} of {len(pos)}")
