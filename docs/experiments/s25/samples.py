"""The bundled sample frames through the shipped estimator with and without the
cross-section re-ranking: width (m) of each pose, and the truth.

usage: python docs/experiments/s25/samples.py
"""

import csv
import json
from dataclasses import replace
from importlib.resources import files

import ledgepose as lp
from ledgepose.pipeline import default_geometry_config


def main():
    d = files("ledgepose") / "samples"
    on = lp.LedgePoseEstimator.from_pretrained()
    off = lp.LedgePoseEstimator.from_pretrained(
        geometry_config=replace(default_geometry_config(), cross_section=False))
    cam = lp.Camera.from_file(str(d / "calib.yaml"))
    alts = {r[0]: float(r[1]) for r in csv.reader(open(d / "altitude.csv"))
            if r and not r[0].startswith("#") and r[0] != "file"}
    print("frame          with    without   truth (width m)")
    for i in range(8):
        name = f"frame_{i:02d}.png"
        frame = lp.read_frame(str(d / name))
        truth = json.load(open(d / f"frame_{i:02d}.json")).get("ledge") or {}
        a = alts.get(name)
        p1 = on(frame, camera=cam, altitude_m=a)
        p0 = off(frame, camera=cam, altitude_m=a)
        print(name, *(f"{p.width_m:8.3f}" if p is not None else "    none" for p in (p1, p0)),
              f"{truth['width_m']:8.3f}" if "width_m" in truth else "    none")


if __name__ == "__main__":
    main()
