"""Prototype: a pair proposed by the cross-section network itself (the best two offsets of
its edge log-probabilities within the width range, lines parallel to the search's first
pair), measured beside the shipped stage's pose on rendered scenes with the true box.

usage: python propose.py SEED N [OUT.json]
"""

from __future__ import annotations

import json
import sys

import numpy as np
import torch
from ledgepose.geometry import GeometryConfig, estimate
from ledgepose.geometry.cross_section import PROFILE_BINS, default_cross_section_model
from ledgepose.geometry.estimate import _Crop, _edges, _poses, _refined
from ledgepose.geometry.search import LedgePair

from ledgepose.synth.thermal import render_scene, scene_seed


def right(pose, truth) -> bool:
    if pose is None:
        return False
    d = abs((pose.orientation_deg - truth.orientation_deg + 90.0) % 180.0 - 90.0)
    return bool(d < 2.0 and abs(pose.width_m - truth.width_m) / truth.width_m < 0.10)


def decode(lp: np.ndarray, wr: tuple[float, float]) -> tuple[int, int, float]:
    """Bins ``(i, j)``, ``i < j``, with ``lo <= j - i <= hi`` maximising the two edges'
    log-probabilities; and that sum."""
    i = np.arange(PROFILE_BINS)
    w = i[None, :] - i[:, None]
    s = lp[0][:, None] + lp[1][None, :]
    s = np.where((w >= wr[0]) & (w <= wr[1]), s, -np.inf)
    k = int(np.argmax(s))
    return k // PROFILE_BINS, k % PROFILE_BINS, float(s.flat[k])


def proposed_pose(dbg, camera, alt, box, i: int, j: int, cfg: GeometryConfig):
    info = dbg["cross_section"]
    n = np.asarray(info["normal"], np.float64)
    t = np.array([n[1], -n[0]])
    b = np.asarray(dbg["box_crop"], np.float64)
    c = 0.5 * (b[:2] + b[2:])
    ends = np.asarray(dbg["pair"].edges, np.float64).reshape(-1, 2)
    s = (ends - c) @ t
    lines = []
    for o in (i - PROFILE_BINS // 2, j - PROFILE_BINS // 2):
        q = c + o * n
        lines.append(np.concatenate([q + s.min() * t, q + s.max() * t]))
    lines = np.array(lines)
    ang = float(np.degrees(np.arctan2(t[1], t[0])) % 180.0)
    pair = LedgePair(edges=lines, index=(-1, -1), score=1.0, width_px=float(j - i),
                     orientation_deg=ang)
    crop = _Crop(dbg["crop_image"], np.asarray(dbg["crop_origin"]), tuple(b), (0, 0, 0, 0),
                 camera if dbg["crop_undistorted"] else None)
    with torch.inference_mode():
        ref = _refined(crop, [pair], cfg)
        und, sig = _edges(crop, *ref[0], camera, cfg, dbg["nadir_crop"], None)
    return _poses(box, [pair], und.clone()[None], sig.clone()[None], camera, alt, None,
                  cfg)[0][0]


def main() -> None:
    torch.set_num_threads(1)
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    cfg = GeometryConfig()
    model = default_cross_section_model()
    rows = []
    for k in range(n):
        sc = render_scene(scene_seed(seed, k), negative=False)
        truth = sc.ledge
        pose, dbg = estimate(sc.frame, truth.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        row = {"k": k, "shipped": right(pose, truth), "width_px": float(truth.width_px)}
        info = dbg.get("cross_section")
        if pose is not None and info is not None and "profile" in info:
            lp = model.log_probs(info["profile"][None])[0]
            i, j, s = decode(lp, dbg["width_range_px"])
            prop = proposed_pose(dbg, sc.camera, sc.altitude_m, truth.box, i, j, cfg)
            chosen = int(info["order"][0])
            row.update(proposed=right(prop, truth), prop_score=s,
                       chosen_score=float(info["scores"][chosen]),
                       in_candidates=bool(np.any(np.all(
                           np.abs(np.asarray(info["offsets"]) - [i - 96, j - 96]) < 1.5, 1))))
        rows.append(row)
    if len(sys.argv) > 3:
        json.dump(rows, open(sys.argv[3], "w"))
    sh = np.array([r["shipped"] for r in rows])
    has = [r for r in rows if "proposed" in r]
    pr = np.array([r["proposed"] for r in has])
    print(f"{n} scenes: shipped right {sh.sum()}; with a proposal {len(has)}: proposal right "
          f"{pr.sum()}, both {sum(r['shipped'] and r['proposed'] for r in has)}, only the "
          f"proposal {sum(r['proposed'] and not r['shipped'] for r in has)}, only shipped "
          f"{sum(r['shipped'] and not r['proposed'] for r in has)}")
    gap = np.array([r["prop_score"] - r["chosen_score"] for r in has])
    for m in (0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0):
        use = gap > m
        ok = np.where(use, pr, [r["shipped"] for r in has])
        print(f"  proposal where it scores > chosen + {m:g}: used {use.sum()}, right "
              f"{int(ok.sum()) + int(sh.sum()) - sum(r['shipped'] for r in has)}")


if __name__ == "__main__":
    main()
