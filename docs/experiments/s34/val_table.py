"""The pose verifier's validation table (success against false poses, the pipeline's pick
of each frame, as `ledgepose train pose-verifier` prints it) for several verifier files on
the validation poses of one `--cache` file, so that the shipped verifier and a refit are
compared on the same poses.

usage: python val_table.py CACHE.npz NAME=VERIFIER_FILE ... (NAME=shipped: the shipped one)
"""

from __future__ import annotations

import sys

import numpy as np

from ledgepose.train.pose_verifier import choose_threshold, rates_at
from ledgepose.verifier import default_verifier, load_verifier


def main() -> None:
    with np.load(sys.argv[1]) as z:
        va = {k[3:]: z[k] for k in z.files if k.startswith("va_")}
    print(f"{int(va['positive'].sum())} + {int((~va['positive']).sum())} validation frames, "
          f"{len(va['label'])} poses ({int(va['label'].sum())} right)")
    print("| verifier | success at <= 2 / 5 / 10 / 20 % false poses | threshold at 2 % |")
    print("|---|---|---|")
    for arg in sys.argv[2:]:
        name, _, path = arg.partition("=")
        ver = default_verifier() if path == "shipped" else load_verifier(path)
        score = ver(va["features"], va["patch"])
        cells, t2 = [], None
        for fp in (0.02, 0.05, 0.10, 0.20):
            t = choose_threshold(score, va, fp)
            t2 = t if t2 is None else t2
            cells.append(f"{100 * rates_at(score, va, t)[0]:.1f}")
        print(f"| {name} | {' / '.join(cells)} % | {t2:.4f} |")


if __name__ == "__main__":
    main()
