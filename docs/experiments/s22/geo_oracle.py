"""Where the geometry stage loses the geometry bench's scenes (true box, camera, altitude, no
prior, as `ledgepose bench geometry`): each failure is put in one of
  A  no image-scored candidate pair near the truth (orientation < 2 deg, width px < 10 %):
     the segments / merge / range / first cuts never offered it;
  B  such a candidate exists but the ranking chose another (its rank among candidates);
  C  the chosen candidate is near the truth but the final pose is not (refinement, learned
     edge offset, wall split, box-guided move).

usage: python geo_oracle.py N [SEED] [OUT.json]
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


def main(n, seed=0, out="geo_oracle.json"):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    rows = []
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        t = sc.ledge
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        r = {"i": i, "width_px": t.width_px, "orient": t.orientation_deg,
             "axis_deg": float(min(t.orientation_deg % 90, 90 - t.orientation_deg % 90)),
             "preset": sc.camera.name if hasattr(sc.camera, "name") else None}
        if pose is None:
            r.update(ok=False, kind="none")
            rows.append(r)
            continue
        eo = float(adiff(pose.orientation_deg, t.orientation_deg))
        ew = (pose.width_m - t.width_m) / t.width_m
        r.update(ok=bool(eo < 2 and abs(ew) < 0.1), eo=eo, ew=float(ew))
        pair = dbg["pair"]
        c = pair.candidates
        near = np.zeros(0, bool)
        if c:
            near = (adiff(c["orientation_deg"], t.orientation_deg) < 2) & \
                (np.abs(c["width_px"] - t.width_px) / t.width_px < 0.1) & np.isfinite(c["score"])
            order = np.argsort(-c["score"], kind="stable")
            rank = [int(np.nonzero(order == j)[0][0]) for j in np.nonzero(near)[0]]
            r["near_rank"] = min(rank) if rank else None
            r["n_cand"] = int(len(c["score"]))
            ch = c["chosen"]
            r["chosen_near"] = bool(near[ch])
            r["chosen_w_err"] = float((c["width_px"][ch] - t.width_px) / t.width_px)
        r["pair_width_err"] = float((pair.width_px - t.width_px) / t.width_px)
        r["split"] = float(np.ravel(pair.terms.get("wall_split", 0))[0]) if pair.terms else 0.0
        r["guided"] = float(np.ravel(pair.terms.get("box_guided", 0))[0]) if pair.terms else 0.0
        if not r["ok"]:
            r["kind"] = "C" if r.get("chosen_near") else ("B" if near.any() else "A")
        rows.append(r)
        if (i + 1) % 50 == 0:
            print(f"{i + 1} scenes, right {sum(x['ok'] for x in rows)}", flush=True)
    json.dump(rows, open(out, "w"))
    ok = sum(r["ok"] for r in rows)
    print(f"{n} scenes: right {ok} ({100 * ok / n:.1f} %)")
    fails = [r for r in rows if not r["ok"]]
    for k in ("A", "B", "C", "none"):
        s = [r for r in fails if r.get("kind") == k]
        extra = ""
        if k == "B":
            extra = f"; ranks of the near candidate {sorted(r['near_rank'] for r in s)}"
        if k == "C":
            extra = (f"; wall split {sum(r['split'] > 0 for r in s)}, box-guided "
                     f"{sum(r['guided'] > 0 for r in s)}; width err "
                     f"{sorted(round(r['ew'], 2) for r in s)}")
        print(f"{k}: {len(s)}{extra}")
    ax = np.array([r["axis_deg"] for r in rows])
    okv = np.array([r["ok"] for r in rows])
    for lo, hi in [(0, 5), (5, 15), (15, 30), (30, 46)]:
        m = (ax >= lo) & (ax < hi)
        kinds = {k: sum(1 for r, mm in zip(rows, m, strict=True)
                        if mm and not r["ok"] and r.get("kind") == k) for k in "ABC"}
        print(f"{lo}-{hi} deg from an axis: {m.sum()} scenes, right {okv[m].mean():.2f}, "
              f"failures {kinds}")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 0,
         sys.argv[3] if len(sys.argv) > 3 else "geo_oracle.json")
