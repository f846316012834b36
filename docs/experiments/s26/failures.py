"""The geometry stage's failures on the geometry bench's kind of scene (true box), by kind
and by the true width in pixels, and whether a right pair was among the search's best 8.

usage: python failures.py SEED N   (the tuning seed is 1; the bench runs seed 0)
"""

from __future__ import annotations

import sys
from collections import Counter

import cv2
import torch
from ledgepose.geometry import GeometryConfig, estimate

from ledgepose.synth.thermal import render_scene, scene_seed

BINS = (0, 4, 6, 8, 12, 20, 40, 10**6)


def errors(pose, truth) -> tuple[float, float]:
    d = abs((pose.orientation_deg - truth.orientation_deg + 90.0) % 180.0 - 90.0)
    return d, abs(pose.width_m - truth.width_m) / truth.width_m


def kind(pose, truth) -> str:
    if pose is None:
        return "none"
    d, w = errors(pose, truth)
    if d >= 2.0:
        return "orientation"
    return "ok" if w < 0.10 else ("near miss" if w < 0.25 else "other pair")


def main() -> None:
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    cfg = GeometryConfig(alternatives=8)
    rows = []
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        t = sc.ledge
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             config=cfg, return_debug=True)
        k = kind(pose, t)
        alt = pose is not None and any(kind(a["pose"], t) == "ok" for a in dbg["alternatives"])
        rows.append((i, k, alt, t.width_px, sc.family))
    print("kinds:", dict(Counter(r[1] for r in rows)))
    print("a right pair among the best 8, by kind:",
          dict(Counter(r[1] for r in rows if r[2] and r[1] != "ok")))
    print("| true width px | scenes | success | failures |")
    print("|---|---|---|---|")
    for a, b in zip(BINS, BINS[1:], strict=False):
        s = [r for r in rows if a <= r[3] < b]
        c = Counter(r[1] for r in s if r[1] != "ok")
        ok = sum(r[1] == "ok" for r in s)
        print(f"| {a}-{b if b < 10**6 else ''} | {len(s)} | {100 * ok / max(len(s), 1):.0f} % "
              f"| {dict(c)} |")


if __name__ == "__main__":
    main()
