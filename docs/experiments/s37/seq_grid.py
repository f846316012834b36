"""A grid of the ledge tracker's settings on collected flight sequences (`seq_collect.py`):
right / wrong shares of the frames for each setting, sorted by the wrong share.

usage: python seq_grid.py SEQ.json
"""

from __future__ import annotations

import itertools
import json
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from seq_eval import evaluate  # noqa: E402

from ledgepose.track import TrackerConfig  # noqa: E402


def main() -> None:
    seqs = json.load(open(sys.argv[1]))
    print("estimator alone", evaluate(seqs, None))
    res = []
    for ms, me, to, tau in itertools.product((0.35, 0.5), (-1.0, 0.0, 1.0, 2.0),
                                             (1.0, 1.5, 2.5), (1.5, 3.0, 6.0)):
        cfg = replace(TrackerConfig(), min_score=ms, min_evidence=me, timeout_s=to,
                      evidence_tau_s=tau)
        r = evaluate(seqs, cfg)
        res.append((r["right"], r["wrong"], ms, me, to, tau))
    for right, wrong, ms, me, to, tau in sorted(res, key=lambda r: r[1]):
        print(f"right {right:.3f} wrong {wrong:.3f}  min_score {ms:.2f} min_evidence {me:.1f} "
              f"timeout {to:.1f} tau {tau:.1f}")


if __name__ == "__main__":
    main()
