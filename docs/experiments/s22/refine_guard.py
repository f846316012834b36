"""A guard on the sub-pixel refinement's turn: on the geometry bench's scenes the
refinement sometimes tilts an edge by degrees (a station fit pulled by an occluder or a
neighbouring band) where the merged LSD line had the angle right. Variants, each on the
bench's scenes (`ledgepose bench geometry`'s: true box, camera, altitude, no prior):
  shipped   as shipped before this session (no guard)
  pairT     a pair whose refined edge turned by more than T deg from its input line keeps
            its unrefined edges (the path `estimate` takes when the refinement fails)
  edgeT     only the edge that turned keeps its unrefined line
  pxD       a pair whose refined edge turned so far that its ends moved by more than D px
            across the line (half its length x the turn's sine) keeps its unrefined edges
            (short lines may turn more)
  (run with the package's own guard off: `refine_max_turn_deg=inf` for every variant)
Success = orientation error < 2 deg and width error < 10 %.

usage: python refine_guard.py N [SEED] [VARIANT ...]   (default: shipped pair0.5 pair1 pair2
       edge1)
"""

import importlib
import math
import sys

import cv2
import numpy as np
import torch

from ledgepose.synth.thermal import render_scene, scene_seed

est_mod = importlib.import_module("ledgepose.geometry.estimate")
_refine = est_mod.refine_edges


def _angle(lines):
    return torch.rad2deg(torch.atan2(lines[:, 3] - lines[:, 1], lines[:, 2] - lines[:, 0]))


def guarded(kind, max_deg):
    def refine_edges(image, lines, config=None, **kw):
        ref, det = _refine(image, lines, config, **kw)
        lines = torch.as_tensor(lines, dtype=ref.dtype)
        turn = (_angle(ref) - _angle(lines) + 90.0) % 180.0 - 90.0
        if kind == "px":
            half = 0.5 * torch.hypot(lines[:, 2] - lines[:, 0], lines[:, 3] - lines[:, 1])
            bad = half * torch.sin(torch.deg2rad(turn.abs())) > max_deg
        else:
            bad = turn.abs() > max_deg
        ref = ref.clone()
        if kind in ("pair", "px"):
            ref[bad] = float("nan")      # -> `_refined` keeps the pair's input edges
        else:
            ref[bad] = lines[bad]
        return ref, det
    return refine_edges


def main(n, seed=0, variants=("shipped", "pair0.5", "pair1", "pair2", "edge1")):
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    scenes = [render_scene(scene_seed(seed, i), negative=False) for i in range(n)]
    # the package's guard (refine_max_turn_deg, shipped since this session) off, so that
    # "shipped" is the stage before it and each variant replaces it
    cfg = est_mod.GeometryConfig(refine_max_turn_deg=math.inf)
    for v in variants:
        est_mod.refine_edges = _refine if v == "shipped" else \
            guarded(v[:2], float(v[2:])) if v.startswith("px") else guarded(v[:4], float(v[4:]))
        ok, eo_fail, ew = 0, 0, []
        for sc in scenes:
            t = sc.ledge
            p = est_mod.estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                                 config=cfg)
            if p is None:
                continue
            eo = abs((p.orientation_deg - t.orientation_deg + 90) % 180 - 90)
            w = abs(p.width_m - t.width_m) / t.width_m
            ok += eo < 2 and w < 0.1
            eo_fail += eo >= 2
            ew.append(w)
        print(f"{v:8s} success {100 * ok / n:.1f} % ({ok}), orientation >= 2 deg {eo_fail}, "
              f"width err median / p95 {100 * np.median(ew):.2f} / "
              f"{100 * np.percentile(ew, 95):.1f} %", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 0,
         *([tuple(sys.argv[3:])] if len(sys.argv) > 3 else []))
