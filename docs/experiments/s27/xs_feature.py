"""Does the cross-section network's score of a returned pose tell right poses from wrong ones
beyond the pose verifier? For each frame of a pipeline-bench set (every pose returned), the
verifier's probability of the returned pose and the cross-section score of its edges (the
log-probabilities of its two lines in its box's profile; and that minus the best of the
box's measured pairs); written for fuse.py.

usage: python xs_feature.py SEED N NEG OUT.json   (frames: the bench cache of that set)
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import torch
from ledgepose.geometry.cross_section import default_cross_section_model, line_offsets

from ledgepose.batch import default_estimator, with_overrides
from ledgepose.bench.pipeline import _cached_set, pose_is_right
from ledgepose.camera import Camera


def xs_score(model, info: dict, box_crop, edges_crop) -> float:
    b = np.asarray(box_crop, np.float64)
    c = 0.5 * (b[:2] + b[2:])
    lp = model.log_probs(info["profile"][None])[0]
    return float(model.pair_scores(lp, line_offsets(edges_crop, c, info["normal"])[None])[0])


def main() -> None:
    torch.set_num_threads(1)
    os.environ["LEDGEPOSE_THREADS"] = "1"
    seed, n, neg, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    data = _cached_set(f"/work/runs/bp_{seed}_{n}_{neg}.npz", n, neg, seed)
    est = with_overrides(default_estimator(runtime="onnx", threads=1), 0.0)
    model = default_cross_section_model()
    rows = []
    for i, frame in enumerate(data["frames"]):
        c = data["cameras"][i]
        cam = Camera(**c)
        alt = float(data["altitude_m"][i])
        pose, dbg = est(frame, camera=cam, altitude_m=alt, return_debug=True)
        row = {"positive": bool(data["positive"][i]), "score": None, "ok": False}
        if pose is not None:
            row["score"] = float(pose.score)
            if row["positive"]:
                row["ok"] = pose_is_right(pose.orientation_deg, pose.width_m,
                                          data["orientation_deg"][i], data["width_m"][i])
            g = dbg.geometry[dbg.chosen]
            info = g.get("cross_section")
            if info is not None and "profile" in info:
                edges = [g["edges_crop"]] + [a["edges_crop"] for a in g["alternatives"]]
                s = [xs_score(model, info, g["box_crop"], e) for e in edges]
                k = dbg.pair_choice[dbg.chosen] or 0
                row.update(xs=s[k], xs_rel=s[k] - max(s), n_alt=len(s), choice=k)
        rows.append(row)
    json.dump(rows, open(out, "w"))
    print(f"wrote {out}: {len(rows)} frames")


if __name__ == "__main__":
    main()
