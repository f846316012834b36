"""How far the geometry stage's final edges lie from the true ones on narrow ledges, and
what a fit of two blurred steps to the along-averaged cross-section gives instead
(geometry bench's kind of scenes: true box, camera, altitude, no prior).

For each scene under ``MAXW`` px wide whose pose has its orientation right and its width
within 40 %: the profile across the final pair (the median over stations along the two
edges' overlap, 0.25 px steps, from 4 px outside one edge to 4 px outside the other) and
the model ``a + b Phi((x - x1) / s) + c Phi((x - x2) / s)`` fitted by least squares from
the final edges (``scipy.optimize.least_squares``); the errors of each edge's offset along
the pair's normal (px; + outward) and the width's.

usage: python narrow.py N SEED [MAXW] [OUT.npz]
"""

import sys

import cv2
import numpy as np
import torch
from ledgepose.geometry import estimate
from scipy.optimize import least_squares
from scipy.special import ndtr

from ledgepose.synth.thermal import render_scene, scene_seed


def adiff(a, b):
    return abs((a - b + 90.0) % 180.0 - 90.0)


def offsets(edges, c, n):
    out = []
    for e in np.asarray(edges, np.float64).reshape(2, 4):
        p1, p2 = e[:2], e[2:]
        t = (p2 - p1) / np.linalg.norm(p2 - p1)
        out.append(float((p1 + ((c - p1) @ t) * t - c) @ n))
    return np.sort(np.array(out))


def profile(img, edges, c, n, lo, hi, step=0.25, stations=48):
    e = np.asarray(edges, np.float64).reshape(2, 4)
    t = np.array([n[1], -n[0]])
    s = np.concatenate([(e[:, :2] - c) @ t, (e[:, 2:] - c) @ t])
    s0, s1 = np.sort(s[[0, 2]])[1], np.sort(s[[1, 3]])[0]  # not exact: overlap guard below
    a, b = min(s[0], s[2]), max(s[0], s[2])
    a2, b2 = min(s[1], s[3]), max(s[1], s[3])
    s0, s1 = max(a, a2), min(b, b2)
    if s1 - s0 < 4:
        return None, None
    ss = s0 + (s1 - s0) * (0.05 + 0.9 * (np.arange(stations) + 0.5) / stations)
    r = np.arange(lo, hi + 1e-9, step)
    gx = (c[0] + ss[:, None] * t[0] + r[None] * n[0]).astype(np.float32)
    gy = (c[1] + ss[:, None] * t[1] + r[None] * n[1]).astype(np.float32)
    v = cv2.remap(np.asarray(img, np.float32), gx, gy, cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
    return r, np.nanmedian(v, axis=0)


def fit_steps(r, f, x1, x2, s0=1.0):
    ok = np.isfinite(f)
    r, f = r[ok], f[ok]
    if len(r) < 8:
        return None

    def model(p):
        a, b, c, u1, u2, s = p
        return a + b * ndtr((r - u1) / s) + c * ndtr((r - u2) / s)

    fl, fr = np.median(f[r < x1 - 2]), np.median(f[r > x2 + 2])
    fm = np.median(f[(r > x1) & (r < x2)]) if (x2 - x1) > 1 else 0.5 * (fl + fr)
    p0 = [fl, fm - fl, fr - fm, x1, x2, s0]
    try:
        res = least_squares(lambda p: model(p) - f, p0,
                            bounds=([-np.inf, -np.inf, -np.inf, x1 - 3, x1 - 3, 0.2],
                                    [np.inf, np.inf, np.inf, x2 + 3, x2 + 3, 4.0]))
    except ValueError:
        return None
    u1, u2 = sorted(res.x[3:5])
    return u1, u2, res.x[5]


def main(n, seed, maxw=14.0, out=None):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    rows = []
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        t = sc.ledge
        if t.width_px >= maxw:
            continue
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        if pose is None or adiff(pose.orientation_deg, t.orientation_deg) >= 2 or \
                abs(pose.width_m - t.width_m) / t.width_m > 0.4:
            continue
        o = np.tile(dbg["crop_origin"], 2)
        fin = np.asarray(pose.edges, np.float64) - o
        tru = np.asarray(t.edges, np.float64) - o
        b = np.asarray(dbg["box_crop"], np.float64)
        c = 0.5 * (b[:2] + b[2:])
        th = np.radians(pose.orientation_deg)
        nrm = np.array([-np.sin(th), np.cos(th)])
        nad = dbg["nadir_crop"]
        if nad is not None and float((np.asarray(nad) - c) @ nrm) > 0:
            nrm = -nrm  # offsets grow away from the nadir point: first = nadir side
        fo, to = offsets(fin, c, nrm), offsets(tru, c, nrm)
        pre = offsets(dbg["edges_crop"], c, nrm)
        r, f = profile(dbg["crop_image"], fin, c, nrm, fo[0] - 4, fo[1] + 4)
        fit = None if r is None else fit_steps(r, f, *pre)
        sig = float(sc.params.get("sensor", {}).get("blur_sigma_px", np.nan))
        g = sc.params["geo"]
        x = abs(g["s_cam_m"]) - 0.5 * g["width_m"]
        roof = g["s_cam_m"] > 0
        h = sc.params["roof_drop_m"] if roof else sc.params["ground_drop_m"]
        z = sc.altitude_m
        wall_px = sc.camera.fx * max(x, 0.0) * h / (z * (z + h))
        dt = sc.params["t_inner_wall_c" if roof else "t_outer_wall_c"] - sc.params["t_ledge_c"]
        rows.append([t.width_px, *fo, *to, *pre,
                     *(fit if fit is not None else (np.nan, np.nan, np.nan)), sig,
                     float(pose.width_m / t.width_m - 1), wall_px, dt, float(roof)])
    a = np.array(rows)
    if out:
        np.save(out, a)
    fin_w, tru_w, pre_w, fit_w = a[:, 2] - a[:, 1], a[:, 4] - a[:, 3], a[:, 6] - a[:, 5], \
        a[:, 8] - a[:, 7]
    print(f"{len(a)} scenes under {maxw} px with the orientation right (seed {seed})")
    print("| edges | near-edge err median / mean / abs median | far-edge err median / mean / "
          "abs median | width err < 10 % | width err median (px) |")
    print("|---|---|---|---|---|")
    for name, lo_, hi_, ww in (("final", 1, 2, fin_w), ("refined, before the learned offset",
                                                          5, 6, pre_w),
                               ("two-step fit from the refined", 7, 8, fit_w)):
        e1 = -(a[:, lo_] - a[:, 3])  # + outward (nadir side is the lower offset)
        e2 = a[:, hi_] - a[:, 4]
        rel = np.abs(ww - tru_w) / tru_w
        print(f"| {name} | {np.nanmedian(e1):+.3f} / {np.nanmean(e1):+.3f} / "
              f"{np.nanmedian(np.abs(e1)):.2f} | {np.nanmedian(e2):+.3f} / "
              f"{np.nanmean(e2):+.3f} / {np.nanmedian(np.abs(e2)):.2f} | "
              f"{100 * np.nanmean(rel < 0.1):.1f} % | {np.nanmedian(ww - tru_w):+.3f} |")
    print("blur sigma present:", np.isfinite(a[:, 10]).sum(), " fitted sigma median",
          np.nanmedian(a[:, 9]))


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]) if len(sys.argv) > 3 else 14.0,
         sys.argv[4] if len(sys.argv) > 4 else None)
