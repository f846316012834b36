"""``ledgepose bench track``: the ledge tracker (:mod:`ledgepose.track`) against the
estimator alone on rendered flight sequences.

A sequence is one building (one render seed) seen at ``--fps`` while the UAV descends from
6-9 m to 1.5-3 m and yaws at a steady rate of up to 10 deg/s (:func:`flight_plan`; the
ledge's width is drawn once per sequence, 0.1-0.5 m); the three 382x288 Optris lenses take
turns by sequence. Empty sequences (``--negatives``: the same flights over roofs without a
ledge, render seeds from ``seed + 50000``) count the frames where a row outputs a ledge
anyway. The shipped estimator (onnxruntime, one thread per process) is called on
every frame with the true camera and altitude and every pose returned
(``PipelineConfig(min_score=0)``), so both rows come from the same calls: the estimator
alone keeps the poses at its own threshold (the pose verifier's), the tracker folds in the
poses as :class:`ledgepose.track.TrackerConfig` says. Per frame the output is right
(orientation error < 2 deg and width error < 10 %, as in ``bench pipeline``), wrong, or
missing; for the tracker it is the reported track's state, measured that frame or
predicted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ledgepose.bench.pipeline import _PRESETS_382, pose_is_right

__all__ = ["flight_plan", "run_sequence", "run_bench", "score_rows", "format_table", "cli"]

PRESETS: tuple[str, ...] = _PRESETS_382  # the pipeline bench's 382x288 lenses
BENCH_SEED = 5300000

_EST: dict[str, Any] = {}


def flight_plan(seed: int, frames: int, fps: float = 4.0) -> dict[str, Any]:
    """Times ``t`` (s), altitudes ``altitude_m`` and ledge yaws ``yaw_deg`` of one
    sequence, and its ledge's ``width_m`` (deterministic by ``seed``)."""
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / float(fps)
    alt = np.linspace(rng.uniform(6.0, 9.0), rng.uniform(1.5, 3.0), frames)
    yaw = (rng.uniform(0.0, 180.0) + rng.uniform(-10.0, 10.0) * t) % 180.0
    return {"t": t.tolist(), "altitude_m": alt.tolist(), "yaw_deg": yaw.tolist(),
            "width_m": float(rng.uniform(0.1, 0.5))}


def _estimator() -> Any:
    if "est" not in _EST:
        from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig

        _EST["est"] = LedgePoseEstimator.from_pretrained(
            runtime="onnx", threads=1, config=PipelineConfig(min_score=0.0))
    return _EST["est"]


NEGATIVE_SEED_OFFSET = 50000  # empty sequences' render seeds start here past the bench seed


def run_sequence(seed: int, frames: int, fps: float, preset: str, negative: bool = False
                 ) -> dict[str, Any]:
    """Render one sequence and run the estimator on it: the plan, and per frame the truth
    (``None`` on an empty sequence, ``negative``) and the best pose (every pose returned), as
    JSON-ready dicts."""
    from ledgepose.synth.thermal import render_scene

    est = _estimator()
    plan = flight_plan(seed, frames, fps)
    rows = []
    for t, a, y in zip(plan["t"], plan["altitude_m"], plan["yaw_deg"], strict=True):
        sc = render_scene(seed, preset=preset, negative=negative, altitude_m=a, yaw_deg=y,
                          width_m=plan["width_m"])
        pose = est(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m)
        rows.append({"t": t, "truth": None if sc.ledge is None else sc.ledge.to_dict(),
                     "pose": None if pose is None else pose.to_dict()})
    return {"seed": seed, "preset": preset, "negative": bool(negative), **plan, "frames": rows,
            "threshold": float(getattr(est.verifier, "threshold", 0.5))}


def _pose(d: dict[str, Any] | None) -> Any:
    from ledgepose.types import LedgePose

    return None if d is None else LedgePose.from_dict(d)


def _judge(orient: float | None, width: float | None, truth: dict[str, Any]
           ) -> tuple[str, float, float]:
    if orient is None or width is None:
        return "none", float("nan"), float("nan")
    d = abs(orient - truth["orientation_deg"]) % 180.0
    e_o, e_w = min(d, 180.0 - d), abs(width / truth["width_m"] - 1.0)
    right = pose_is_right(orient, width, truth["orientation_deg"], truth["width_m"])
    return ("right" if right else "wrong"), e_o, e_w


