"""One patch network of the pose verifier fitted on the training poses of a `--cache` file,
with the shipped layout or a wider one, scored on the cache's validation poses (each
network combined with the perceptrons of the verifier file COMPANION, as a shipped
verifier combines its networks with its own); to ask whether the verifier's network, not
its data, limits it.

usage: python arch.py CACHE.npz COMPANION.pt C1,C2,C3 HIDDEN EPOCHS SEED OUT.npz
(the shipped layout: 16,32,64 64; one thread, THREADS=N for more)
"""

from __future__ import annotations

import functools
import os
import sys
import time

import ledgepose.models.pose_verifier as pvm
import numpy as np
import torch

from ledgepose.train.pose_verifier import _fit_patch_member, choose_threshold, rates_at
from ledgepose.verifier import PatchPoseVerifier, load_verifier


def main() -> None:
    cache, comp_file, chans, hidden, epochs, seed, out = sys.argv[1:8]
    chans = tuple(int(c) for c in chans.split(","))
    torch.set_num_threads(int(os.environ.get("THREADS", 1)))
    with np.load(cache) as z:
        tr = {k[3:]: z[k][:int(os.environ.get("LIMIT", 10**9))]  # LIMIT: a quick check
              for k in ("tr_features", "tr_patch", "tr_label")}
        va = {k[3:]: z[k] for k in z.files if k.startswith("va_")}
    comp = load_verifier(comp_file)
    # the package's member fit, with this layout in place of the shipped one
    pvm.PoseVerifierNet = functools.partial(pvm.PoseVerifierNet, channels=chans,
                                            hidden=int(hidden))
    x = tr["features"].astype(np.float64)
    t0 = time.time()
    cfg, sd = _fit_patch_member(x, tr["patch"], tr["label"], comp.mean, comp.std,
                                int(epochs), 2e-3, 1e-3, 256, int(seed), True)
    net = pvm.PoseVerifierNet(cfg["n_features"], in_channels=cfg["in_channels"])
    net.load_state_dict(sd)
    ver = PatchPoseVerifier([net], comp.mean, comp.std, companion=comp.companion,
                            runtime="torch", contexts=comp.contexts)
    score = ver(va["features"], va["patch"])
    rates = [rates_at(score, va, choose_threshold(score, va, fp))[0]
             for fp in (0.02, 0.05, 0.10, 0.20)]
    print(f"channels {chans}, hidden {hidden}, {epochs} epochs, seed {seed}: "
          f"{sum(p.numel() for p in net.parameters())} parameters, "
          f"{time.time() - t0:.0f} s; success at <= 2 / 5 / 10 / 20 % false poses "
          + " / ".join(f"{100 * r:.1f}" for r in rates) + " %", flush=True)
    np.savez(out, score=score)


if __name__ == "__main__":
    main()
