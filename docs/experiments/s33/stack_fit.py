"""Fit a stacker over the verifier's score and the cross-section evidence of
``stack_collect.py`` files, and count right poses at equal false poses on others.

usage: python stack_fit.py TRAIN.npz NAME=VAL.npz ... [--cols a,b,...] [--hidden H]
       [--label right|right_vs_empty] [--max-false 0.02]
"""

import argparse

import numpy as np
import torch

KS = (3, 6, 10, 20)


def design(d, cols):
    names = [str(n) for n in d["names"]]
    s = np.clip(d["score"], 1e-6, 1 - 1e-6)
    feats = [np.log(s / (1 - s))]
    x = d["xs"]
    for c in cols:
        v = x[:, names.index(c)]
        feats.append(np.where(np.isfinite(v), v, 0.0))
    return np.stack(feats, -1)


def at_k(score, d):
    pos, ok, found = d["positive"], d["ok"], d["found"]
    sc = np.where(found, score, -np.inf)
    neg = np.sort(sc[~pos])[::-1]
    return [int((ok & (sc > neg[k])).sum()) for k in KS]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("train")
    p.add_argument("vals", nargs="+")
    p.add_argument("--cols", default="lp1,lp2,lp1_max,lp2_max,gap,rule_top,rule_margin")
    p.add_argument("--hidden", type=int, default=0)
    p.add_argument("--label", default="right")
    p.add_argument("--max-false", type=float, default=0.02)
    p.add_argument("--epochs", type=int, default=300)
    a = p.parse_args()
    cols = [c for c in a.cols.split(",") if c]
    tr = dict(np.load(a.train))
    keep = tr["found"] & (tr["positive"] | True)
    if a.label == "right_vs_empty":
        keep &= tr["ok"] | ~tr["positive"]
    x = design(tr, cols)[keep]
    y = tr["ok"][keep].astype(np.float32)
    mu, sd = x.mean(0), x.std(0) + 1e-6
    xt = torch.tensor((x - mu) / sd, dtype=torch.float32)
    yt = torch.tensor(y)
    torch.manual_seed(0)
    f = xt.shape[1]
    net = torch.nn.Linear(f, 1) if a.hidden == 0 else torch.nn.Sequential(
        torch.nn.Linear(f, a.hidden), torch.nn.ReLU(), torch.nn.Linear(a.hidden, 1))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2, weight_decay=1e-4)
    for _ in range(a.epochs):
        loss = torch.nn.functional.binary_cross_entropy_with_logits(net(xt)[:, 0], yt)
        opt.zero_grad()
        loss.backward()
        opt.step()

    def score(d):
        z = torch.tensor((design(d, cols) - mu) / sd, dtype=torch.float32)
        with torch.no_grad():
            return net(z)[:, 0].numpy()

    st = score(tr)
    negs = np.sort(np.where(tr["found"] & ~tr["positive"], st, -np.inf))[::-1]
    thr = negs[int(a.max_false * (~tr["positive"]).sum())]
    vneg = np.sort(np.where(tr["found"] & ~tr["positive"], tr["score"], -np.inf))[::-1]
    vthr = vneg[int(a.max_false * (~tr["positive"]).sum())]
    print(f"cols {cols} hidden {a.hidden} label {a.label}; train loss {float(loss):.4f}; "
          f"thresholds at {a.max_false:.0%} false on the training frames: verifier {vthr:.4f}, "
          f"stacked {thr:.3f}")
    if a.hidden == 0:
        print("  weights", np.round(net.weight.detach().numpy()[0], 2))
    for v in [("train", tr)] + [(s.split("=")[0], dict(np.load(s.split("=")[1])))
                                for s in a.vals]:
        name, d = v
        s_new = score(d)
        pos, ok, found = d["positive"], d["ok"], d["found"]
        r0 = int((ok & (d["score"] >= 0.5008)).sum())
        f0 = int((~pos & found & (d["score"] >= 0.5008)).sum())
        r1 = int((ok & (s_new >= thr)).sum())
        f1 = int((~pos & found & (s_new >= thr)).sum())
        print(f"  {name:8s} ({pos.sum()}+{(~pos).sum()}) any {ok.sum()}: verifier at 0.5008 "
              f"{r0}/{f0}, at k={KS} false {at_k(d['score'], d)}; stacked at its threshold "
              f"{r1}/{f1}, at k false {at_k(s_new, d)}")


if __name__ == "__main__":
    main()
