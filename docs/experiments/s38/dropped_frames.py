"""Why `ledgepose track --times`: the tracker on flights with dropped frames, fed each kept
frame's true time against the kept frames taken as evenly spaced (what `--fps` assumes).
Frames of a `ledgepose bench track --json` report are dropped at random (share P, seed 0);
right / wrong / none over the kept ledge frames, and empty frames given a ledge.

usage: python dropped_frames.py REPORT.json P [P ...]
"""

from __future__ import annotations

import json
import sys

import numpy as np

from ledgepose.bench.track import _judge
from ledgepose.bench.track import _pose as pose_of
from ledgepose.track import TrackerConfig, track_poses


def score(seqs, drop: float, true_times: bool) -> tuple[float, float, float, float]:
    rng = np.random.default_rng(0)
    c = np.zeros(5)
    for s in seqs:
        keep = np.flatnonzero(rng.random(len(s["frames"])) >= drop)
        fps = 1.0 / (s["t"][1] - s["t"][0])
        t = [s["t"][k] for k in keep] if true_times else [i / fps for i in range(len(keep))]
        states = track_poses(t, [pose_of(s["frames"][k]["pose"]) for k in keep], TrackerConfig())
        for k, st in zip(keep, states, strict=True):
            if s.get("negative"):
                c[3] += st is not None
                c[4] += 1
                continue
            v = _judge(None if st is None else st.orientation_deg,
                       None if st is None else st.width_m, s["frames"][k]["truth"])[0]
            c[("right", "wrong", "none").index(v)] += 1
    n = c[:3].sum()
    return 100 * c[0] / n, 100 * c[1] / n, 100 * c[2] / n, 100 * c[3] / max(c[4], 1)


def main() -> None:
    seqs = json.load(open(sys.argv[1]))["data"]
    print("| frames dropped | true times: right / wrong / none; empty | evenly spaced (--fps) |")
    print("|---|---|---|")
    for p in map(float, sys.argv[2:]):
        cells = ["{:.1f} / {:.1f} / {:.1f}; {:.1f} %".format(*score(seqs, p, tt))
                 for tt in (True, False)]
        print(f"| {100 * p:.0f} % | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
