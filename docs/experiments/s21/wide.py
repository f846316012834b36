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

WIDER = (12.0, 48.0)   # a third, wider context (the second round: `collect3`, `fit3`)


def collect(n, neg, seed, out, workers=2, third=False):
    """The best pair's poses of n + neg frames with the strip patch, the wide patch and with
    ``third`` the wider one (the package's collect, its channels split into named arrays)."""
    from ledgepose.train.pose_verifier import collect as collect_poses
    from ledgepose.verifier import STRIP_CONTEXT, WIDE_CONTEXT

    ctx = [STRIP_CONTEXT, WIDE_CONTEXT] + ([WIDER] if third else [])
    d = collect_poses(n, neg, seed, workers=workers, patches=True, contexts=ctx)
    p = d.pop("patch")
    extra = {"wider": p[:, 2]} if third else {}
    np.savez_compressed(out, **d, patch=p[:, 0], wide=p[:, 1], **extra)


def _job(which, tr_path, va_path, epochs, seed):
    """One network (the package's recipe, ``fit_patch_verifier``) on the patches ``which``
    (one channel each): its probabilities on the validation poses."""
    from ledgepose.train.pose_verifier import fit_patch_verifier

    torch.set_num_threads(1)
    tr, va = dict(np.load(tr_path)), dict(np.load(va_path))
    ctx = [(float(i), 0.0) for i in range(len(which))]   # labels only: one per channel
    stack = (lambda d: np.stack([d[k] for k in which], 1)) if len(which) > 1 \
        else (lambda d: d[which[0]])
    v = fit_patch_verifier(dict(tr, patch=stack(tr)), members=1, epochs=epochs, seed=seed,
                           progress=False, contexts=ctx)
    return v(va["features"], stack(va))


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
