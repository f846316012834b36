"""The geometry stage in the shipped detector's top box (the pipeline's geometry settings, one
pair), with and without the detector's angle prior, on the pipeline bench's kind of ledge
frames; first pairs right by the ledge's true width in pixels.

usage: python prior_probe.py SEED N   (900000 300: the bench's frames; 800000 300: tuning)
"""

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
rows = []
for i in range(n):
    sc = render_scene(seed + i, preset=_PRESETS_382[i % 3], negative=False)
    t = sc.ledge
    dets = est.detector(sc.frame)
    if not dets:
        rows.append((t.width_px, None, None))
        continue
    d = dets[0]
    def R(p, t=t):
        return bool(p is not None and pose_is_right(p.orientation_deg, p.width_m,
                                                   t.orientation_deg, t.width_m))
    kw = dict(camera=sc.camera, altitude_m=sc.altitude_m)
    rows.append((t.width_px,
                 R(estimate(sc.frame, d.box, config=pipe, prior_deg=d.angle_deg, **kw)),
                 R(estimate(sc.frame, d.box, config=pipe, **kw))))
w = np.array([r[0] for r in rows])
a = np.array([r[1] is True for r in rows])
b = np.array([r[2] is True for r in rows])
for lo, hi in [(0, 10), (10, 30), (30, 1e9), (0, 1e9)]:
    m = (w >= lo) & (w < hi)
    print(f"{lo}-{hi}: {m.sum()} frames, prior {a[m].sum()}, no prior {b[m].sum()}")
