"""Both edges' offsets of the geometry stage's pair on rendered scenes (true box), with the
shipped learned near-edge offset's features and a fine profile across the strip.

usage: python narrow_collect.py SEED N NARROW OUT.npz
NARROW 1: scenes with altitude 3-10 m and ledges 0.1-0.3 m wide (mostly narrow pairs, for
training); 0: the renderer's defaults (the geometry bench's kind of scene). Offsets are
along each edge's outward normal, from the refined edge before the learned offset
(`edges_crop`) to the true edge; `shipped_shift` is the shift the shipped model applied.
"""

from __future__ import annotations

import sys
import time

import numpy as np

#: the fine profile: every 0.25 px across the strip's middle line, positive toward the far edge
FINE_R = np.arange(-12.0, 12.0 + 1e-9, 0.25)
NAMES = ("x", "fine", "off_near", "off_far", "right", "ok_shipped", "shipped_shift", "w_est",
         "w_true", "d_or", "index")


def _offset(edge: np.ndarray, outward: np.ndarray, truth: np.ndarray) -> tuple[float, int]:
    """Signed distance along ``outward`` from ``edge``'s middle to the nearer true edge."""
    m = 0.5 * (edge[:2] + edge[2:])
    best = (np.inf, -1)
    for j in range(2):
        a, b = truth[j, :2], truth[j, 2:]
        d = (b - a) / max(float(np.linalg.norm(b - a)), 1e-12)
        n = np.array([-d[1], d[0]])
        den = float(outward @ n)
        if abs(den) > 1e-6:
            s = float((a - m) @ n) / den
            if abs(s) < abs(best[0]):
                best = (s, j)
    return best


def rows(seed: int, indices: list[int], narrow: bool) -> list[tuple]:
    from ledgepose.geometry import estimate
    from ledgepose.geometry.edge_offsets import _profiles, edge_offset_features

    from ledgepose.synth.thermal import SceneConfig, render_scene, scene_seed

    cfg = SceneConfig(altitude_range_m=(3.0, 10.0), width_range_m=(0.1, 0.3)) if narrow \
        else SceneConfig()
    out = []
    for i in indices:
        sc = render_scene(scene_seed(seed, i), cfg, negative=False)
        t = sc.ledge
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        if pose is None or dbg["nadir_crop"] is None or (
                sc.camera.has_distortion and not dbg["crop_undistorted"]):
            continue
        e = np.asarray(dbg["edges_crop"], np.float64)
        x, near, outward = edge_offset_features(dbg["crop_image"], e, dbg["nadir_crop"])
        truth = np.asarray(t.edges, np.float64) - np.tile(dbg["crop_origin"], 2)
        (o_near, j_near), (o_far, j_far) = (_offset(e[k], outward[k], truth)
                                            for k in (near, 1 - near))
        d_or = abs((pose.orientation_deg - t.orientation_deg + 90.0) % 180.0 - 90.0)
        right = bool(d_or < 2 and min(j_near, j_far) >= 0 and j_near != j_far
                     and max(abs(o_near), abs(o_far)) < 4)
        e1 = e[1] if np.dot(e[0, 2:] - e[0, :2], e[1, 2:] - e[1, :2]) >= 0 else e[1][[2, 3, 0, 1]]
        mid = 0.5 * (e[0] + e1)
        img = np.ascontiguousarray(dbg["crop_image"], np.float32)
        (fine,) = _profiles(img, [(mid, -outward[near], FINE_R)])
        tan = (e[0, 2:] - e[0, :2]) / np.linalg.norm(e[0, 2:] - e[0, :2])
        w_est = abs(float((0.5 * (e[0, :2] + e[0, 2:]) - 0.5 * (e1[:2] + e1[2:]))
                          @ np.array([-tan[1], tan[0]])))
        ok = bool(d_or < 2 and abs(pose.width_m - t.width_m) / t.width_m < 0.1)
        out.append((x, fine.astype(np.float32), o_near, o_far, right, ok,
                    float(dbg.get("edge_shift_px", 0.0)), w_est, float(t.width_px), d_or, i))
    return out


def main() -> None:
    seed, n, narrow, path = int(sys.argv[1]), int(sys.argv[2]), bool(int(sys.argv[3])), \
        sys.argv[4]
    got: list[tuple] = []
    t0 = time.time()
    for a in range(0, n, 50):
        got += rows(seed, list(range(a, min(a + 50, n))), narrow)
        print(f"{min(a + 50, n)}/{n} scenes, {len(got)} rows, {time.time() - t0:.0f} s",
              flush=True)
    np.savez(path, **{k: np.array(v) for k, v in zip(NAMES, zip(*got, strict=True),
                                                       strict=True)})


if __name__ == "__main__":
    main()
