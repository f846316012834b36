"""Other rules for the verifier's choice among a box's pairs, on ``choice_collect.py``
files: pick argmax(logit(p_k) - MU * k) and score the frame by that pair's probability;
right poses at the shipped threshold and at equal false poses.

usage: python choice_eval.py NAME=F.npz[,G.npz] ... [--mu 0,0.5,1,2]
"""

import sys

import numpy as np

KS = (3, 6, 10, 20, 30)


def evaluate(d, mu):
    p = np.clip(d["prob"], 1e-6, 1 - 1e-6)
    lg = np.log(p / (1 - p)) - mu * np.arange(3)[None]
    lg = np.where(np.isfinite(d["prob"]), lg, -np.inf)
    found = np.isfinite(d["prob"][:, 0])
    k = np.argmax(lg, 1)
    r = np.arange(len(k))
    score = np.where(found, d["prob"][r, k], -1.0)
    ok = d["right"][r, k] & d["positive"] & found
    neg = np.sort(score[~d["positive"]])[::-1]
    return (int(ok.sum()), int((ok & (score >= 0.5008)).sum()),
            int((~d["positive"] & (score >= 0.5008)).sum()),
            [int((ok & (score > neg[j])).sum()) for j in KS if j < len(neg)])


def main():
    mus = [0.0, 0.5, 1.0, 2.0, 4.0, 100.0]
    for a in sys.argv[1:]:
        if a.startswith("--mu"):
            mus = [float(x) for x in a.split("=", 1)[1].split(",")]
    for a in sys.argv[1:]:
        if a.startswith("--"):
            continue
        name, files = a.split("=")
        zs = [np.load(f) for f in files.split(",")]
        d = {k: np.concatenate([z[k] for z in zs]) for k in ("positive", "prob", "right")}
        anyr = int(d["right"].any(1).sum())
        print(f"{name}: a right pair among those scored in {anyr}")
        for mu in mus:
            top, rt, ft, at = evaluate(d, mu)
            print(f"  mu {mu:5g}: right at any score {top}; at 0.5008 {rt} / {ft} false; "
                  f"at {KS} false {at}")


if __name__ == "__main__":
    main()
