"""Per pose of the geometry stage (true box, camera, altitude; rendered scenes): its errors,
the edge fit's endpoint sigmas, and the Jacobians of orientation and width with respect to
each endpoint's move along its edge's normal, so that noise models can be fitted offline
(`sigma_fit.py`).

usage: python sigma_collect.py N SEED OUT.npz
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
import torch
from ledgepose.geometry import estimate
from ledgepose.geometry.projection import _geometry, plane_normal

from ledgepose.synth.thermal import render_scene, scene_seed


def normal_jacobians(edges: np.ndarray, camera, alt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(2, 2)`` d orientation_deg / d n-move and d width_m / d n-move of each (edge, end)."""
    x = torch.tensor(np.asarray(edges, np.float64)[None], requires_grad=True)
    out = _geometry(x, camera, alt, plane_normal(None))
    jo, = torch.autograd.grad(out["orientation_deg"].sum(), x, retain_graph=True)
    jw, = torch.autograd.grad(out["width_m"].sum(), x)
    p = x.detach().reshape(2, 2, 2)
    d = p[:, 1] - p[:, 0]
    nrm = torch.stack([-d[:, 1], d[:, 0]], -1) / d.norm(dim=-1, keepdim=True)
    proj = [(j.reshape(2, 2, 2) * nrm[:, None]).sum(-1).numpy() for j in (jo, jw)]
    return proj[0], proj[1]


def main() -> None:
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    n, seed, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    rec: dict[str, list] = {k: [] for k in ("eo", "ew", "width_m", "width_px", "jo", "jw",
                                            "sig", "so", "sw", "length_px", "preset", "i")}
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        t = sc.ledge
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        if pose is None:
            continue
        jo, jw = normal_jacobians(np.array(pose.edges), sc.camera, sc.altitude_m)
        e = np.array(pose.edges)
        rec["eo"].append((pose.orientation_deg - t.orientation_deg + 90.0) % 180.0 - 90.0)
        rec["ew"].append(pose.width_m - t.width_m)
        rec["width_m"].append(t.width_m)
        rec["width_px"].append(t.width_px)
        rec["jo"].append(jo)
        rec["jw"].append(jw)
        rec["sig"].append(dbg["endpoint_sigma_px"])
        rec["so"].append(pose.sigma_orientation_deg)
        rec["sw"].append(pose.sigma_width_m)
        rec["length_px"].append(np.hypot(e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]))
        rec["preset"].append(sc.camera.name)
        rec["i"].append(i)
        if (i + 1) % 250 == 0:
            print(f"{i + 1} scenes", flush=True)
    np.savez(out, **{k: np.asarray(v) for k, v in rec.items()})


if __name__ == "__main__":
    main()
