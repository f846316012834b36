"""One sequence of a `ledgepose bench track --json` report frame by frame: the truth, the
estimator's pose (right / wrong, orientation, width, score), the tracker's reported state
(m: a pose folded in, p: predicted) and every hypothesis (evidence / width / poses).

usage: python seq_look.py REPORT.json SEED
"""

from __future__ import annotations

import json
import sys

from ledgepose.bench.track import _judge, _pose
from ledgepose.track import LedgeTracker


def main() -> None:
    rep, seed = json.load(open(sys.argv[1])), int(sys.argv[2])
    s = next(s for s in rep["data"] if s["seed"] == seed)
    tr = LedgeTracker()
    for f in s["frames"]:
        p = _pose(f["pose"])
        st = tr.update(f["t"], p)
        verdict = _judge(p.orientation_deg, p.width_m, f["truth"])[0] if p else "-"
        pose = "" if p is None else f"{p.orientation_deg:.1f} {p.width_m:.3f} s{p.score:.2f}"
        state = "-" if st is None else \
            f"{st.orientation_deg:.1f} {st.width_m:.3f} {'m' if st.measured else 'p'}"
        hyps = " ".join(f"{t.evidence:.1f}/{t.w:.3f}/{t.hits}" for t in tr.tracks)
        print(f"{f['t']:.2f} truth {f['truth']['orientation_deg']:.1f} "
              f"{f['truth']['width_m']:.3f} | pose {verdict} {pose} | track {state} | {hyps}")


if __name__ == "__main__":
    main()
