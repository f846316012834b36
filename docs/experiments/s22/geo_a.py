"""The geometry bench's failures of kind A (geo_oracle.py: no image-scored candidate near the
truth): are the truth edges among the merged lines at all (undistorted pixels, angle < 2 deg,
offset < 2 px at the edge's middle), and does a wider candidate cut (max_candidates 48 ->
1000) offer a near candidate?

usage: python geo_a.py GEO_ORACLE.json [SEED]
"""

import json
import sys
from dataclasses import replace

import cv2
import numpy as np
from ledgepose.geometry import GeometryConfig, estimate

from ledgepose.synth.thermal import render_scene, scene_seed


def adiff(a, b):
    return np.abs((np.asarray(a) - b + 90.0) % 180.0 - 90.0)


def near_lines(lines, edge):
    """Lines within 2 deg and 2 px (perpendicular, at the edge's midpoint) of ``edge``."""
    x1, y1, x2, y2 = edge
    th = np.degrees(np.arctan2(y2 - y1, x2 - x1)) % 180
    t = np.array([x2 - x1, y2 - y1]) / np.hypot(x2 - x1, y2 - y1)
    nrm = np.array([-t[1], t[0]])
    m = np.array([(x1 + x2) / 2, (y1 + y2) / 2])
    out = []
    for ln in lines:
        a = np.degrees(np.arctan2(ln[3] - ln[1], ln[2] - ln[0])) % 180
        if adiff(a, th) >= 2:
            continue
        off = abs(np.dot(np.array([(ln[0] + ln[2]) / 2, (ln[1] + ln[3]) / 2]) - m, nrm))
        if off < 2:
            out.append(float(np.hypot(ln[2] - ln[0], ln[3] - ln[1])))
    return out


def main(path, seed=0):
    rows = [r for r in json.load(open(path)) if r.get("kind") == "A"]
    wide = GeometryConfig()
    wide = replace(wide, search=replace(wide.search, max_candidates=1000))
    for r in rows:
        sc = render_scene(scene_seed(seed, r["i"]), negative=False)
        t = sc.ledge
        cam = sc.camera
        pose, dbg = estimate(sc.frame, t.box, camera=cam, altitude_m=sc.altitude_m,
                             return_debug=True)
        m = dbg["merged"].reshape(-1, 1, 2).astype(np.float64)
        und = cv2.undistortPoints(m, cam.K, np.asarray(cam.dist), None, None, cam.K
                                  ).reshape(-1, 4) if len(m) else np.zeros((0, 4))
        e_len = [float(np.hypot(e[2] - e[0], e[3] - e[1])) for e in t.edges]
        hits = [near_lines(und, e) for e in t.edges]
        lo, hi = dbg["width_range_px"]
        p2, d2 = estimate(sc.frame, t.box, camera=cam, altitude_m=sc.altitude_m,
                          config=wide, return_debug=True)
        c = d2["pair"].candidates
        near2 = (adiff(c["orientation_deg"], t.orientation_deg) < 2) & \
            (np.abs(c["width_px"] - t.width_px) / t.width_px < 0.1) & np.isfinite(c["score"])
        ok2 = p2 is not None and adiff(p2.orientation_deg, t.orientation_deg) < 2 and \
            abs(p2.width_m - t.width_m) / t.width_m < 0.1
        print(f"{r['i']:3d} w {t.width_px:6.1f}px range {lo:5.1f}-{hi:5.1f} edges "
              f"{e_len[0]:5.0f}/{e_len[1]:5.0f}px merged near: "
              f"{[round(x) for x in hits[0]]} / {[round(x) for x in hits[1]]}; "
              f"pose w err {r['ew']:+.2f} o err {r['eo']:.1f}; wide cut: near "
              f"{int(near2.sum())} of {len(near2)}, right {ok2}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 0)
