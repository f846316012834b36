"""The tracker fed back into the estimator: while a track is reported, the next frame's pair
search takes the track's width +- a factor K as its metric width range (instead of 0.08-0.6
m), so that it picks the band the track has seen. The pose verifier still reads its features
against the default range (its training distribution). Flights as `ledgepose bench track`
(`flight_plan`, the three Optris lenses in turn, empty sequences from seed + 50000);
right / wrong / none of the tracker's output over the ledge frames, and empty frames given a
ledge. K 0 is the open loop (the shipped bench's tracker row).

usage: python closed_loop.py SEED N_SEQ N_NEG K [K ...]
"""

from __future__ import annotations

import sys
from dataclasses import replace
from typing import Any

import numpy as np

PRESETS = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80")
_EST: dict[str, Any] = {}
_CTX: dict[str, Any] = {}


def _estimator():
    if "est" not in _EST:
        import ledgepose.verifier as V
        from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig

        est = LedgePoseEstimator.from_pretrained(runtime="onnx", threads=1,
                                                 config=PipelineConfig(min_score=0.0))
        _EST["est"], _EST["base"] = est, est.geometry_config
        orig = V.pose_features

        def features(det, pose, pair, width_range_px, *a, **k):
            return orig(det, pose, pair, _CTX.get("default_px", width_range_px), *a, **k)

        V.pose_features = features
    return _EST["est"]


def run(seed: int, frames: int, preset: str, negative: bool, k: float) -> list[tuple]:
    from ledgepose.geometry.search import pixel_width_range

    from ledgepose.bench.track import flight_plan
    from ledgepose.synth.thermal import render_scene
    from ledgepose.track import LedgeTracker

    est = _estimator()
    base = _EST["base"]
    plan = flight_plan(seed, frames, 4.0)
    tr, st, out = LedgeTracker(), None, []
    for t, a, y in zip(plan["t"], plan["altitude_m"], plan["yaw_deg"], strict=True):
        sc = render_scene(seed, preset=preset, negative=negative, altitude_m=a, yaw_deg=y,
                          width_m=plan["width_m"])
        lo, hi = pixel_width_range(sc.camera, sc.altitude_m, base.search.ledge_width_range_m)
        _CTX["default_px"] = (max(lo, 2.0), hi)
        if k > 0 and st is not None:
            w = st.width_m
            est.geometry_config = replace(base, search=replace(
                base.search, ledge_width_range_m=(w / k, w * k)))
        else:
            est.geometry_config = base
        pose = est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m)
        st = tr.update(t, pose)
        truth = None if sc.ledge is None else (sc.ledge.orientation_deg, sc.ledge.width_m)
        out.append((truth, None if st is None else (st.orientation_deg, st.width_m),
                    None if pose is None or pose.score < est.verifier.threshold
                    else (pose.orientation_deg, pose.width_m)))
    return out


def main() -> None:
    from ledgepose.bench.pipeline import pose_is_right
    from ledgepose.workers import spawn_map

    seed, n_seq, n_neg = (int(v) for v in sys.argv[1:4])
    print("| K | tracker: right / wrong / none; empty | estimator alone, same calls |")
    print("|---|---|---|")
    for k in map(float, sys.argv[4:]):
        jobs = [(seed + i, 40, PRESETS[i % 3], False, k) for i in range(n_seq)]
        jobs += [(seed + 50000 + i, 40, PRESETS[i % 3], True, k) for i in range(n_neg)]
        cells = []
        res = list(spawn_map(run, jobs, 2))
        for col in (1, 2):
            c = np.zeros(5)
            for seq in res:
                for f in seq:
                    o = f[col]
                    if f[0] is None:
                        c[3] += o is not None
                        c[4] += 1
                    elif o is None:
                        c[2] += 1
                    else:
                        c[0 if pose_is_right(o[0], o[1], f[0][0], f[0][1]) else 1] += 1
            n = c[:3].sum()
            cells.append(f"{100 * c[0] / n:.1f} / {100 * c[1] / n:.1f} / {100 * c[2] / n:.1f};"
                         f" {100 * c[3] / max(c[4], 1):.1f} %")
        print(f"| {k:g} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
