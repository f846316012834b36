"""The geometry stage in the shipped detector's top box (the pipeline's geometry settings, one
pair, the detector's angle prior) under variants of its settings; first pairs right by the
ledge's true width in pixels. WHAT=xs: the cross-section re-ranking as shipped, without its
learned rule, and off; WHAT=fit: the tight-box factor's sigma (pixels + fraction of the box
diagonal) at 8 + 4 %, 12 + 6 %, 20 + 10 % (shipped), 30 + 15 % and off.

usage: [WHAT=xs|fit] python xs_probe.py SEED N   (900000 300: the pipeline bench's frames)
"""

import os
import sys
from dataclasses import replace

import numpy as np
from ledgepose.geometry import estimate

from ledgepose.bench.pipeline import _PRESETS_382, pose_is_right
from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig, default_geometry_config
from ledgepose.synth.thermal import render_scene

seed, n = int(sys.argv[1]), int(sys.argv[2])
est = LedgePoseEstimator.from_pretrained(runtime="onnx", threads=1,
                                         config=PipelineConfig(min_score=0.0))
pipe = replace(default_geometry_config(), alternatives=1)
if os.environ.get("WHAT", "xs") == "xs":
    cfgs = {"shipped": pipe, "no rule": replace(pipe, cross_section_rule=False),
            "no re-ranking": replace(pipe, cross_section=False)}
else:
    cfgs = {f"fit {px:g}+{frac:.0%}": replace(pipe, search=replace(
        pipe.search, fit_sigma_px=px, fit_sigma_frac=frac))
        for px, frac in ((8, 0.04), (12, 0.06), (20, 0.10), (30, 0.15))}
    cfgs["no box fit"] = replace(pipe, box_fit=False)
rows = []
for i in range(n):
    sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
    t = sc.ledge
    dets = est.detector(sc.frame)
    row = {"w": t.width_px}
    for name, cfg in cfgs.items():
        p = estimate(sc.frame, dets[0].box, camera=sc.camera, altitude_m=sc.altitude_m,
                     config=cfg, prior_deg=dets[0].angle_deg) if dets else None
        row[name] = bool(p is not None and pose_is_right(p.orientation_deg, p.width_m,
                                                         t.orientation_deg, t.width_m))
    rows.append(row)
w = np.array([r["w"] for r in rows])
for lo, hi in [(0, 10), (10, 30), (30, 1e9), (0, 1e9)]:
    m = (w >= lo) & (w < hi)
    print(f"{lo}-{hi:g} px: {m.sum()} frames; " + ", ".join(
        f"{k} {sum(r[k] for r, mm in zip(rows, m, strict=True) if mm)}" for k in cfgs))
