"""The geometry stage with true boxes at two LSD scales (the geometry bench's criterion and
scene mix, another seed): does the pipeline's coarser LSD help geometry's own default?

usage: python geo_scale.py N SEED
"""

import sys
from dataclasses import replace

import cv2
import numpy as np
import torch
from ledgepose.geometry import GeometryConfig, estimate

from ledgepose.bench.geometry import _errors
from ledgepose.synth.thermal import render_scene, scene_seed

torch.set_num_threads(1)
cv2.setNumThreads(1)
n, seed = int(sys.argv[1]), int(sys.argv[2])
base = GeometryConfig()
configs = {s: replace(base, segments=replace(base.segments, lsd_scale=s))
           for s in (0.8, 0.7, 0.6)}
ok = {s: [] for s in configs}
for i in range(n):
    sc = render_scene(scene_seed(seed, i), negative=False)
    for s, cfg in configs.items():
        pose = estimate(sc.frame, sc.ledge.box, camera=sc.camera, altitude_m=sc.altitude_m,
                        config=cfg)
        good = False
        if pose is not None:
            d, w, _ = _errors(pose, sc.ledge)
            good = d < 2.0 and w < 0.10
        ok[s].append(good)
    if (i + 1) % 100 == 0:
        print(f"{i + 1}/{n}", {s: int(np.sum(v)) for s, v in ok.items()}, flush=True)
for s, v in ok.items():
    print(f"lsd_scale {s}: {int(np.sum(v))} of {n} right ({100 * np.mean(v):.1f} %)")
