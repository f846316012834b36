"""A perceptron predicting both edges' offsets of narrow pairs (narrow_collect.py's data),
against the shipped near-edge offset, by the geometry bench's success rule on pixel widths.

usage: python narrow_fit.py TRAIN.npz VAL.npz[,VAL2.npz] MAX_WIDTH_PX FINE [EPOCHS]
FINE 1: the fine profile as inputs beside the shipped model's features; pairs narrower than
MAX_WIDTH_PX get both predicted offsets, the others the shipped shift.
"""

from __future__ import annotations

import sys

import numpy as np
import torch


def features(d: dict, fine: bool) -> np.ndarray:
    x = d["x"].astype(np.float32)
    if not fine:
        return x
    f = d["fine"].astype(np.float32)
    c = f[:, f.shape[1] // 2][:, None]
    return np.concatenate([x, (f - c) / (f.std(1, keepdims=True) + 1e-3)], 1)


def main() -> None:
    torch.set_num_threads(1)
    tr = dict(np.load(sys.argv[1]))
    wmax, fine = float(sys.argv[3]), bool(int(sys.argv[4]))
    epochs = int(sys.argv[5]) if len(sys.argv) > 5 else 100
    m = tr["right"] & (tr["w_est"] < wmax)
    x = features(tr, fine)[m]
    y = np.clip(np.stack([tr["off_near"], tr["off_far"]], 1)[m], -3, 3).astype(np.float32)
    print(f"training pairs {m.sum()} of {len(m)}")
    mu, sd = x.mean(0), x.std(0) + 1e-6
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Dropout(0.1), torch.nn.Linear(x.shape[1], 128),
                              torch.nn.ReLU(), torch.nn.Dropout(0.1), torch.nn.Linear(128, 128),
                              torch.nn.ReLU(), torch.nn.Linear(128, 2))
    opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-2)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    xt, yt = torch.tensor((x - mu) / sd), torch.tensor(y)
    for _ in range(epochs):
        net.train()
        perm = torch.randperm(len(xt))
        for b in range(0, len(xt), 256):
            i = perm[b:b + 256]
            loss = torch.nn.functional.huber_loss(net(xt[i]), yt[i], delta=0.5)
            opt.zero_grad()
            loss.backward()
            opt.step()
        sched.step()
    net.eval()
    for path in sys.argv[2].split(","):
        v = dict(np.load(path))
        with torch.no_grad():
            p = net(torch.tensor((features(v, fine) - mu) / sd)).numpy().clip(-3, 3)
        narrow = v["w_est"] < wmax

        def success(w: np.ndarray, v: dict = v) -> np.ndarray:
            return (v["d_or"] < 2) & (np.abs(w - v["w_true"]) / v["w_true"] < 0.1)

        shipped = success(v["w_est"] + v["shipped_shift"])
        both = success(np.where(narrow, v["w_est"] + p[:, 0] + p[:, 1],
                                v["w_est"] + v["shipped_shift"]))
        r = v["right"] & narrow

        def mae(a: np.ndarray, r: np.ndarray = r) -> float:
            return float(np.mean(np.abs(a[r])))

        print(f"{path}: {len(narrow)} scenes, {narrow.sum()} narrow; success: none "
              f"{success(v['w_est']).mean():.4f}, shipped {shipped.mean():.4f}, both edges "
              f"{both.mean():.4f}; narrow pairs {shipped[narrow].mean():.3f} -> "
              f"{both[narrow].mean():.3f}; near-edge MAE px {mae(v['off_near']):.3f} -> "
              f"{mae(v['off_near'] - v['shipped_shift']):.3f} shipped, "
              f"{mae(v['off_near'] - p[:, 0]):.3f} new; far {mae(v['off_far']):.3f} -> "
              f"{mae(v['off_far'] - p[:, 1]):.3f}")


if __name__ == "__main__":
    main()
