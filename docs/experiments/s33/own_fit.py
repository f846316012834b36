"""Fit the re-ranking rule on ``own_collect.py`` files with the shipped 25 features and
with the own-angle ones added, and count right first candidates on validation files.

usage: python own_fit.py TRAIN.npz,TRAIN2.npz NAME=VAL.npz ... [--seeds 0,1,2]
       [--cols base,all,...] [--out-all F.pt]
"""

import argparse

import numpy as np
from ledgepose.geometry import rerank_rule as R
from ledgepose.geometry.cross_section import default_cross_section_model

from ledgepose.train.rerank_rule import first_right, fit_rule

BASE = R.RULE_FEATURES


def subset(d, cols):
    out = dict(d)
    out["features"] = d["features"][..., cols]
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("train")
    p.add_argument("vals", nargs="+")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--hidden", type=int, default=32)
    a = p.parse_args()
    names = None
    tr = []
    for f in a.train.split(","):
        z = np.load(f)
        names = [str(n) for n in z["names"]]
        tr.append({k: z[k] for k in ("features", "scores", "right", "count")})
    train = {k: np.concatenate([d[k] for d in tr]) for k in tr[0]}
    vals = {}
    for v in a.vals:
        n, f = v.split("=")
        z = np.load(f)
        vals[n] = {k: z[k] for k in ("features", "scores", "right", "count")}
    own = [i for i, n in enumerate(names) if n not in BASE]
    variants = {"base": list(range(len(BASE))),
                "all": list(range(len(names))),
                "own_for_profile": [i for i, n in enumerate(names) if i not in (0, 2, 3, 19, 20,
                                                                                21, 23, 24)]}
    rank_weight = default_cross_section_model().rank_weight
    print("train boxes", len(train["count"]), "own features", [names[i] for i in own])
    for vname, cols in variants.items():
        feats = tuple(names[i] for i in cols)
        R.RULE_FEATURES = feats  # the rule's check reads the module's names
        R.RerankRule.__init__.__defaults__ = (feats, None)
        res = {n: [] for n in vals}
        for s in (int(x) for x in a.seeds.split(",")):
            rule = fit_rule(subset(train, cols), hidden=a.hidden, seed=s)
            for n, d in vals.items():
                res[n].append(first_right(subset(d, cols), rule, rank_weight))
        for n, rs in res.items():
            r0 = rs[0]
            print(f"{vname:16s} {n:6s} boxes {r0['boxes']} search {r0['search']} profile_rule "
                  f"{r0['profile_rule']} learned {[r['learned_rule'] for r in rs]} "
                  f"any {r0['any']}")
    R.RULE_FEATURES = BASE


if __name__ == "__main__":
    main()
