"""Does the patch verifier gain from more training frames? (an experiment)

The shipped verifier's networks were fitted on the poses of 18,000 frames (6,000 with a
ledge, 12,000 without; `wide.py collect 6000 12000 1100000`-style collections). Here the
same recipe (the package's `fit_patch_verifier`, strip + wide patch, MEMBERS networks,
EPOCHS passes) is fitted on half of one such collection (every second frame), on all of
it, and on two collections, and scored on the same validation poses (thresholds for <= 2 /
5 / 10 % false poses chosen on them, as `wide.py fit` does).

usage: python scale.py TRAIN1.npz TRAIN2.npz VAL.npz [MEMBERS] [EPOCHS]
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch


def _load(paths, half=False):
    """The poses of the collections ``paths`` (their frame numbers made distinct), each with
    a 2-channel patch (strip, wide); ``half`` keeps every second frame's poses."""
    out = {}
    base = 0
    for p in paths:
        d = dict(np.load(p))
        keep = (d["frame"] % 2 == 0) if half else np.ones(len(d["frame"]), bool)
        part = {"features": d["features"][keep], "label": d["label"][keep],
                "frame": d["frame"][keep] + base,
                "patch": np.stack([d["patch"][keep], d["wide"][keep]], 1)}
        base += len(d["positive"])
        for k, v in part.items():
            out.setdefault(k, []).append(v)
    return {k: np.concatenate(v) for k, v in out.items()}


def _job(paths, half, va_path, epochs, seed):
    from ledgepose.train.pose_verifier import fit_patch_verifier
    from ledgepose.verifier import STRIP_CONTEXT, WIDE_CONTEXT

    torch.set_num_threads(1)
    tr = _load(paths, half)
    va = dict(np.load(va_path))
    t0 = time.time()
    v = fit_patch_verifier(tr, members=1, epochs=epochs, seed=seed, progress=False,
                           contexts=[STRIP_CONTEXT, WIDE_CONTEXT])
    return len(tr["label"]), time.time() - t0, v(va["features"],
                                                 np.stack([va["patch"], va["wide"]], 1))


def main(tr1, tr2, va_path, members=2, epochs=30):
    from ledgepose.train.pose_verifier import choose_threshold, rates_at
    from ledgepose.verifier import default_verifier
    from ledgepose.workers import spawn_map

    variants = {"half (9,000 frames)": ([tr1], True), "one (18,000)": ([tr1], False),
                "two (36,000)": ([tr1, tr2], False)}
    jobs = [(p, h, va_path, epochs, s) for p, h in variants.values() for s in range(members)]
    t0 = time.time()
    got = list(spawn_map(_job, jobs, 2))
    print(f"fitted {len(jobs)} networks in {time.time() - t0:.0f} s")
    va = dict(np.load(va_path))
    res = {"shipped verifier file": (None, None, default_verifier()(
        va["features"], np.stack([va["patch"], va["wide"]], 1)))}
    for k, name in enumerate(variants):
        g = got[k * members:(k + 1) * members]
        res[name] = (g[0][0], sum(x[1] for x in g), np.mean([x[2] for x in g], 0))
    for name, (n, sec, s) in res.items():
        line = []
        for mf in (0.02, 0.05, 0.10):
            t = choose_threshold(s, va, mf)
            ok, fp = rates_at(s, va, t)
            line.append(f"<= {mf:.0%}: {ok:.3f} ({fp:.3f})")
        extra = "" if n is None else f" [{n} poses, {sec:.0f} s]"
        print(f"{name:24s}", " | ".join(line), extra)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], *(int(a) for a in sys.argv[4:6]))