def score_rows(seqs: list[dict[str, Any]], configs: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per row (``None``: the estimator alone at its threshold; else a
    :class:`~ledgepose.track.TrackerConfig`) the shares of ledge frames right / wrong / none,
    the share of empty sequences' frames with an output (``false_on_empty``, ``None``
    without empty sequences), the
    share of sequences right in at least half their frames, the right outputs' median
    orientation, width and centre errors, and the share of the right outputs whose width error lies
    within their 1-sigma (``sigma_width_m``); for tracker rows also the tracker's median
    time per update, microseconds (``us_per_update``: wall time of each sequence's
    :func:`~ledgepose.track.track_poses` over its frames, one thread)."""
    from ledgepose.track import track_poses

    seq_poses = [[_pose(f["pose"]) for f in s["frames"]] for s in seqs]  # parsed once
    out = {}
    for name, cfg in configs.items():
        counts = {"right": 0, "wrong": 0, "none": 0}
        per_seq, e_o, e_w, e_c, cover, us = [], [], [], [], [], []
        empty = [0, 0]  # frames of empty sequences with an output, all their frames
        for s, poses in zip(seqs, seq_poses, strict=True):
            if cfg is None:
                thr = s["threshold"]
                outs = [(p.orientation_deg, p.width_m, p.sigma_width_m, p.center_m)
                        if p is not None and p.score >= thr else (None, None, None, None)
                        for p in poses]
            else:
                t0 = time.perf_counter()
                states = track_poses(s["t"], poses, cfg)
                us.append(1e6 * (time.perf_counter() - t0) / max(len(poses), 1))
                outs = [(st.orientation_deg, st.width_m, st.sigma_width_m, st.center_m)
                        if st is not None else (None, None, None, None) for st in states]
            if s.get("negative"):
                empty[0] += sum(o is not None for o, _, _, _ in outs)
                empty[1] += len(outs)
                continue
            right = 0
            for (o, w, sw, c), f in zip(outs, s["frames"], strict=True):
                verdict, eo, ew = _judge(o, w, f["truth"])
                counts[verdict] += 1
                if verdict == "right":
                    right += 1
                    e_o.append(eo)
                    e_w.append(ew)
                    e_c.append(float(np.linalg.norm(np.subtract(c, f["truth"]["center_m"]))))
                    if sw:
                        cover.append(abs(w - f["truth"]["width_m"]) <= sw)
            per_seq.append(right / max(len(s["frames"]), 1))
        n = sum(counts.values())
        out[name] = {**{k: v / max(n, 1) for k, v in counts.items()}, "frames": n,
                     "false_on_empty": empty[0] / empty[1] if empty[1] else None,
                     "empty_frames": empty[1],
                     "sequences_half_right": (float(np.mean(np.asarray(per_seq) >= 0.5))
                                              if per_seq else None),
                     "orientation_err_median_deg": float(np.median(e_o)) if e_o else None,
                     "width_err_median": float(np.median(e_w)) if e_w else None,
                     "center_err_median_m": float(np.median(e_c)) if e_c else None,
                     "width_within_1_sigma": float(np.mean(cover)) if cover else None,
                     "us_per_update": float(np.median(us)) if us else None}
    return out


def run_bench(n_seq: int = 40, frames: int = 40, fps: float = 4.0, seed: int = BENCH_SEED,
              workers: int = 2, log: Any = None, presets: tuple[str, ...] = PRESETS,
              negatives: int = 0) -> dict[str, Any]:
    """Render and run ``n_seq`` sequences (``seed + k``, the ``presets`` in turn) and
    ``negatives`` empty ones (``seed + 50000 + k``) in ``workers`` processes, then score the
    rows; returns the JSON-ready report (sequences included)."""
    from ledgepose.track import TrackerConfig
    from ledgepose.workers import spawn_map

    jobs = [(seed + k, frames, fps, presets[k % len(presets)]) for k in range(n_seq)]
    jobs += [(seed + NEGATIVE_SEED_OFFSET + k, frames, fps, presets[k % len(presets)], True)
             for k in range(negatives)]
    t0 = time.perf_counter()
    seqs = []
    results = (spawn_map(run_sequence, jobs, workers) if workers > 1
               else (run_sequence(*j) for j in jobs))
    for k, s in enumerate(results):
        seqs.append(s)
        if log:
            log(f"sequence {k + 1}/{len(jobs)}: {time.perf_counter() - t0:.0f} s")
    rows = {"estimator alone (its threshold)": None,
            "tracker (defaults)": TrackerConfig(),
            "tracker over every pose (min_score 0)": TrackerConfig(min_score=0.0)}
    return {"sequences": n_seq, "negatives": negatives, "frames_per_sequence": frames,
            "fps": fps, "seed": seed,
            "presets": list(presets),
            "seconds": time.perf_counter() - t0, "rows": score_rows(seqs, rows),
            "data": seqs}


def format_table(rep: dict[str, Any]) -> str:
    """The report's rows as a markdown table."""
    def pct(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f} %"

    neg = rep.get("negatives", 0)
    lines = [f"{rep['sequences']} sequences{f' and {neg} empty ones' if neg else ''} x "
             f"{rep['frames_per_sequence']} frames at "
             f"{rep['fps']:g} frames/s (seed {rep['seed']}; "
             f"{', '.join(rep.get('presets', PRESETS))})", "",
             "| | frames right | wrong | none | empty sequences' frames with a ledge | "
             "sequences right in >= half their frames | "
             "right outputs: orientation err median (deg) / width err median / centre err "
             "median (m) / width within 1 sigma | tracker us / frame |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in rep["rows"].items():
        us = "-" if r.get("us_per_update") is None else f"{r['us_per_update']:.0f}"
        ce = "-" if r.get("center_err_median_m") is None else f"{r['center_err_median_m']:.3f}"
        eo = "-" if r["orientation_err_median_deg"] is None \
            else f"{r['orientation_err_median_deg']:.3f}"
        lines.append(f"| {name} | {pct(r['right'])} | {pct(r['wrong'])} | {pct(r['none'])} | "
                     f"{pct(r.get('false_on_empty'))} | "
                     f"{pct(r['sequences_half_right'])} | {eo} / {pct(r['width_err_median'])}"
                     f" / {ce} / {pct(r['width_within_1_sigma'])} | "
                     f"{us} |")
    return "\n".join(lines)


def cli(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="ledgepose bench track", description=__doc__.split(
        "\n\n")[0].replace("``", "'"))
    ap.add_argument("--sequences", type=int, default=40, help="flight sequences (default 40)")
    ap.add_argument("--frames", type=int, default=40, help="frames per sequence (default 40)")
    ap.add_argument("--fps", type=float, default=4.0, help="frame rate (default 4)")
    ap.add_argument("--seed", type=int, default=BENCH_SEED,
                    help=f"first sequence's render seed (default {BENCH_SEED})")
    ap.add_argument("--preset", action="append", metavar="NAME",
                    help="camera preset of the sequences (repeat for several, used in turn; "
                         "default the three 382x288 Optris lenses)")
    ap.add_argument("--negatives", type=int, default=20,
                    help="empty sequences, the same flights over roofs without a ledge "
                         "(default 20)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--json", type=Path, default=None, help="write the report here")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    a = ap.parse_args(argv)
    for key in ("sequences", "frames", "workers"):
        if getattr(a, key) < 1:
            ap.error(f"--{key} must be >= 1, got {getattr(a, key)}")
    if a.negatives < 0:
        ap.error(f"--negatives must be >= 0, got {a.negatives}")
    if not a.fps > 0:
        ap.error(f"--fps must be > 0, got {a.fps}")
    from ledgepose.camera import Camera

    presets = tuple(a.preset or PRESETS)
    for name in presets:
        if name not in Camera.presets():
            ap.error(f"--preset {name!r} is not a camera preset ({', '.join(Camera.presets())})")
    rep = run_bench(a.sequences, a.frames, a.fps, a.seed, a.workers,
                    log=None if a.quiet else (lambda m: print(m, file=sys.stderr)),
                    presets=presets, negatives=a.negatives)
    print(format_table(rep))
    if a.json:
        a.json.write_text(json.dumps(rep))
        print(f"written: {a.json}")
    return 0
