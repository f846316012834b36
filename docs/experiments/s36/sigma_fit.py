"""Fit a pixel noise model to the right poses of `sigma_collect.py` files and table how
calibrated each model's 1-sigma is on other files.

Model (per pose, per edge e and endpoint k; J the Jacobian of orientation or width with
respect to the endpoint's move along its edge's normal; s_e the edge fit's endpoint sigma):
    var = sum_ek J_ek^2 ((a s_e)^2 + f^2) + sum_e (sum_k J_ek)^2 o^2
a scales the fit's sigma, f is a floor on each endpoint's own noise, o the noise of each
edge's position shared by its two endpoints (a bias of the edge as a whole).

usage: python sigma_fit.py TRAIN.npz[,TRAIN2.npz] TEST.npz[,...] ...
"""

from __future__ import annotations

import sys

import numpy as np
from scipy.optimize import minimize

NU = 3.0


def load(spec: str) -> dict[str, np.ndarray]:
    parts = [dict(np.load(p)) for p in spec.split(",")]
    return {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}


def right(d: dict[str, np.ndarray]) -> np.ndarray:
    return (np.abs(d["eo"]) < 2) & (np.abs(d["ew"]) / d["width_m"] < 0.1)


def variances(d: dict[str, np.ndarray], a: float, f: float, o: float) -> tuple[np.ndarray, ...]:
    s = d["sig"][:, :, None]                                   # (N, edge, 1)
    out = []
    for j in (d["jo"], d["jw"]):                               # (N, edge, end)
        v = (j ** 2 * ((a * s) ** 2 + f ** 2)).sum((1, 2)) + (j.sum(2) ** 2 * o ** 2).sum(1)
        out.append(v)
    return tuple(out)


def nll(params: np.ndarray, d: dict[str, np.ndarray], free: tuple[bool, bool, bool]) -> float:
    p = np.where(free, np.exp(params), [1.0, 0.0, 0.0])
    vo, vw = variances(d, *p)
    vo, vw = np.maximum(vo, 1e-30), np.maximum(vw, 1e-30)
    return float(0.5 * (np.log(vo) + d["eo"] ** 2 / vo + np.log(vw) + d["ew"] ** 2 / vw).sum())


def nll_t(params: np.ndarray, d: dict[str, np.ndarray], free: tuple[bool, bool, bool],
          nu: float = NU) -> float:
    """Student-t (nu degrees of freedom) negative log-likelihood: the right poses' errors
    have a core and a tail out to the success limits, which a Gaussian fit spreads over."""
    p = np.where(free, np.exp(params), [1.0, 0.0, 0.0])
    total = 0.0
    for v, e in zip(variances(d, *p), (d["eo"], d["ew"]), strict=True):
        v = np.maximum(v, 1e-30)
        total += float((0.5 * np.log(v) + 0.5 * (nu + 1) * np.log1p(e ** 2 / (nu * v))).sum())
    return total


def fit(d: dict[str, np.ndarray], free: tuple[bool, bool, bool], loss=None
        ) -> tuple[float, float, float]:
    r = minimize(loss or nll, np.log([2.0, 0.2, 0.2]), args=(d, free), method="Nelder-Mead",
                 options={"xatol": 1e-4, "fatol": 1e-4, "maxiter": 4000})
    return tuple(float(v) for v in np.where(free, np.exp(r.x), [1.0, 0.0, 0.0]))


def median_scales(d: dict[str, np.ndarray], p: tuple[float, float, float]) -> tuple[float, float]:
    """Factors on the orientation and width sigmas that make the median abs z 0.674 (the
    Gaussian's): 68.3 % of the poses inside 1 sigma."""
    vo, vw = variances(d, *p)
    return (float(np.median(np.abs(d["eo"]) / np.sqrt(vo)) / 0.6745),
            float(np.median(np.abs(d["ew"]) / np.sqrt(vw)) / 0.6745))


def sel(d: dict[str, np.ndarray], m: np.ndarray) -> dict[str, np.ndarray]:
    return {k: v[m] for k, v in d.items()}


def coverage(d: dict[str, np.ndarray], p: tuple[float, float, float],
             scales: tuple[float, float] = (1.0, 1.0)) -> str:
    vo, vw = variances(d, *p)
    vo, vw = vo * scales[0] ** 2, vw * scales[1] ** 2
    zo, zw = np.abs(d["eo"]) / np.sqrt(vo), np.abs(d["ew"]) / np.sqrt(vw)
    return (f"{len(zw)} | {np.mean(zw < 1):.1%} / {np.mean(zw < 2):.1%} / {np.median(zw):.2f} | "
            f"{np.mean(zo < 1):.1%} / {np.mean(zo < 2):.1%} / {np.median(zo):.2f}")


