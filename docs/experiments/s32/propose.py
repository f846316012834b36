"""The geometry stage with the cross-section network's own best pair proposed when it
beats the re-ranked first candidate by a margin (``GeometryConfig.cross_section_propose_margin``),
on the geometry bench's kind of scenes (true box, camera, altitude, no prior).

Runs at commit b1594f9 (the prototype, reverted in the next commit: the option is not in the
package). usage: python propose.py N SEED MARGIN [MARGIN ...]   ("off" for the shipped stage)
Prints success (orientation < 2 deg and width < 10 %) per margin, and the per-scene changes
against the first margin given.
"""

import sys
import time

import cv2
import numpy as np
import torch
from ledgepose.geometry import GeometryConfig, estimate

from ledgepose.synth.thermal import render_scene, scene_seed


def ok(pose, t):
    if pose is None:
        return False
    d = abs((pose.orientation_deg - t.orientation_deg + 90.0) % 180.0 - 90.0)
    return bool(d < 2 and abs(pose.width_m - t.width_m) / t.width_m < 0.1)


def main(n, seed, margins):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    cfgs = {m: GeometryConfig(cross_section_propose_margin=None if m == "off" else float(m))
            for m in margins}
    res = {m: [] for m in margins}
    props = {m: 0 for m in margins}
    ms = {m: [] for m in margins}
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        for m, cfg in cfgs.items():
            t0 = time.perf_counter()
            pose, dbg = estimate(sc.frame, sc.ledge.box, camera=sc.camera,
                                 altitude_m=sc.altitude_m, config=cfg, return_debug=True)
            ms[m].append(1e3 * (time.perf_counter() - t0))
            res[m].append(ok(pose, sc.ledge))
            pr = dbg.get("pair")
            props[m] += bool(pr is not None and pr.terms.get("xs_proposal"))
    base = np.array(res[margins[0]])
    print(f"{n} scenes of seed {seed}")
    print("| margin | success | proposed | gained / lost vs first | ms median |")
    print("|---|---|---|---|---|")
    for m in margins:
        r = np.array(res[m])
        print(f"| {m} | {100 * r.mean():.1f} % | {props[m]} | {(r & ~base).sum()} / "
              f"{(~r & base).sum()} | {np.median(ms[m]):.2f} |")


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3:])
