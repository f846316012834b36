"""The cross-section network fitted on a share of the shipped model's training profiles
(the `ledgepose train cross-section --cache` file of that run), and optionally wider, with
the rank weight chosen and the validation reported as the trainer does.

usage: python xs_data.py CACHE.npz SHARE [WIDTH]   (the shipped model: SHARE 1, WIDTH 48)
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from ledgepose.geometry.cross_section import CrossSectionModel

from ledgepose.train.cross_section import choose_rank_weight, fit

SETS = ("train_true", "train_detector", "val_true", "val_detector")


def main() -> None:
    torch.set_num_threads(1)
    share = float(sys.argv[2])
    width = int(sys.argv[3]) if len(sys.argv) > 3 else 48
    z = np.load(sys.argv[1])
    data = {s: {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith(s + "/")}
            for s in SETS}
    rng = np.random.default_rng(0)
    train = []
    for s in SETS[:2]:
        n = len(data[s]["count"])
        keep = np.sort(rng.permutation(n)[:int(share * n)])
        train.append({k: data[s][k][keep] for k in ("profile", "y")})
    net = fit({k: np.concatenate([d[k] for d in train]) for k in ("profile", "y")},
              epochs=20, width=width, progress=False)
    weight, report = choose_rank_weight(CrossSectionModel(net, 0.0, 8),
                                        {"true": data["val_true"],
                                         "detector": data["val_detector"]})
    print(f"share {share}, width {width}, {sum(len(d['y']) for d in train)} profiles, "
          f"rank weight {weight:g}")
    for k, r in report.items():
        print(f"{k}: {r['scenes']} scenes, first pair right {r['first']:.3f}, re-ranked "
              f"{r['reranked']:.3f}, any of 8 {r['any']:.3f}")


if __name__ == "__main__":
    main()
