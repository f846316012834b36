"""Collect the re-ranking's candidates as ``ledgepose train rerank-rule`` does, with extra
features from a profile taken across each candidate at its own angle (candidates within
``TOL_DEG`` of an earlier one share its profile; the first keeps the shipped profile).

usage: PYTHONPATH=docs/experiments/s33 python docs/experiments/s33/own_collect.py \
       KIND N SEED OUT.npz [WORKERS]        (KIND: true | detector)

The file holds ``features (R, 8, 25 + len(OWN))`` (the shipped 25 first), ``scores``,
``right``, ``count`` and ``groups`` (profiles computed per box).
"""

import os
import sys
import time

import ledgepose.geometry.estimate  # noqa: F401  (the module, not the function)
import numpy as np
from ledgepose.geometry import cross_section as X
from ledgepose.geometry import rerank_rule as R

from ledgepose.train import rerank_rule as RR

TOL_DEG = float(os.environ.get("TOL_DEG", "0.25"))
OWN = ("own_profile_score", "own_first_edge_lp", "own_second_edge_lp", "own_profile_gap",
       "own_first_edge_gap", "own_second_edge_gap", "own_profile_place", "own_profile_best",
       "own_angle_shift")
BASE = R.RULE_FEATURES
X.default_cross_section_model()  # the shipped rule is read before the names are extended
R.RULE_FEATURES = BASE + OWN
_orig = X.rerank_order


def _adiff(a, b):
    return abs((a - b + 90.0) % 180.0 - 90.0)


def own_extras(image, edges, box, nadir, model, wr, info):
    """``(K, len(OWN))`` features of each candidate's own-angle profile."""
    b = np.asarray(box, np.float64).reshape(4)
    center = 0.5 * (b[:2] + b[2:])
    ang = [X.pair_angle_deg(e) for e in edges]
    lead, assign = [0], [0]
    for k in range(1, len(edges)):
        j = next((j for j, i in enumerate(lead) if _adiff(ang[k], ang[i]) <= TOL_DEG), None)
        if j is None:
            lead.append(k)
            j = len(lead) - 1
        assign.append(j)
    profs, normals = [info["profile"]], [info["normal"]]
    for i in lead[1:]:
        p, n = X.cross_section(image, center, ang[i], nadir)
        profs.append(p)
        normals.append(n)
    lps = model.log_probs(np.stack(profs))
    info["own_groups"] = len(lead)
    k = len(edges)
    score = np.zeros(k)
    elp = np.zeros((k, 2))
    gap = np.zeros(k)
    egap = np.zeros((k, 2))
    shift = np.zeros(k)
    joints = [X.joint_best(lp, wr)[1] for lp in lps]
    for c, e in enumerate(edges):
        j = assign[c]
        lp = lps[j]
        off = X.line_offsets(e, center, normals[j])[None]
        zero = np.zeros_like(lp[0])
        score[c] = model.pair_scores(lp, off)[0]
        elp[c] = [model.pair_scores(np.stack([lp[0], zero]), off)[0],
                  model.pair_scores(np.stack([zero, lp[1]]), off)[0]]
        gap[c] = score[c] - joints[j]
        egap[c] = elp[c] - lp.max(axis=1)
        shift[c] = min(_adiff(ang[lead[j]], ang[0]), 5.0)
    fl = np.where(np.isfinite(score), np.maximum(score, -60.0), -60.0)
    place = np.argsort(np.argsort(-np.where(np.isfinite(score), fl, -np.inf), kind="stable"),
                       kind="stable")
    el = np.where(np.isfinite(elp), np.maximum(elp, -30.0), -30.0)
    return np.stack([fl / 10.0, el[:, 0] / 10.0, el[:, 1] / 10.0,
                     np.where(np.isfinite(gap), np.maximum(gap, -60.0), -60.0) / 10.0,
                     np.where(np.isfinite(egap[:, 0]), np.maximum(egap[:, 0], -30), -30) / 10,
                     np.where(np.isfinite(egap[:, 1]), np.maximum(egap[:, 1], -30), -30) / 10,
                     place / 4.0, (place == 0).astype(float), shift], -1)


def patched(image, edges, box, nadir_px, model, terms=None, width_range_px=None):
    R.RULE_FEATURES = BASE  # the shipped features and rule as they are
    try:
        order, info = _orig(image, edges, box, nadir_px, model, terms, width_range_px)
    finally:
        R.RULE_FEATURES = BASE + OWN
    if "features" in info:
        info["features"] = np.concatenate(
            [info["features"], own_extras(image, edges, box, nadir_px, model, width_range_px,
                                          info)], -1)
    return order, info


sys.modules["ledgepose.geometry.estimate"].rerank_order = patched


def true_rows(seed, idx, k):
    return RR._true_rows(seed, idx, k)


def detector_rows(seed, idx, k):
    return RR._detector_rows(seed, idx, k)


if __name__ == "__main__":
    from ledgepose.train.cross_section import collect_rows

    kind, n, seed, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    workers = int(sys.argv[5]) if len(sys.argv) > 5 else 1
    t0 = time.time()
    rows = collect_rows(true_rows, detector_rows, n, seed, kind, 8, workers, True)
    f, s, r, c = zip(*rows, strict=True)
    np.savez(out, features=np.stack(f), scores=np.stack(s), right=np.stack(r),
             count=np.array(c), names=np.array(BASE + OWN))
    print(f"{len(rows)} boxes in {time.time() - t0:.0f} s -> {out}")
