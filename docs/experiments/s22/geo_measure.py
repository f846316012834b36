"""On the geometry bench's scenes: is the chosen pair the right pair (each chosen edge,
before refinement, within 1.5 px of a different truth edge at the truth edge's middle and
within 2 deg), and when it is, how far off is the final width (refined, learned offset)?
Signed width errors by the truth's pixel width and blur.

usage: python geo_measure.py N [SEED] [OUT.json]
"""

import json
import sys

import cv2
import numpy as np
import torch
from ledgepose.geometry import estimate

from ledgepose.synth.thermal import render_scene, scene_seed


def adiff(a, b):
    return np.abs((np.asarray(a) - b + 90.0) % 180.0 - 90.0)


def offset(line, edge):
    """Perpendicular offset (px) of ``line`` from ``edge``'s line at the middle of
    ``line``... measured at the truth edge's middle, and the angle between them."""
    x1, y1, x2, y2 = line
    t = np.array([x2 - x1, y2 - y1]) / np.hypot(x2 - x1, y2 - y1)
    nrm = np.array([-t[1], t[0]])
    m = np.array([(edge[0] + edge[2]) / 2, (edge[1] + edge[3]) / 2])
    d = float(np.dot(m - np.array([x1, y1]), nrm))
    a = np.degrees(np.arctan2(y2 - y1, x2 - x1)) % 180
    b = np.degrees(np.arctan2(edge[3] - edge[1], edge[2] - edge[0])) % 180
    return abs(d), float(adiff(a, b))


def main(n, seed=0, out="geo_measure.json"):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    rows = []
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        t = sc.ledge
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        if pose is None:
            continue
        o = dbg["crop_origin"]
        chosen = np.asarray(dbg["pair"].edges) + np.r_[o, o]
        refined = np.asarray(dbg["edges_crop"]) + np.r_[o, o]
        best = []
        for perm in ((0, 1), (1, 0)):
            best.append(max(offset(chosen[k], t.edges[perm[k]])[0] for k in range(2)))
        ok_pair = min(best) < 1.5 and all(offset(chosen[k], t.edges[0])[1] < 2 for k in range(2))
        eo = float(adiff(pose.orientation_deg, t.orientation_deg))
        ew = (pose.width_m - t.width_m) / t.width_m
        # refined (before the learned offset) width in px, against the truth's
        rw = np.mean([offset(refined[1], refined[0][:2].tolist() + refined[0][2:].tolist())[0]])
        rows.append({"i": i, "w": t.width_px, "blur": sc.params["sensor"]["blur_sigma_px"],
                     "pair_ok": bool(ok_pair), "eo": eo, "ew": float(ew),
                     "ew_refined_px": float(rw - t.width_px),
                     "ok": bool(eo < 2 and abs(ew) < 0.1), "family": sc.family,
                     "ledge_kind": sc.params.get("ledge_kind")})
    json.dump(rows, open(out, "w"))
    r = rows
    print(f"{len(r)} poses: right {sum(x['ok'] for x in r)}; right pair "
          f"{sum(x['pair_ok'] for x in r)}"
          f", of which right {sum(x['ok'] for x in r if x['pair_ok'])}; wrong pair but right "
          f"{sum(x['ok'] for x in r if not x['pair_ok'])}")
    w = np.array([x["w"] for x in r])
    pk = np.array([x["pair_ok"] for x in r])
    ew = np.array([x["ew"] for x in r])
    ok = np.array([x["ok"] for x in r])
    for lo, hi in [(0, 5), (5, 8), (8, 12), (12, 20), (20, 40), (40, 1e9)]:
        m = (w >= lo) & (w < hi)
        mp = m & pk
        print(f"width {lo}-{hi} px: {m.sum()} scenes, right pair {mp.sum()}, right {ok[m].sum()}; "
              f"right pair: right {ok[mp].sum()}, signed width err p10/50/90 "
              f"{np.percentile(ew[mp], [10, 50, 90]).round(3) if mp.any() else '-'}")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 0,
         sys.argv[3] if len(sys.argv) > 3 else "geo_measure.json")
