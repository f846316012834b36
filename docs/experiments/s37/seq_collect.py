"""Rendered flight sequences through the shipped estimator, every pose returned, for the
ledge tracker's design: each sequence one building (one render seed) seen at 4 frames/s while
the UAV descends and yaws (`ledgepose.bench.track.flight_plan`; this script was the first
form of `ledgepose.bench.track.run_sequence`, which it now calls).

usage: python seq_collect.py SEED N_SEQ FRAMES OUT.json   (e.g. 5100000 40 40 seq.json)
"""

from __future__ import annotations

import json
import sys

from ledgepose.bench.track import PRESETS, run_sequence


def main() -> None:
    seed, n_seq, frames, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    seqs = []
    for k in range(n_seq):
        seqs.append(run_sequence(seed + k, frames, 4.0, PRESETS[k % len(PRESETS)]))
        print(f"sequence {k + 1}/{n_seq}", flush=True)
    with open(out, "w") as f:
        json.dump(seqs, f)


if __name__ == "__main__":
    main()
