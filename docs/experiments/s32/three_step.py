"""A three-step fit for the nadir-side edge of narrow ledges (not kept).

On the scenes of ``narrow.py`` (under 14 px, orientation right, width within 40 %), the
along-averaged profile across the final pair is fitted with two blurred steps and with
three (the wall's foot and the top/wall corner on the nadir side, the far edge; one shared
blur). Where the third step lowers the residual by more than a ratio and both nadir-side
steps are sizeable, the inner one becomes the near edge. Prints how many scenes then have
their width within 10 %, against the stage's final edges.

usage: PYTHONPATH=docs/experiments/s32 python three_step.py N SEED
"""

import sys

import cv2
import narrow as nw
import numpy as np
import torch
from ledgepose.geometry import estimate
from scipy.optimize import least_squares
from scipy.special import ndtr

from ledgepose.synth.thermal import render_scene, scene_seed

INF = np.inf


def fit(r, f, p0, lo, hi, k):
    """Least-squares ``a + sum_j b_j Phi((r - u_j) / s)`` with ``k`` steps: (params, SSE)."""
    def model(p):
        out = p[0] + 0 * r
        for j in range(k):
            out = out + p[1 + j] * ndtr((r - p[1 + k + j]) / p[-1])
        return out

    p0 = np.clip(p0, np.array(lo) + 1e-6, np.array(hi) - 1e-6)
    res = least_squares(lambda p: model(p) - f, p0, bounds=(lo, hi))
    return res.x, float(np.sum(res.fun ** 2))


def scene_row(sc):
    t = sc.ledge
    pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                         return_debug=True)
    if pose is None or nw.adiff(pose.orientation_deg, t.orientation_deg) >= 2 or \
            abs(pose.width_m / t.width_m - 1) > 0.4:
        return None
    o = np.tile(dbg["crop_origin"], 2)
    fin = np.asarray(pose.edges, np.float64) - o
    tru = np.asarray(t.edges, np.float64) - o
    b = np.asarray(dbg["box_crop"])
    c = 0.5 * (b[:2] + b[2:])
    th = np.radians(pose.orientation_deg)
    nrm = np.array([-np.sin(th), np.cos(th)])
    nad = dbg["nadir_crop"]
    if nad is not None and float((np.asarray(nad) - c) @ nrm) > 0:
        nrm = -nrm
    (n0, f0), to = nw.offsets(fin, c, nrm), nw.offsets(tru, c, nrm)
    r, f = nw.profile(dbg["crop_image"], fin, c, nrm, n0 - 7, f0 + 4)
    if r is None:
        return None
    ok = np.isfinite(f)
    r, f = r[ok], f[ok]
    fl, fr = np.median(f[r < n0 - 2]), np.median(f[r > f0 + 2])
    fm = np.median(f[(r > n0) & (r < f0)]) if f0 - n0 > 1 else 0.5 * (fl + fr)
    _, s2 = fit(r, f, [fl, fm - fl, fr - fm, n0, f0, 1.0],
                [-INF, -INF, -INF, n0 - 3, f0 - 1.5, 0.3], [INF, INF, INF, n0 + 3, f0 + 1.5, 3], 2)
    best = None
    for w0 in (n0 - 1.5, n0 - 3.0):
        x3, s3 = fit(r, f, [fl, 0.5 * (fm - fl), 0.5 * (fm - fl), fr - fm, w0, n0 + 0.01, f0, 1.0],
                     [-INF] * 4 + [n0 - 6, n0 - 3, f0 - 1.5, 0.3],
                     [INF] * 4 + [n0 + 1, n0 + 3, f0 + 1.5, 3], 3)
        if best is None or s3 < best[1]:
            best = (x3, s3)
    x3, s3 = best
    inner_first = x3[4] >= x3[5]
    return {"true_w": to[1] - to[0], "near": n0, "far": f0, "s2": s2, "s3": s3,
            "inner": max(x3[4], x3[5]), "outer": min(x3[4], x3[5]),
            "amp_in": x3[1] if inner_first else x3[2], "amp_out": x3[2] if inner_first else x3[1],
            "amp_far": x3[3]}


def main(n, seed):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    rows = []
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        if sc.ledge.width_px < 14:
            r = scene_row(sc)
            if r is not None:
                rows.append(r)
    d = {k: np.array([r[k] for r in rows]) for k in rows[0]}

    def right(near):
        return np.abs((d["far"] - near) - d["true_w"]) / d["true_w"] < 0.1

    base = right(d["near"])
    print(f"{len(rows)} scenes under 14 px (seed {seed}): final edges right {base.sum()}")
    print("| residual ratio > | amplitude > x far step | moved | right | gained / lost |")
    print("|---|---|---|---|---|")
    small = np.minimum(np.abs(d["amp_in"]), np.abs(d["amp_out"]))
    for ratio in (1.5, 2, 3, 5, 10):
        for ampk in (0.0, 0.1, 0.2):
            use = (d["s2"] / np.maximum(d["s3"], 1e-12) > ratio) & \
                (small > ampk * np.abs(d["amp_far"])) & (d["inner"] - d["outer"] > 0.5)
            new = right(np.where(use, d["inner"], d["near"]))
            print(f"| {ratio} | {ampk} | {use.sum()} | {new.sum()} | {(new & ~base).sum()} / "
                  f"{(~new & base).sum()} |")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
