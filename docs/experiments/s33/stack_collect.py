"""The pipeline's returned pose on each frame of a bench set, with the verifier's score and
evidence the verifier does not read: the cross-section network's profile across the pose
(in the raw frame, centred between its edges, at its own angle) and the learned rule's
scores of the pose's box.

usage: python stack_collect.py N NEG SEED OUT.npz [CACHE.npz] [WORKERS]
   (the pipeline bench's frames: N ledge + NEG empty frames of SEED, the three 382 x 288
   lenses; CACHE as `bench pipeline --cache`)

The file holds per frame: ``positive``, ``found``, ``ok`` (the bench's criterion),
``score`` (the verifier's probability, -1 without a pose), ``xs (F,)`` (see XS), ``index``.
"""

import sys
import time

import numpy as np

XS = ("lp1", "lp2", "lp1_max", "lp2_max", "joint", "gap", "width_px", "rule_top",
      "rule_margin", "pair_choice", "n_cand", "det_score")


def xs_features(frame, pose_edges, model, width_px):
    from ledgepose.geometry import cross_section as X

    e = np.asarray(pose_edges, np.float64).reshape(2, 4)
    centre = 0.25 * (e[0, :2] + e[0, 2:] + e[1, :2] + e[1, 2:])
    img = np.asarray(frame, np.float32)
    prof, normal = X.cross_section(img, centre, X.pair_angle_deg(e), None)
    lp = model.log_probs(prof[None])[0]
    off = X.line_offsets(e, centre, normal)[None]
    zero = np.zeros_like(lp[0])
    l1 = model.pair_scores(np.stack([lp[0], zero]), off)[0]
    l2 = model.pair_scores(np.stack([zero, lp[1]]), off)[0]
    joint = X.joint_best(lp, (max(1.0, 0.5 * width_px), 2.0 * width_px + 2))[1]
    fl = lambda v, f=-30.0: float(max(v, f)) if np.isfinite(v) else f  # noqa: E731
    return [fl(l1), fl(l2), float(lp[0].max()), float(lp[1].max()), fl(joint, -60),
            fl(l1 + l2 - joint, -60)]


def run(n, neg, seed, cache, lo, hi):
    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    from ledgepose.geometry.cross_section import default_cross_section_model

    from ledgepose import Camera
    from ledgepose.bench.pipeline import _cached_set, pose_is_right
    from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig

    if cache:
        data = _cached_set(cache, n, neg, seed)
    else:  # this slice alone, rendered as the bench renders it
        data = {"frames": [None] * lo, "cameras": [None] * lo, "altitude_m": [None] * lo,
                "positive": [None] * lo, "orientation_deg": [None] * lo,
                "width_m": [None] * lo}
        from ledgepose.synth.thermal import render_scene

        presets = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80")
        for i in range(lo, min(hi, n + neg)):
            sc = render_scene(seed + i, preset=presets[i % 3], negative=i >= n)
            data["frames"].append(sc.frame)
            data["cameras"].append(sc.camera.to_dict())
            data["altitude_m"].append(float(sc.altitude_m))
            data["positive"].append(sc.ledge is not None)
            data["orientation_deg"].append(np.nan if sc.ledge is None
                                           else float(sc.ledge.orientation_deg))
            data["width_m"].append(np.nan if sc.ledge is None else float(sc.ledge.width_m))
    est = LedgePoseEstimator.from_pretrained(runtime="onnx", threads=1,
                                             config=PipelineConfig(min_score=0.0))
    model = default_cross_section_model()
    rows = []
    for i in range(lo, min(hi, len(data["frames"]))):
        frame = data["frames"][i]
        cd = dict(data["cameras"][i])
        cd["dist"] = tuple(cd["dist"])
        cam = Camera(**cd)
        pose, dbg = est(frame, camera=cam, altitude_m=float(data["altitude_m"][i]),
                        return_debug=True)
        pos = bool(data["positive"][i])
        row = {"index": i, "positive": pos, "found": pose is not None, "ok": False,
               "score": -1.0, "xs": np.full(len(XS), np.nan)}
        if pose is not None:
            row["score"] = float(pose.score)
            if pos and pose.width_m is not None:
                row["ok"] = pose_is_right(pose.orientation_deg, pose.width_m,
                                          data["orientation_deg"][i], data["width_m"][i])
            c = dbg.chosen
            gd = dbg.geometry[c] if c is not None and c < len(dbg.geometry) else {}
            choice = dbg.pair_choice[c] if c is not None else None
            edges = None
            if choice == 0 or choice is None:
                edges = gd.get("edges_raw")
            elif choice - 1 < len(gd.get("alternatives", [])):
                edges = gd["alternatives"][choice - 1].get("edges_raw")
            info = gd.get("cross_section") or {}
            rs = np.sort(np.asarray(info.get("rule_scores", [np.nan, np.nan])))[::-1]
            if edges is not None:
                f = xs_features(frame, edges, model, float(pose.width_px))
                row["xs"] = np.array(f + [float(pose.width_px), float(rs[0]),
                                          float(rs[0] - rs[1]) if len(rs) > 1 else 5.0,
                                          float(choice if choice is not None else -1),
                                          float(len(dbg.refined)),
                                          float(dbg.refined[c].score) if c < len(dbg.refined)
                                          else np.nan])
        rows.append(row)
    return rows


if __name__ == "__main__":
    n, neg, seed, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    cache = sys.argv[5] if len(sys.argv) > 5 and sys.argv[5] != "-" else None
    workers = int(sys.argv[6]) if len(sys.argv) > 6 else 1
    t0 = time.time()
    from ledgepose.bench.pipeline import _cached_set

    if cache:
        _cached_set(cache, n, neg, seed, progress=True)  # render once (cached)
    step = 250
    jobs = [(n, neg, seed, cache, a, a + step) for a in range(0, n + neg, step)]
    if workers > 1:
        from ledgepose.workers import spawn_map

        parts = spawn_map(run, jobs, workers)
    else:
        parts = (run(*j) for j in jobs)
    rows = []
    for p in parts:
        rows += p
        print(f"  {len(rows)}/{n + neg} frames, {time.time() - t0:.0f} s", flush=True)
    np.savez(out, **{k: np.array([r[k] for r in rows]) for k in rows[0]},
             names=np.array(XS))
    print(f"{len(rows)} frames in {time.time() - t0:.0f} s -> {out}")
