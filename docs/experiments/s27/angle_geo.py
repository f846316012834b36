"""The geometry stage with the true box (as `ledgepose bench geometry`) by the ledge's angle
to the nearest image axis: success and the pair search's candidates.

usage: python angle_geo.py SEED N
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from ledgepose.geometry import estimate

from ledgepose.synth.thermal import render_scene, scene_seed


def main() -> None:
    torch.set_num_threads(1)
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    ang, ok, cands = [], [], []
    for k in range(n):
        sc = render_scene(scene_seed(seed, k), negative=False)
        led = sc.ledge
        pose, dbg = estimate(sc.frame, led.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        right = False
        if pose is not None:
            d = abs((pose.orientation_deg - led.orientation_deg + 90.0) % 180.0 - 90.0)
            right = d < 2.0 and abs(pose.width_m - led.width_m) / led.width_m < 0.10
        ok.append(right)
        ang.append(abs((led.orientation_deg + 45.0) % 90.0 - 45.0))
        cands.append(dbg["pair"].n_candidates if dbg["pair"] is not None else 0)
    ang, ok, cands = np.array(ang), np.array(ok), np.array(cands)
    for lo, hi in ((0, 5), (5, 15), (15, 25), (25, 35), (35, 46)):
        m = (ang >= lo) & (ang < hi)
        print(f"{lo:2d}-{hi:2d} deg: {m.sum():3d} scenes, success {ok[m].mean():.3f}, median "
              f"candidates {np.median(cands[m]):.0f}")


if __name__ == "__main__":
    main()
