"""Where the pipeline loses ledge frames: the shipped detector's top box against the truth,
the geometry stage in the true box and in the detector's box under a few settings, the
pipeline with every pose returned (with LOOKS boxes searched), by the ledge's angle to the
nearest image axis, and how many boxes each frame searched.

usage: python breakdown.py SEED N [LOOKS]   (the pipeline bench's ledge frames of SEED;
LOOKS 3: the estimator until this session)
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import torch
from ledgepose.geometry import GeometryConfig, estimate

from ledgepose.batch import default_estimator, with_overrides
from ledgepose.bench.pipeline import _PRESETS_382, pose_is_right
from ledgepose.pipeline import PipelineConfig, default_geometry_config
from ledgepose.synth.thermal import render_scene


def iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - ix * iy
    return ix * iy / u if u > 0 else 0.0


def settings() -> dict[str, GeometryConfig]:
    base = replace(default_geometry_config(), alternatives=3)
    tight = replace(GeometryConfig(), alternatives=3)
    return {"pipeline's": base, "true boxes'": tight,
            "LSD at 0.8": replace(base, segments=replace(base.segments, lsd_scale=0.8)),
            "margin 10 % / 10 px": replace(base, crop_margin_frac=0.1, crop_margin_px=10.0),
            "tight-box factor of true boxes": replace(base, search=replace(
                base.search, fit_sigma_px=tight.search.fit_sigma_px,
                fit_sigma_frac=tight.search.fit_sigma_frac))}


def main() -> None:
    torch.set_num_threads(1)
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    looks = int(sys.argv[3]) if len(sys.argv) > 3 else PipelineConfig().max_candidates
    est = with_overrides(default_estimator(runtime="onnx", threads=1), 0.0)
    est.config = replace(est.config, max_candidates=looks)
    cfgs = settings()
    rows = []
    for i in range(n):
        sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
        led = sc.ledge

        def ok(p, led=led) -> bool:
            return p is not None and pose_is_right(p.orientation_deg, p.width_m,
                                                   led.orientation_deg, led.width_m)

        kw = {"camera": sc.camera, "altitude_m": sc.altitude_m}
        pose, dbg = est(sc.frame, return_debug=True, **kw)
        dets = dbg.detections
        row = {"pipeline": ok(pose), "looks": len(dbg.geometry), "chosen": dbg.chosen,
               "true_box": ok(estimate(sc.frame, led.box, **kw)),
               "top_iou": iou(dets[0].box, led.box) if dets else 0.0,
               "angle": float(abs((led.orientation_deg + 45.0) % 90.0 - 45.0))}
        if row["top_iou"] >= 0.5:
            d = dets[0]
            row["no_prior"] = ok(estimate(sc.frame, d.box, config=cfgs["true boxes'"], **kw))
            for name, cfg in cfgs.items():
                p, g = estimate(sc.frame, d.box, prior_deg=d.angle_deg, config=cfg,
                                return_debug=True, **kw)
                row[name] = (ok(p), ok(p) or any(ok(a["pose"]) for a in g["alternatives"]))
        rows.append(row)
    good = [r for r in rows if r["top_iou"] >= 0.5]
    print(f"{n} ledge frames, {looks} boxes searched: a right pose (every pose returned) "
          f"{sum(r['pipeline'] for r in rows)}; the stage in the true box right in "
          f"{sum(r['true_box'] for r in rows)}")
    print(f"top box IoU >= 0.5: {len(good)} frames; true box {sum(r['true_box'] for r in good)}"
          f", pipeline {sum(r['pipeline'] for r in good)}; in the top box (its angle prior, "
          f"first pair / any of three right):")
    for name in cfgs:
        print(f"  {name} settings: {sum(r[name][0] for r in good)} / "
              f"{sum(r[name][1] for r in good)}")
    print(f"  true boxes' settings without the angle prior: "
          f"{sum(r['no_prior'] for r in good)} first pairs right")
    counts = np.bincount([r["looks"] for r in rows], minlength=4)
    later = sum(r["looks"] - 1 for r in rows if r["looks"] > 1)
    chosen = [r for r in rows if r["chosen"] not in (0, None)]
    print(f"boxes searched per frame (0, 1, 2, 3): {counts.tolist()}; of the {later} later "
          f"looks {len(chosen)} gave the returned pose, {sum(r['pipeline'] for r in chosen)} "
          f"of them right")
    ang = np.array([r["angle"] for r in rows])
    for lo, hi in ((0, 2), (2, 5), (5, 10), (10, 15), (15, 30), (30, 46)):
        m = (ang >= lo) & (ang < hi)
        right = sum(r["pipeline"] for r, k in zip(rows, m, strict=True) if k)
        print(f"  ledge {lo}-{hi} deg from an image axis: {int(m.sum())} frames, "
              f"{right} right")


if __name__ == "__main__":
    main()
