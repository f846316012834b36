"""Does the patch verifier gain from a wider view of the strip? (an experiment)

The shipped patch verifier reads the strip patch (`ledgepose.verifier.strip_patch`: rows
from 2 w + 8 px beyond one edge to as far beyond the other). Poses on frames without a
ledge are mostly strips that look like ledges (walkways, roads, beams): what lies farther
out (a roof on one side and the ground far below on the other, or the same ground on both)
might tell them apart. Here each pose also gets a *wide* patch, the same resampling with
6 w + 24 px beyond each edge, and a network that reads both (two channels) is compared with
one that reads the shipped patch alone, same recipe, same poses.

usage: python wide.py collect N NEG SEED OUT.npz [WORKERS]
       python wide.py fit TRAIN.npz VAL.npz [MEMBERS] [EPOCHS]
       python wide.py collect3 ... / fit3 ...: also a third, wider patch (12 w + 48 px)
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch
from torch import nn

WIDE_K, WIDE_PX = 6.0, 24.0
WIDER = (12.0, 48.0)   # a third, wider context (the second round: `collect3`, `fit3`)


def wide_patch(frame, edges, nadir_px, hw=(40, 32), context=None):
    """strip_patch with 6 w + 24 px of context beyond each edge (same orientation rules)."""
    from ledgepose.geometry.ranker import sample_strips

    rows, cols = hw
    e = np.asarray(edges, np.float64).reshape(2, 4)
    d = e[:, 2:] - e[:, :2]
    d = d / (np.linalg.norm(d, axis=1, keepdims=True) + 1e-12)
    if d[0] @ d[1] < 0:
        d[1] = -d[1]
    t = d.mean(0)
    t = t / (np.linalg.norm(t) + 1e-12)
    n = np.array([-t[1], t[0]])
    rho = 0.5 * (e[:, :2] + e[:, 2:]) @ n
    s = np.stack([e[:, :2] @ t, e[:, 2:] @ t], 1)
    s0, s1 = s.min(1).max(), s.max(1).min()
    if s1 - s0 < 4:
        s0, s1 = s.min(), s.max()
    lo, hi = rho.min(), rho.max()
    k, px = context or (WIDE_K, WIDE_PX)
    margin = k * max(hi - lo, 1.0) + px
    r = np.linspace(lo - margin, hi + margin, rows)
    if n @ np.asarray(nadir_px, np.float64).reshape(2) > 0.5 * (lo + hi):
        r = r[::-1]
    return sample_strips(frame, t[None], np.linspace(s0, s1, cols)[None], r[None])[0]


def _collect(frames, n, seed, third=False):
    from ledgepose.pipeline import box_poses
    from ledgepose.synth.thermal import render_scene
    from ledgepose.train.pose_verifier import _MAX_RANK, PRESETS, candidate_estimator, pose_is_right
    from ledgepose.verifier import pose_features, strip_patch

    est = candidate_estimator(None, threads=1, alternatives=1)
    rows = []
    for f in frames:
        sc = render_scene(seed + f, preset=PRESETS[f % len(PRESETS)], negative=f >= n)
        _, dbg = est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m, all=True,
                     return_debug=True)
        for r, (det, pose, g) in enumerate(zip(dbg.refined, dbg.poses, dbg.geometry,
                                               strict=False)):
            if r >= _MAX_RANK:
                break
            if pose is None:
                continue
            for a, (p, pair, edges) in enumerate(box_poses(pose, det, g)):
                x = pose_features(det, p, pair, g["width_range_px"], r, sc.frame.shape)
                if x is None:
                    continue
                right = sc.ledge is not None and pose_is_right(
                    p.orientation_deg, p.width_m, sc.ledge.orientation_deg, sc.ledge.width_m)
                nadir = (sc.camera.cx, sc.camera.cy)
                more = (wide_patch(sc.frame, edges, nadir, context=WIDER),) if third else ()
                rows.append((x, right, f, r, a, float(p.score),
                             strip_patch(sc.frame, edges, nadir),
                             wide_patch(sc.frame, edges, nadir), *more))
    return rows


def collect(n, neg, seed, out, workers=2, third=False):
    from ledgepose.workers import spawn_map

    total = n + neg
    chunks = [list(range(a, min(a + 250, total))) for a in range(0, total, 250)]
    rows, t0 = [], time.time()
    jobs = [(c, n, seed, third) for c in chunks]
    for k, part in enumerate(spawn_map(_collect, jobs, workers), 1):
        rows += part
        print(f"  {chunks[k - 1][-1] + 1}/{total} frames, {len(rows)} poses, "
              f"{time.time() - t0:.0f} s", flush=True)
    x, y, fr, rk, al, raw, p, w, *more = zip(*rows, strict=True)
    extra = {"wider": np.stack(more[0]).astype(np.float32)} if more else {}
    np.savez_compressed(out, features=np.stack(x), label=np.array(y), frame=np.array(fr),
                        rank=np.array(rk), alt=np.array(al), raw=np.array(raw),
                        positive=np.arange(total) < n, patch=np.stack(p).astype(np.float32),
                        wide=np.stack(w).astype(np.float32), **extra)


class Net2(nn.Module):
    """PoseVerifierNet's layout with ``cin`` patch channels."""

    def __init__(self, nf, cin, channels=(16, 32, 64), hidden=64, dropout=0.1):
        super().__init__()
        c1, c2, c3 = channels
        self.conv = nn.Sequential(
            nn.Conv2d(cin, c1, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(c1, c2, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(c2, c3, 3, padding=1), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(c3 + nf, hidden), nn.ReLU(), nn.Dropout(dropout),
                                  nn.Linear(hidden, 1))

    def forward(self, p, f):
        return self.head(torch.cat([self.conv(p).mean(dim=(2, 3)), f], 1))[:, 0]


def _patches(d, which):
    from ledgepose.verifier import standardize_patches

    ps = [standardize_patches(d[k]) for k in which]
    return torch.from_numpy(np.concatenate(ps, 1))


def _fit_member(x, pt, y, epochs, seed, lr=2e-3, wd=1e-3, batch=256):
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    net = Net2(x.shape[1], pt.shape[1])
    opt = torch.optim.AdamW(net.parameters(), lr, weight_decay=wd)
    per = (len(y) + batch - 1) // batch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=epochs * per)
    for _ in range(epochs):
        net.train()
        perm = torch.randperm(len(y), generator=g)
        for b in range(0, len(y), batch):
            i = perm[b:b + batch]
            p = pt[i]
            flip = torch.rand(len(i), generator=g) < 0.5
            p = torch.where(flip[:, None, None, None], p.flip(3), p)
            loss = nn.functional.binary_cross_entropy_with_logits(net(p, x[i]), y[i])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
    net.eval()
    return net


def _job(which, tr_path, va_path, epochs, seed):
    torch.set_num_threads(1)
    tr, va = dict(np.load(tr_path)), dict(np.load(va_path))
    mean, std = tr["features"].mean(0), tr["features"].std(0) + 1e-9
    xt = torch.tensor((tr["features"] - mean) / std, dtype=torch.float32)
    xv = torch.tensor((va["features"] - mean) / std, dtype=torch.float32)
    net = _fit_member(xt, _patches(tr, which), torch.tensor(tr["label"].astype(np.float32)),
                      epochs, seed)
    with torch.no_grad():
        return torch.sigmoid(net(_patches(va, which), xv)).numpy()


def fit(tr_path, va_path, members=2, epochs=30, variants=None):
    from ledgepose.train.pose_verifier import choose_threshold, rates_at
    from ledgepose.verifier import default_verifier
    from ledgepose.workers import spawn_map

    va = dict(np.load(va_path))
    variants = variants or {"shipped patch": ("patch",), "shipped + wide": ("patch", "wide"),
                            "wide alone": ("wide",)}
    jobs = [(w, tr_path, va_path, epochs, s) for w in variants.values() for s in range(members)]
    t0 = time.time()
    probs = list(spawn_map(_job, jobs, 2))
    print(f"fitted {len(jobs)} networks in {time.time() - t0:.0f} s")
    v = default_verifier()
    shipped_p = va["patch"] if len(v.contexts) == 1 else np.stack([va["patch"], va["wide"]], 1)
    res = {"shipped verifier file": v(va["features"], shipped_p)}
    for k, name in enumerate(variants):
        res[name] = np.mean(probs[k * members:(k + 1) * members], 0)
    for name, s in res.items():
        line = []
        for mf in (0.02, 0.05, 0.10):
            t = choose_threshold(s, va, mf)
            ok, fp = rates_at(s, va, t)
            line.append(f"<= {mf:.0%}: {ok:.3f} ({fp:.3f})")
        print(f"{name:24s}", " | ".join(line))


if __name__ == "__main__":
    if sys.argv[1] in ("collect", "collect3"):
        collect(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5],
                int(sys.argv[6]) if len(sys.argv) > 6 else 2, third=sys.argv[1] == "collect3")
    elif sys.argv[1] == "fit3":   # the second round: does a third, wider context add more?
        fit(sys.argv[2], sys.argv[3], *(int(a) for a in sys.argv[4:6]),
            variants={"strip + wide": ("patch", "wide"),
                      "strip + wide + wider": ("patch", "wide", "wider"),
                      "strip + wider": ("patch", "wider")})
    else:
        fit(sys.argv[2], sys.argv[3], *(int(a) for a in sys.argv[4:6]))
