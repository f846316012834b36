"""A floor on each pose's width sigma from its width in pixels, ``q * width_m / width_px``
(a pose measured on a few pixels is uncertain by a fraction of a pixel at least, whatever
its edge fit says): far, narrow frames weigh less in the fused width. Patched into the
shipped tracker (`LedgeTracker._measurement`); scored on `ledgepose bench track --json`
reports. q 0 is the shipped tracker.

usage: python px_floor.py Q1,Q2,... REPORT.json [REPORT2.json ...]
"""

from __future__ import annotations

import json
import sys

import ledgepose.track as T
from ledgepose.bench.track import score_rows

_MEAS = T.LedgeTracker._measurement
Q = {"q": 0.0}


def measurement(self, pose):
    z, c, s_c, raw = _MEAS(self, pose)
    th, s_th, w, s_w = z
    if Q["q"] > 0 and pose.width_px:
        s_w = max(s_w, Q["q"] * w / float(pose.width_px))
    return (th, s_th, w, s_w), c, s_c, raw


T.LedgeTracker._measurement = measurement


def main() -> None:
    qs = [float(v) for v in sys.argv[1].split(",")]
    sets = {p.split("/")[-1]: json.load(open(p))["data"] for p in sys.argv[2:]}
    print("| q (px) | " + " | ".join(f"{k}: right / wrong / empty" for k in sets) + " |")
    print("|---|" + "---|" * len(sets))
    for q in qs:
        Q["q"] = q
        cells = []
        for seqs in sets.values():
            r = score_rows(seqs, {"t": T.TrackerConfig()})["t"]
            cells.append(f"{100 * r['right']:.1f} / {100 * r['wrong']:.1f} / "
                         f"{100 * (r['false_on_empty'] or 0):.1f}")
        print(f"| {q:g} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
