"""The same errors against sigmas for the estimator's returned poses on a cached
pipeline-bench set (`ledgepose bench pipeline --cache`): the ledge frames, every pose the
verifier passes at its threshold, with the sigmas the poses carry.

usage: python sigma_pipeline.py CACHE.npz OUT.json
"""

from __future__ import annotations

import json
import os
import sys

os.environ.setdefault("LEDGEPOSE_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from ledgepose.batch import default_estimator  # noqa: E402
from ledgepose.camera import Camera  # noqa: E402


def main() -> None:
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    z = np.load(sys.argv[1], allow_pickle=False)
    meta = json.loads(str(z["meta"]))
    est = default_estimator(runtime="onnx", threads=1)
    rows = []
    for i, frame in enumerate(z["frames"]):
        if not meta["positive"][i]:
            continue
        cam = Camera(**meta["cameras"][i])
        pose = est(frame, camera=cam, altitude_m=meta["altitude_m"][i])
        if pose is None:
            continue
        eo = (pose.orientation_deg - meta["orientation_deg"][i] + 90.0) % 180.0 - 90.0
        wm = meta["width_m"][i]
        rows.append({"i": i, "eo": eo, "ew": pose.width_m - wm, "width_m": wm,
                     "width_px": pose.width_px, "so": pose.sigma_orientation_deg,
                     "sw": pose.sigma_width_m, "preset": cam.name,
                     "ok": bool(abs(eo) < 2 and abs(pose.width_m - wm) / wm < 0.1)})
    with open(sys.argv[2], "w") as f:
        json.dump(rows, f)
    ok = [r for r in rows if r["ok"]]
    for name, sel in [("right", ok), ("wrong", [r for r in rows if not r["ok"]])]:
        zw = np.abs([r["ew"] / r["sw"] for r in sel])
        zo = np.abs([r["eo"] / r["so"] for r in sel])
        print(f"{name}: {len(sel)} poses; width abs z < 1 / < 2 {np.mean(zw < 1):.1%} / "
              f"{np.mean(zw < 2):.1%}, median {np.median(zw):.2f}; orientation "
              f"{np.mean(zo < 1):.1%} / {np.mean(zo < 2):.1%}, median {np.median(zo):.2f}")


if __name__ == "__main__":
    main()
