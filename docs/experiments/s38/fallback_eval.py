"""The tracker's output where it has a confirmed track, else the estimator's own pose at its
threshold ("tracker, else estimator"): does passing the frame's pose through where the
tracker is silent recover the Lepton without losing the Optris gains? Scored on
`ledgepose bench track --json` reports, beside the estimator alone and the shipped tracker.

usage: python fallback_eval.py REPORT.json [REPORT2.json ...]
"""

from __future__ import annotations

import json
import sys

from ledgepose.bench.track import _judge
from ledgepose.bench.track import _pose as pose_of
from ledgepose.track import TrackerConfig, track_poses


def rows(seqs, fallback_min=None):
    out = {"alone": [0, 0, 0, 0, 0], "tracker": [0, 0, 0, 0, 0], "fallback": [0, 0, 0, 0, 0]}
    for s in seqs:
        poses = [pose_of(f["pose"]) for f in s["frames"]]
        thr = s["threshold"] if fallback_min is None else fallback_min
        alone = [p if p is not None and p.score >= s["threshold"] else None for p in poses]
        states = track_poses(s["t"], poses, TrackerConfig())
        trk = [None if st is None else st for st in states]
        fb = [st if st is not None else (p if p is not None and p.score >= thr else None)
              for st, p in zip(trk, poses, strict=True)]
        for name, outs in (("alone", alone), ("tracker", trk), ("fallback", fb)):
            c = out[name]
            for o, f in zip(outs, s["frames"], strict=True):
                if s.get("negative"):
                    c[3] += o is not None
                    c[4] += 1
                    continue
                v = _judge(None if o is None else o.orientation_deg,
                           None if o is None else o.width_m, f["truth"])[0]
                c[("right", "wrong", "none").index(v)] += 1
    return out


def main():
    print("| report | row | right | wrong | none | empty frames with a ledge |")
    print("|---|---|---|---|---|---|")
    for path in sys.argv[1:]:
        seqs = json.load(open(path))["data"]
        for name, c in rows(seqs).items():
            n = max(sum(c[:3]), 1)
            print(f"| {path.split('/')[-1]} | {name} | {100 * c[0] / n:.1f} % | "
                  f"{100 * c[1] / n:.1f} % | {100 * c[2] / n:.1f} % | "
                  f"{100 * c[3] / max(c[4], 1):.1f} % |", flush=True)


if __name__ == "__main__":
    main()