MODELS = {"as shipped (a=1)": (False, False, False), "scale a": (True, False, False),
          "a + floor f": (True, True, False), "a + offset o": (True, False, True),
          "a + f + o": (True, True, True)}


def main() -> None:
    train = load(sys.argv[1])
    tr = sel(train, right(train))
    tests = {p: load(p) for p in sys.argv[2:]}
    print(f"fitted on {len(tr['ew'])} right poses of {sys.argv[1]}; then each sigma scaled "
          "so that the training poses' median abs z is 0.674")
    print("| model | a, f px, o px; scale orientation, width | file, poses | n | "
          "width: abs z < 1 / < 2 / median | orientation: abs z < 1 / < 2 / median |")
    print("|---|---|---|---|---|---|")
    best = None
    groups: list = []
    for name, free in MODELS.items():
        for lname, loss in [("gauss", nll), (f"t{NU:.0f}", nll_t)] if any(free) else [("", None)]:
            p = fit(tr, free, loss) if any(free) else (1.0, 0.0, 0.0)
            sc = median_scales(tr, p)
            label = f"{name} {lname}".strip()
            for path, d in tests.items():
                ok = right(d)
                for what, m in [("right", ok), ("wrong", ~ok)]:
                    print(f"| {label} | {p[0]:.2f}, {p[1]:.3f}, {p[2]:.3f}; {sc[0]:.2f}, "
                          f"{sc[1]:.2f} | {path} {what} | {coverage(sel(d, m), p, sc)} |")
            groups.append((label, p, sc))
            if name == "a + f + o" and lname == f"t{NU:.0f}":
                best = (label, p, sc)
    d = tests[list(tests)[-1]]
    ok = right(d)
    bins = [(0, 8), (8, 16), (16, 32), (32, 1e9)]
    cams = sorted(set(d["preset"]))
    print(f"\nmedian abs z of the right poses of {list(tests)[-1]} (width / orientation), by "
          "the true width in px and by camera")
    print("| model | " + " | ".join(f"{lo}-{hi:.0f} px" if hi < 1e9 else f"{lo}- px"
                                    for lo, hi in bins) + " | " + " | ".join(cams) + " |")
    print("|---|" + "---|" * (len(bins) + len(cams)))
    for label, p, sc in groups:
        cells = []
        for m in [ok & (d["width_px"] >= lo) & (d["width_px"] < hi) for lo, hi in bins] + \
                [ok & (d["preset"] == c) for c in cams]:
            vo, vw = variances(sel(d, m), *p)
            zw = np.median(np.abs(d["ew"][m]) / (sc[1] * np.sqrt(vw)))
            zo = np.median(np.abs(d["eo"][m]) / (sc[0] * np.sqrt(vo)))
            cells.append(f"{zw:.2f} / {zo:.2f}")
        print(f"| {label} | " + " | ".join(cells) + " |")
    label, p, sc = best
    print(f"\nby width and camera, {label}: noise a, f, o = {p}; scales {sc}")
    print("| file | poses | n | width: abs z < 1 / < 2 / median | "
          "orientation: abs z < 1 / < 2 / median |")
    print("|---|---|---|---|---|")
    for path, d in tests.items():
        ok = right(d)
        for lo, hi in [(0, 8), (8, 16), (16, 32), (32, 1e9)]:
            m = ok & (d["width_px"] >= lo) & (d["width_px"] < hi)
            print(f"| {path} | {lo}-{hi:.0f} px, right | {coverage(sel(d, m), p, sc)} |")
        for pr in sorted(set(d["preset"])):
            m = ok & (d["preset"] == pr)
            print(f"| {path} | {pr}, right | {coverage(sel(d, m), p, sc)} |")


if __name__ == "__main__":
    main()


def two_step(d: dict[str, np.ndarray]) -> tuple[float, float]:
    """The shipped calibration: ``a`` (the fit's endpoint sigma times a, no floor) makes the
    orientation's median abs z 0.674 (a translation of one edge does not turn it, so the
    offset noise leaves orientation alone); then the per-edge offset noise ``o`` (px) makes
    the width's median abs z 0.674."""
    vo, _ = variances(d, 1.0, 0.0, 0.0)
    a = float(np.median(np.abs(d["eo"]) / np.sqrt(vo)) / 0.6745)
    lo, hi = 0.0, 5.0
    for _ in range(60):
        o = 0.5 * (lo + hi)
        _, vw = variances(d, a, 0.0, o)
        if np.median(np.abs(d["ew"]) / np.sqrt(vw)) > 0.6745:
            lo = o
        else:
            hi = o
    return a, 0.5 * (lo + hi)
