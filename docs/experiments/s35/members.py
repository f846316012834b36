"""The validation table of `val_table.py` for the first k networks of one patch-verifier
file (k = 1 .. its members; each with the file's perceptrons), on the validation poses of
a `--cache` file: what each network added to the ensemble costs and buys.

usage: python members.py CACHE.npz VERIFIER.pt
"""

from __future__ import annotations

import sys

import numpy as np

from ledgepose.train.pose_verifier import choose_threshold, rates_at
from ledgepose.verifier import PatchPoseVerifier, load_verifier


def main() -> None:
    with np.load(sys.argv[1]) as z:
        va = {k[3:]: z[k] for k in z.files if k.startswith("va_")}
    ver = load_verifier(sys.argv[2])
    print("| networks | success at <= 2 / 5 / 10 / 20 % false poses |")
    print("|---|---|")
    for k in range(1, ver.members + 1):
        sub = PatchPoseVerifier(ver.nets[:k], ver.mean, ver.std, companion=ver.companion,
                                runtime="torch", contexts=ver.contexts)
        score = sub(va["features"], va["patch"])
        cells = [f"{100 * rates_at(score, va, choose_threshold(score, va, fp))[0]:.1f}"
                 for fp in (0.02, 0.05, 0.10, 0.20)]
        print(f"| first {k} | {' / '.join(cells)} % |", flush=True)


if __name__ == "__main__":
    main()
