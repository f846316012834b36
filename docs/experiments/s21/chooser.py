"""A learned choice between the pair search's alternatives of one box (an experiment).

The shipped pipeline measures the search's best two pairs of a box and returns the one the
pose verifier rates higher. The verifier was trained to say whether one pose is right, not
which of two is; on boxes where exactly one of the alternatives is right it picks that one
in about 63 % of the boxes (the search's order alone: 56 %). Here a small network reads
every alternative of a box at once (the verifier's logit, the pose features, each minus the
box's best pair's) and is trained with a listwise loss (softmax over the box's
alternatives, the probability mass on the right ones) on rendered frames with a ledge.

usage: PV=prev.pt python chooser.py fit TRAIN.npz[,TRAIN2.npz] VAL.npz OUT.pt
       PV=prev.pt python chooser.py eval OUT.pt VAL.npz

PV: the verifier whose choice it is compared with; the session's runs used the one shipped
before the wide patch (`git show 61d629f:models/weights/pose_verifier.pt > prev.pt`), which
reads the strip patch that `collect_alts.py` collects.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import torch
from torch import nn

from ledgepose.verifier import load_verifier

K = 3


def default_verifier():
    return load_verifier(os.environ["PV"])


def _logit(p):
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return np.log(p / (1 - p))


def boxes(d: dict, score: np.ndarray):
    """(X (B, K, F), mask (B, K), right (B, K), rows (B, K)) of the boxes with >= 2 alts."""
    key = d["frame"].astype(np.int64) * 1000 + d["rank"]
    order = np.lexsort((d["alt"], key))
    groups: dict[int, list[int]] = {}
    for i in order:
        groups.setdefault(int(key[i]), []).append(int(i))
    gs = [g for g in groups.values() if len(g) > 1]
    f = d["features"]
    lg = _logit(score)
    nf = f.shape[1] * 2 + 3
    X = np.zeros((len(gs), K, nf), np.float32)
    M = np.zeros((len(gs), K), bool)
    Y = np.zeros((len(gs), K), bool)
    R = np.full((len(gs), K), -1)
    for b, g in enumerate(gs):
        g = g[:K]
        base = f[g[0]]
        for a, i in enumerate(g):
            X[b, a] = np.concatenate([[lg[i], lg[i] - lg[g[0]], float(a)], f[i], f[i] - base])
            M[b, a], Y[b, a], R[b, a] = True, bool(d["label"][i]), i
    return X, M, Y, R


class Chooser(nn.Module):
    def __init__(self, nf: int, mean, std, hidden: int = 64):
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))
        self.net = nn.Sequential(nn.Linear(2 * nf, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                                 nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, x, m):
        x = (x - self.mean) / self.std
        # each alternative also sees the mean of its box (a listwise context)
        ctx = (x * m[..., None]).sum(1, keepdim=True) / m.sum(1, keepdim=True)[..., None]
        z = self.net(torch.cat([x, ctx.expand_as(x)], -1))[..., 0]
        return z.masked_fill(~m, -1e9)


def fit(train, val, out, epochs=60, seed=0):
    v = default_verifier()
    Xs, Ms, Ys = [], [], []
    for p in train.split(","):
        d = dict(np.load(p))
        X, M, Y, _ = boxes(d, v(d["features"], d["patch"]))
        Xs.append(X), Ms.append(M), Ys.append(Y)
    X, M, Y = np.concatenate(Xs), np.concatenate(Ms), np.concatenate(Ys)
    keep = Y.any(1)
    X, M, Y = X[keep], M[keep], Y[keep]
    flat = X[M]
    mean, std = flat.mean(0), flat.std(0) + 1e-6
    torch.manual_seed(seed)
    net = Chooser(X.shape[-1], mean, std)
    opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-2)
    x, m, y = torch.as_tensor(X), torch.as_tensor(M), torch.as_tensor(Y)
    n = len(x)
    for ep in range(epochs):
        perm = torch.randperm(n)
        for s in range(0, n, 256):
            j = perm[s:s + 256]
            z = net(x[j], m[j])
            lse = torch.logsumexp(z, 1)
            lse_right = torch.logsumexp(z.masked_fill(~y[j], -1e9), 1)
            loss = (lse - lse_right).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        if (ep + 1) % 10 == 0:
            print(f"epoch {ep + 1} loss {loss.item():.3f}", evaluate(net, val, v, quiet=True))
    torch.save({"state": net.state_dict(), "nf": X.shape[-1]}, out)
    print("boxes", n)
    return net


def evaluate(net, val, v=None, quiet=False):
    v = v or default_verifier()
    d = dict(np.load(val))
    s = v(d["features"], d["patch"])
    X, M, Y, R = boxes(d, s)
    with torch.no_grad():
        z = net(torch.as_tensor(X), torch.as_tensor(M)).numpy()
    one = Y.sum(1) == 1
    pick_c = Y[np.arange(len(Y)), z.argmax(1)]
    sv = np.where(M, np.take(s, np.maximum(R, 0)), -1)
    pick_v = Y[np.arange(len(Y)), sv.argmax(1)]
    res = {"exactly_one": int(one.sum()), "chooser": int(pick_c[one].sum()),
           "verifier": int(pick_v[one].sum()), "alt0": int(Y[one, 0].sum()),
           "any_right_boxes": int(Y.any(1).sum()), "chooser_all": int(pick_c.sum()),
           "verifier_all": int(pick_v.sum())}
    # the verifier's score of the chosen pose must still pass the threshold
    sc_c = sv[np.arange(len(Y)), z.argmax(1)]
    sc_v = sv.max(1)
    for t in (0.497,):
        res[f"chooser_at_{t}"] = int((pick_c & (sc_c >= t)).sum())
        res[f"verifier_at_{t}"] = int((pick_v & (sc_v >= t)).sum())
        # the chooser among the alternatives the verifier passes
        zr = np.where(sv >= t, z, -np.inf)
        ok = (sv >= t).any(1)
        res[f"chooser_among_passed_{t}"] = int((Y[np.arange(len(Y)), zr.argmax(1)] & ok).sum())
    if not quiet:
        print(res)
    return res


if __name__ == "__main__":
    if sys.argv[1] == "fit":
        fit(sys.argv[2], sys.argv[3], sys.argv[4])
    else:
        ck = torch.load(sys.argv[2], weights_only=True)
        d = dict(np.load(sys.argv[3]))
        net = Chooser(ck["nf"], np.zeros(ck["nf"]), np.ones(ck["nf"]))
        net.load_state_dict(ck["state"])
        evaluate(net, sys.argv[3])
