"""Where the pipeline loses ledge frames: the detector's box (IoU with the true box) against
the geometry stage on the true box (the pipeline's geometry settings, the detector's angle
as prior), with every pose returned.

usage: python breakdown.py SEED N   (the pipeline bench's frames: render_scene(SEED + i))
"""

import json
import sys

import cv2
import numpy as np
import torch
from ledgepose.geometry import estimate

import ledgepose as lp
from ledgepose.bench.pipeline import _PRESETS_382
from ledgepose.pipeline import PipelineConfig
from ledgepose.synth.thermal import render_scene


def iou(a, b):
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - ix * iy
    return ix * iy / u if u > 0 else 0.0


def errors(p, t):
    """(orientation error deg, signed relative width error) or (None, None)."""
    if p is None:
        return None, None
    d = abs((p.orientation_deg - t.orientation_deg + 90) % 180 - 90)
    return d, (p.width_m - t.width_m) / t.width_m


def right(e):
    return e[0] is not None and e[0] < 2 and abs(e[1]) < 0.1


def main(seed, n):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    est = lp.LedgePoseEstimator.from_pretrained(threads=1,
                                                config=PipelineConfig(min_score=0.0))
    rows = []
    for i in range(n):
        sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
        t = sc.ledge
        pose, dbg = est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m,
                        return_debug=True)
        dets = dbg.detections
        gcfg = est._geometry_config(sc.camera, sc.altitude_m)
        g = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                     config=gcfg, prior_deg=dets[0].angle_deg if dets else None)
        ep, eg = errors(pose, t), errors(g, t)
        rows.append({"i": i, "top_iou": iou(dets[0].box, t.box) if dets else 0.0,
                     "best_iou": max([iou(d.box, t.box) for d in dets], default=0.0),
                     "ok": right(ep), "score": None if pose is None else pose.score,
                     "gtrue_ok": right(eg), "ep": ep, "eg": eg,
                     "axis_deg": min(t.orientation_deg % 90, 90 - t.orientation_deg % 90)})
    json.dump(rows, open(f"breakdown_{seed}.json", "w"))
    ok = sum(r["ok"] for r in rows)
    print(f"{n} ledge frames: a right pose {ok} (every pose returned)")
    groups = [("top box IoU >= 0.5", lambda r: r["top_iou"] >= .5),
              ("top box < 0.5, another >= 0.5",
               lambda r: r["top_iou"] < .5 and r["best_iou"] >= .5),
              ("no box IoU >= 0.5", lambda r: r["best_iou"] < .5)]
    for name, f in groups:
        s = [r for r in rows if f(r)]
        print(f"{name}: {len(s)} frames; pipeline right {sum(r['ok'] for r in s)}; geometry "
              f"on the true box right {sum(r['gtrue_ok'] for r in s)}")
    fails = [r for r in rows if r["top_iou"] >= .5 and not r["ok"] and r["ep"][0] is not None]
    o = np.array([r["ep"][0] for r in fails])
    w = np.abs(np.array([r["ep"][1] for r in fails]))
    print(f"good-box failures with a pose {len(fails)}: width 10-25 % off "
          f"{int(((o < 2) & (w >= .1) & (w < .25)).sum())}, width >= 25 % off "
          f"{int(((o < 2) & (w >= .25)).sum())}, orientation >= 2 deg {int((o >= 2).sum())}")
    ax = np.array([r["axis_deg"] for r in rows])
    g = np.array([r["gtrue_ok"] for r in rows])
    for lo, hi in [(0, 5), (5, 15), (15, 30), (30, 46)]:
        m = (ax >= lo) & (ax < hi)
        print(f"{lo}-{hi} deg from an image axis: {m.sum()} frames, geometry on the true box "
              f"right in {g[m].mean():.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
