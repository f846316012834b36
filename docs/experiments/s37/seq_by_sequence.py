"""Per sequence of a `ledgepose bench track --json` report: right / wrong / none frames of
the estimator alone (its threshold) and of the tracker (defaults); then the totals over the
sequences where the estimator alone is right in at least half the frames, and the others.

usage: python seq_by_sequence.py REPORT.json
"""

from __future__ import annotations

import json
import sys

from ledgepose.bench.track import _judge, _pose
from ledgepose.track import track_poses


def main() -> None:
    rep = json.load(open(sys.argv[1]))
    groups = {"alone right in >= half": [0, 0, 0, 0, 0], "the others": [0, 0, 0, 0, 0]}
    for s in rep["data"]:
        poses = [_pose(f["pose"]) for f in s["frames"]]
        states = track_poses(s["t"], poses)
        a = [_judge(p.orientation_deg, p.width_m, f["truth"])[0]
             if p is not None and p.score >= s["threshold"] else "none"
             for p, f in zip(poses, s["frames"], strict=True)]
        b = [_judge(x.orientation_deg, x.width_m, f["truth"])[0] if x else "none"
             for x, f in zip(states, s["frames"], strict=True)]
        ca = {k: a.count(k) for k in ("right", "wrong", "none")}
        cb = {k: b.count(k) for k in ("right", "wrong", "none")}
        print(s["seed"], s["preset"], f"width {s['width_m']:.2f} m", "alone", ca, "tracker", cb)
        g = groups["alone right in >= half" if 2 * ca["right"] >= len(a) else "the others"]
        for i, v in enumerate((1, ca["right"], cb["right"], ca["wrong"], cb["wrong"])):
            g[i] += v
    for name, (n, ra, rb, wa, wb) in groups.items():
        print(f"{name}: {n} sequences; right {ra} -> {rb}, wrong {wa} -> {wb}")


if __name__ == "__main__":
    main()
