"""The cross-section re-ranking's inputs and the outcome of each of its candidates, for
fitting another ranking rule (``rr_fit.py``).

For each scene the geometry stage runs with the shipped cross-section model's hook kept
but its order replaced by the search's own, the best eight pairs all finished and measured
(``alternatives=8``, no ranker gap), so that each candidate's rightness is known; the hook
records what the shipped re-ranking saw (profile scores, each edge's log-probability, the
offsets) before the finishing, as the stage computes them.

usage: python rr_collect.py KIND SEED N OUT.npz
  KIND true: the geometry bench's kind (scene_seed(SEED, i), true box, no prior);
       det:  the pipeline bench's kind (SEED + i, the three 382 x 288 lenses, the shipped
             detector's best box and angle prior, the pipeline's geometry settings).
"""

import sys
from dataclasses import replace

import cv2
import numpy as np
import torch
from ledgepose.geometry import GeometryConfig, SearchConfig, estimate
from ledgepose.geometry import cross_section as xsm

from ledgepose.synth.thermal import render_scene, scene_seed

K = 8
TERMS = ("ranker_logit", "contrast", "homogeneity", "sides", "centrality", "coverage",
         "width", "fit", "prior", "polarity")
PRESETS = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80")


def right(pose, t):
    d = abs((pose.orientation_deg - t.orientation_deg + 90.0) % 180.0 - 90.0)
    return bool(d < 2 and abs(pose.width_m - t.width_m) / t.width_m < 0.1)


def joint_best(lp, wr):
    """Best ``lp[0, a] + lp[1, b]`` over separations ``b - a`` inside ``wr`` (px)."""
    a = np.arange(lp.shape[1])
    sep = a[None, :] - a[:, None]
    s = np.where((sep >= wr[0]) & (sep <= wr[1]), lp[0][:, None] + lp[1][None, :], -np.inf)
    return float(s.max())


def main(kind, seed, n, out):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    est_mod = sys.modules["ledgepose.geometry.estimate"]
    real = xsm.rerank_order
    seen = {}

    def hook(image, edges, box, nadir, model):
        order, info = real(image, edges, box, nadir, model)
        seen["info"] = info
        return list(range(len(edges))), info

    est_mod.rerank_order = hook
    det = None
    if kind == "det":
        from ledgepose.train.pose_verifier import candidate_estimator

        det = candidate_estimator(threads=1)
        g = det.geometry_config
        cfg = replace(g, alternatives=K, search=replace(g.search, alternative_max_gap=np.inf))
    else:
        cfg = GeometryConfig(alternatives=K, search=SearchConfig(alternative_max_gap=np.inf))
    model = xsm.default_cross_section_model()
    rows = {k: [] for k in ("scene", "count", "right", "xs_score", "lp1", "lp2", "width_rel",
                            "hand", "dangle", "joint", "lp1max", "lp2max", *TERMS)}
    for i in range(n):
        if kind == "det":
            sc = render_scene(seed + i, preset=PRESETS[i % 3], negative=False)
            dets = det.detector(sc.frame)
            if not dets:
                continue
            box, prior = dets[0].box, dets[0].angle_deg
        else:
            sc = render_scene(scene_seed(seed, i), negative=False)
            box, prior = sc.ledge.box, None
        seen.clear()
        pose, dbg = estimate(sc.frame, box, camera=sc.camera, altitude_m=sc.altitude_m,
                             config=cfg, prior_deg=prior, return_debug=True)
        info = seen.get("info")
        if pose is None or info is None or "scores" not in info:
            continue
        pairs = [dbg["pair"]] + [a["pair"] for a in dbg["alternatives"]]
        poses = [pose] + [a["pose"] for a in dbg["alternatives"]]
        c = len(pairs)
        lp = model.log_probs(info["profile"][None])[0]
        pad = np.full(K, np.nan)

        def put(name, vals, pad=pad):
            v = pad.copy()
            v[:len(vals)] = vals
            rows[name].append(v)

        offs = info["offsets"][:c]
        put("xs_score", info["scores"][:c])
        put("lp1", model.pair_scores(np.stack([lp[0], np.zeros_like(lp[0])]), offs))
        put("lp2", model.pair_scores(np.stack([np.zeros_like(lp[1]), lp[1]]), offs))
        wr = dbg["width_range_px"]
        put("width_rel", [p.width_px / np.sqrt(max(wr[0], 1.0) * wr[1]) for p in pairs])
        put("hand", [p.score for p in pairs])
        put("dangle", [abs((p.orientation_deg - pairs[0].orientation_deg + 90) % 180 - 90)
                       for p in pairs])
        rows["joint"].append(joint_best(lp, wr))
        rows["lp1max"].append(float(lp[0].max()))
        rows["lp2max"].append(float(lp[1].max()))
        for t in TERMS:
            put(t, [p.terms.get(t, np.nan) for p in pairs])
        put("right", [right(p, sc.ledge) for p in poses])
        rows["scene"].append(i)
        rows["count"].append(c)
        if (i + 1) % 200 == 0:
            print(f"{i + 1} scenes", flush=True)
    np.savez(out, **{k: np.asarray(v) for k, v in rows.items()})
    print(f"{len(rows['scene'])} rows -> {out}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
