"""How honest are a pose's uncertainties? On the geometry bench's kind of scenes (true box,
camera, altitude, as `ledgepose bench geometry`), each pose's errors against its own
1-sigma: z_w = (width_m - true) / sigma_width_m and z_o = orientation error / sigma_orientation_deg.
For a calibrated Gaussian, |z| < 1 in 68.3 % and < 2 in 95.4 % of poses.

usage: python sigma_cal.py N SEED OUT.json
"""

from __future__ import annotations

import json
import sys

import cv2
import numpy as np
import torch
from ledgepose.geometry import estimate

from ledgepose.synth.thermal import render_scene, scene_seed


def signed_adiff(a: float, b: float) -> float:
    return float((a - b + 90.0) % 180.0 - 90.0)


def collect(n: int, seed: int) -> list[dict]:
    rows = []
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        t = sc.ledge
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             return_debug=True)
        if pose is None:
            continue
        eo = signed_adiff(pose.orientation_deg, t.orientation_deg)
        ew = pose.width_m - t.width_m
        rows.append({"i": i, "eo": eo, "ew": ew, "width_m": t.width_m, "width_px": t.width_px,
                     "so": pose.sigma_orientation_deg, "sw": pose.sigma_width_m,
                     "ok": bool(abs(eo) < 2 and abs(ew) / t.width_m < 0.1),
                     "preset": sc.camera.name, "alt": sc.altitude_m,
                     "length_px": float(np.mean([np.hypot(e[2] - e[0], e[3] - e[1])
                                                 for e in pose.edges]))})
        if (i + 1) % 100 == 0:
            print(f"{i + 1} scenes", flush=True)
    return rows


def table(rows: list[dict]) -> None:
    def line(name: str, sel: list[dict]) -> None:
        if not sel:
            return
        zw = np.abs([r["ew"] / r["sw"] for r in sel])
        zo = np.abs([r["eo"] / r["so"] for r in sel])
        print(f"| {name} | {len(sel)} | {np.mean(zw < 1):.1%} / {np.mean(zw < 2):.1%} | "
              f"{np.median(zw):.2f} | {np.mean(zo < 1):.1%} / {np.mean(zo < 2):.1%} | "
              f"{np.median(zo):.2f} | {np.median([r['sw'] / r['width_m'] for r in sel]):.2%} | "
              f"{np.median([r['so'] for r in sel]):.3f} |")

    print("| poses | n | width: abs z < 1 / < 2 | median abs z | orientation: abs z < 1 / < 2 "
          "| median abs z | median sigma_w / width | median sigma_o deg |")
    print("|---|---|---|---|---|---|---|---|")
    line("all", rows)
    line("right (success)", [r for r in rows if r["ok"]])
    line("wrong", [r for r in rows if not r["ok"]])
    for lo, hi in [(0, 8), (8, 16), (16, 32), (32, 1e9)]:
        line(f"right, {lo}-{hi if hi < 1e9 else ''} px wide",
             [r for r in rows if r["ok"] and lo <= r["width_px"] < hi])


def main() -> None:
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    n, seed, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    rows = collect(n, seed)
    with open(out, "w") as f:
        json.dump(rows, f)
    table(rows)


if __name__ == "__main__":
    main()
