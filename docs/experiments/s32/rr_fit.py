"""Fit a ranking rule for the cross-section re-ranking's candidates on ``rr_collect.py``
files, and count the right first candidates under the search's order, the shipped rule
(profile score - 1.5 x place) and the fitted rule on other files.

usage: python rr_fit.py TRAIN.npz[,TRAIN2.npz] [--hidden H ...] [--epochs E] [--out W]
       NAME=VAL.npz ...
"""

import argparse

import numpy as np
import torch
from ledgepose.geometry.cross_section import default_cross_section_model, rank_order

K = 8
FEATS = ("xs", "inside", "lp1", "lp2", "rank", "logit", "logit_gap", "log_hand", "log_fit",
         "has_fit", "contrast", "homogeneity", "sides", "centrality", "coverage", "width",
         "log_prior", "polarity", "log_width_rel")
NEW = ("xs_gap", "lp1_gap", "lp2_gap", "dangle", "xs_place", "xs_best")
USE_NEW = True


def features(d):
    """``(R, K, F)`` features and ``(R, K)`` validity of a collected file."""
    r = len(d["count"])
    valid = np.arange(K)[None] < d["count"][:, None]
    xs = d["xs_score"]
    inside = np.isfinite(xs)
    f = {"xs": np.where(inside, np.maximum(xs, -60.0), -60.0) / 10.0,
         "inside": inside.astype(float),
         "lp1": np.where(np.isfinite(d["lp1"]), np.maximum(d["lp1"], -30.0), -30.0) / 10.0,
         "lp2": np.where(np.isfinite(d["lp2"]), np.maximum(d["lp2"], -30.0), -30.0) / 10.0,
         "rank": np.tile(np.arange(K, dtype=float), (r, 1)) / 4.0}
    lg = np.nan_to_num(d["ranker_logit"], nan=0.0)
    f["logit"] = lg / 5.0
    f["logit_gap"] = (lg - lg[:, :1]) / 5.0
    f["log_hand"] = np.log(np.maximum(np.nan_to_num(d["hand"], nan=1e-4), 1e-4)) / 5.0
    fit = d["fit"]
    f["has_fit"] = np.isfinite(fit).astype(float)
    f["log_fit"] = np.log(np.maximum(np.nan_to_num(fit, nan=1.0), 1e-4)) / 5.0
    for t in ("contrast", "homogeneity", "sides", "centrality", "coverage", "width", "polarity"):
        f[t] = np.nan_to_num(d[t], nan=0.0)
    f["log_prior"] = np.log(np.maximum(np.nan_to_num(d["prior"], nan=1.0), 1e-4)) / 5.0
    f["log_width_rel"] = np.log(np.maximum(np.nan_to_num(d["width_rel"], nan=1.0), 1e-3))
    names = list(FEATS)
    if USE_NEW and "joint" in d:
        xc = np.where(inside & valid, xs, -np.inf)
        f["xs_gap"] = np.maximum(np.where(inside, xs, -60.0) - d["joint"][:, None], -60.0) / 10.0
        f["lp1_gap"] = (np.maximum(np.nan_to_num(d["lp1"], nan=-30.0, neginf=-30.0), -30.0)
                        - d["lp1max"][:, None]) / 10.0
        f["lp2_gap"] = (np.maximum(np.nan_to_num(d["lp2"], nan=-30.0, neginf=-30.0), -30.0)
                        - d["lp2max"][:, None]) / 10.0
        f["dangle"] = np.minimum(np.nan_to_num(d["dangle"], nan=0.0), 5.0)
        place = np.argsort(np.argsort(-xc, axis=1, kind="stable"), axis=1)
        f["xs_place"] = place / 4.0
        f["xs_best"] = (place == 0).astype(float)
        names += list(NEW)
    x = np.stack([f[k] for k in names], -1)
    return np.where(valid[..., None], x, 0.0), valid


def load(paths):
    ds = [dict(np.load(p)) for p in paths.split(",")]
    return {k: np.concatenate([d[k] for d in ds]) for k in ds[0]}


class Rule(torch.nn.Module):
    def __init__(self, n, hidden):
        super().__init__()
        self.net = (torch.nn.Linear(n, 1) if hidden == 0 else
                    torch.nn.Sequential(torch.nn.Linear(n, hidden), torch.nn.ReLU(),
                                        torch.nn.Linear(hidden, 1)))

    def forward(self, x):
        return self.net(x).squeeze(-1)


def fit(d, hidden, epochs, seed=0):
    torch.manual_seed(seed)
    x, valid = features(d)
    y = np.nan_to_num(d["right"], nan=0.0) > 0
    keep = (y & valid).any(1)
    x, valid, y = (torch.as_tensor(a[keep]) for a in (x, valid, y))
    x = x.float()
    m = Rule(x.shape[-1], hidden)
    opt = torch.optim.Adam(m.parameters(), lr=1e-2, weight_decay=1e-4)
    for _ in range(epochs):
        perm = torch.randperm(len(x))
        for b in range(0, len(x), 256):
            i = perm[b:b + 256]
            s = m(x[i]).masked_fill(~valid[i], -1e9)
            ls = torch.log_softmax(s, -1)
            loss = -(torch.logsumexp(ls.masked_fill(~(y[i] & valid[i]), -1e9), -1)).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return m.eval()


def firsts(d, m, rank_weight):
    right = np.nan_to_num(d["right"], nan=0.0) > 0
    x, valid = features(d)
    with torch.no_grad():
        s = m(torch.as_tensor(x).float()).numpy()
    s = np.where(valid, s, -np.inf)
    learned = right[np.arange(len(s)), s.argmax(1)]
    shipped = np.array([right[r, rank_order(np.where(valid[r], d["xs_score"][r], -np.inf)
                                            [:d["count"][r]], rank_weight)[0]]
                        for r in range(len(s))])
    return {"rows": len(s), "search": int(right[:, 0].sum()), "shipped": int(shipped.sum()),
            "learned": int(learned.sum()), "any": int((right & valid).any(1).sum())}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("train")
    ap.add_argument("vals", nargs="*")
    ap.add_argument("--hidden", type=int, nargs="+", default=[0, 32])
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--out")
    a = ap.parse_args()
    rw = default_cross_section_model().rank_weight
    tr = load(a.train)
    sets = {"train": tr, **{v.split("=")[0]: load(v.split("=")[1]) for v in a.vals}}
    print(f"rank weight of the shipped rule {rw}; right first candidates (of rows; any = "
          f"some candidate right)")
    print("| hidden | set | rows | search's order | shipped rule | fitted rule | any |")
    print("|---|---|---|---|---|---|---|")
    for h in a.hidden:
        m = fit(tr, h, a.epochs)
        if a.out:
            torch.save(m.state_dict(), f"{a.out}.h{h}.pt")
        for name, d in sets.items():
            r = firsts(d, m, rw)
            print(f"| {h} | {name} | {r['rows']} | {r['search']} | {r['shipped']} | "
                  f"{r['learned']} | {r['any']} |", flush=True)


if __name__ == "__main__":
    main()
