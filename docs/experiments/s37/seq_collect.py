"""Rendered flight sequences through the shipped estimator, every pose returned, for the
ledge tracker's design and bench: each sequence one building (one render seed) seen at 4
frames/s while the UAV descends and yaws.

usage: python seq_collect.py SEED N_SEQ FRAMES OUT.json   (e.g. 5100000 40 40 seq.json)
"""

from __future__ import annotations

import json
import sys

import numpy as np

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig
from ledgepose.synth.thermal import render_scene

_PRESETS = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80")


def sequence_plan(seed: int, frames: int, fps: float = 4.0) -> dict:
    """Altitudes, ledge yaws and times of one sequence (deterministic by ``seed``)."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    alt = np.linspace(rng.uniform(6.0, 9.0), rng.uniform(1.5, 3.0), frames)
    yaw = (rng.uniform(0.0, 180.0) + rng.uniform(-10.0, 10.0) * t) % 180.0
    return {"t": t.tolist(), "altitude_m": alt.tolist(), "yaw_deg": yaw.tolist(),
            "width_m": float(rng.uniform(0.1, 0.5))}


def main() -> None:
    seed, n_seq, frames, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    est = LedgePoseEstimator.from_pretrained(runtime="onnx", threads=1,
                                             config=PipelineConfig(min_score=0.0))
    seqs = []
    for k in range(n_seq):
        plan = sequence_plan(seed + k, frames)
        rows = []
        for t, a, y in zip(plan["t"], plan["altitude_m"], plan["yaw_deg"], strict=True):
            sc = render_scene(seed + k, preset=_PRESETS[k % 3], negative=False, altitude_m=a,
                              yaw_deg=y, width_m=plan["width_m"])
            pose = est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m)
            rows.append({"t": t, "truth": sc.ledge.to_dict(),
                         "pose": None if pose is None else pose.to_dict()})
        seqs.append({"seed": seed + k, "preset": _PRESETS[k % 3], **plan, "frames": rows})
        print(f"sequence {k + 1}/{n_seq}", flush=True)
    with open(out, "w") as f:
        json.dump(seqs, f)


if __name__ == "__main__":
    main()
