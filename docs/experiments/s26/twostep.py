"""A direct fit of two blurred steps to the profile across the geometry stage's pair: per
station along the pair, levels ``a + b Phi((s - s1) / sigma) + c Phi((s - s2) / sigma)``
with each edge a line (``s = p + q t``) and one blur for both; the levels by linear least
squares inside a Levenberg-Marquardt fit of the five others (scipy). Pairs narrower than
MAX_WIDTH_PX only; a fit that moves an edge by more than 3 px is not used.

usage: python twostep.py SEED N MAX_WIDTH_PX
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
import torch
from ledgepose.geometry import estimate
from ledgepose.geometry.projection import back_project
from scipy.optimize import least_squares
from scipy.special import ndtr

from ledgepose.synth.thermal import render_scene, scene_seed


def fit_two_steps(img: np.ndarray, e1: np.ndarray, e2: np.ndarray, stations: int = 24,
                  step: float = 0.25, pad: float = 4.0) -> tuple[np.ndarray, np.ndarray] | None:
    """The two edges (crop px, ``(4,)`` each, in the order given) after the fit, or None."""
    d = (e1[2:] - e1[:2]) + np.sign((e2[2:] - e2[:2]) @ (e1[2:] - e1[:2])) * (e2[2:] - e2[:2])
    d = d / np.linalg.norm(d)
    n = np.array([-d[1], d[0]])
    c = (e1[:2] + e1[2:] + e2[:2] + e2[2:]) / 4

    def along(e: np.ndarray) -> list[float]:
        return sorted([(e[:2] - c) @ d, (e[2:] - c) @ d])

    lo, hi = max(along(e1)[0], along(e2)[0]), min(along(e1)[1], along(e2)[1])
    if hi - lo < 8:
        return None
    ts = np.linspace(lo + 0.04 * (hi - lo), hi - 0.04 * (hi - lo), stations)
    tn = (ts - ts.mean()) / ((hi - lo) / 2)

    def offsets(e: np.ndarray) -> np.ndarray:
        a, b = e[:2] - c, e[2:] - c
        return a @ n + (b @ n - a @ n) * (ts - a @ d) / (b @ d - a @ d)

    s1, s2 = offsets(e1), offsets(e2)
    ss = np.arange(min(s1.min(), s2.min()) - pad, max(s1.max(), s2.max()) + pad + 1e-9, step)
    pts = c + ts[:, None, None] * d + ss[None, :, None] * n
    prof = cv2.remap(img.astype(np.float32), pts[..., 0].astype(np.float32),
                     pts[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
    scale = float(np.std(prof)) + 1e-9
    x0 = np.array([s1.mean(), np.polyfit(tn, s1, 1)[0], s2.mean(), np.polyfit(tn, s2, 1)[0],
                   0.0])

    def resid(x: np.ndarray) -> np.ndarray:
        p1, q1, p2, q2, log_sigma = x
        sg = np.exp(log_sigma)
        out = []
        for k in range(stations):
            a = np.stack([np.ones_like(ss), ndtr((ss - p1 - q1 * tn[k]) / sg),
                          ndtr((ss - p2 - q2 * tn[k]) / sg)], 1)
            coef = np.linalg.lstsq(a, prof[k], rcond=None)[0]
            out.append((prof[k] - a @ coef) / scale)
        return np.concatenate(out)

    x = least_squares(resid, x0, method="lm", max_nfev=200).x
    if not np.isfinite(x).all() or abs(x[0] - x0[0]) > 3 or abs(x[2] - x0[2]) > 3:
        return None

    def line(p: float, q: float) -> np.ndarray:
        return np.concatenate([c + ts[0] * d + (p + q * tn[0]) * n,
                               c + ts[-1] * d + (p + q * tn[-1]) * n])

    return line(x[0], x[1]), line(x[2], x[3])


def main() -> None:
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    seed, n, wmax = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    base = fitted = tried = 0
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        t = sc.ledge
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        if pose is None:
            continue
        d0 = abs((pose.orientation_deg - t.orientation_deg + 90) % 180 - 90)
        ok0 = d0 < 2 and abs(pose.width_m - t.width_m) / t.width_m < 0.1
        ok1 = ok0
        if pose.width_px < wmax:
            o = np.tile(np.asarray(dbg["crop_origin"], np.float64), 2)
            e = np.asarray(pose.edges, np.float64) - o
            got = fit_two_steps(dbg["crop_image"], e[0], e[1])
            if got is not None:
                tried += 1
                bp = back_project(np.stack(got) + o, sc.camera, sc.altitude_m,
                                  undistorted=True)
                d1 = abs((float(bp.orientation_deg) - t.orientation_deg + 90) % 180 - 90)
                ok1 = d1 < 2 and abs(float(bp.width_m) - t.width_m) / t.width_m < 0.1
        base += ok0
        fitted += ok1
    print(f"{n} scenes, {tried} pairs fitted: right {base} as shipped, {fitted} after the fit")


if __name__ == "__main__":
    main()
