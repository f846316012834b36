"""What the cross-section network says on its own, on the geometry bench's kind of scenes
(true box, camera, altitude, no prior, the shipped stage): for each scene, the stage's
outcome, the true edges' offsets in the profile the re-ranking sampled, the network's best
joint pair of offsets (first < second, separation inside the stage's width range) and its
score against the score of the pair the stage took.

usage: python xs_oracle.py N SEED OUT.npz
"""

import sys

import cv2
import numpy as np
import torch
from ledgepose.geometry import estimate
from ledgepose.geometry.cross_section import PROFILE_BINS, default_cross_section_model, line_offsets

from ledgepose.synth.thermal import render_scene, scene_seed


def adiff(a, b):
    return abs((a - b + 90.0) % 180.0 - 90.0)


def joint_best(lp, wr):
    """Best ``lp[0, a] + lp[1, b]`` over ``b - a`` inside ``wr`` px: (a, b, score) in offsets."""
    a = np.arange(PROFILE_BINS)
    d = a[None, :] - a[:, None]
    s = lp[0][:, None] + lp[1][None, :]
    s = np.where((d >= wr[0]) & (d <= wr[1]), s, -np.inf)
    k = int(np.argmax(s))
    i, j = divmod(k, PROFILE_BINS)
    return i - PROFILE_BINS / 2, j - PROFILE_BINS / 2, float(s[i, j])


def main(n, seed, out):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    xs = default_cross_section_model()
    rows = {k: [] for k in ("ok", "true_off", "chosen_off", "net_off", "net_score",
                            "chosen_score", "angle_err", "width_px", "has_xs")}
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        t = sc.ledge
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        ok = pose is not None and adiff(pose.orientation_deg, t.orientation_deg) < 2 and \
            abs(pose.width_m - t.width_m) / t.width_m < 0.1
        info = dbg.get("cross_section")
        rows["ok"].append(bool(ok))
        rows["width_px"].append(float(t.width_px))
        if info is None or "profile" not in info or pose is None:
            rows["has_xs"].append(False)
            for k in ("true_off", "chosen_off", "net_off"):
                rows[k].append([np.nan, np.nan])
            rows["net_score"].append(np.nan)
            rows["chosen_score"].append(np.nan)
            rows["angle_err"].append(np.nan)
            continue
        b = np.asarray(dbg["box_crop"], np.float64)
        center = 0.5 * (b[:2] + b[2:])
        normal = info["normal"]
        truth = np.asarray(t.edges, np.float64) - np.tile(dbg["crop_origin"], 2)
        rows["has_xs"].append(True)
        rows["true_off"].append(line_offsets(truth, center, normal))
        rows["chosen_off"].append(line_offsets(dbg["pair"].edges, center, normal))
        lp = xs.log_probs(info["profile"][None])[0]
        a, bb, s = joint_best(lp, dbg["width_range_px"])
        rows["net_off"].append([a, bb])
        rows["net_score"].append(s)
        rows["chosen_score"].append(float(info["scores"][info["order"][0]]))
        ang = float(np.degrees(np.arctan2(normal[0], -normal[1])) % 180)
        rows["angle_err"].append(adiff(ang, t.orientation_deg))
        if (i + 1) % 50 == 0:
            print(f"{i + 1} scenes, right {sum(rows['ok'])}", flush=True)
    np.savez(out, **{k: np.asarray(v) for k, v in rows.items()})


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3])
