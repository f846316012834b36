"""``ledgepose bench pipeline``: the estimator end to end on rendered frames (382x288 by default).

One run renders ``--n`` ledge frames and ``--negatives`` frames without a ledge (fixed seeds,
the same frames for every runtime; the three 382x288 Optris lenses in turn, or the
``--preset`` cameras given, of one frame size), then, for onnxruntime, onnxruntime on the
INT8 model and torch eager in turn, in a fresh process each (so peak RSS is per runtime)
with ``--threads`` threads (default 2 = this machine's cores):

- frames/s (frames / sum of per-frame latencies, one frame at a time, as on the UAV), p50 and
  p99 latency (ms), peak RSS (MiB), mean ms per stage (``LedgePoseEstimator.last_timings``);
- success rate on the ledge frames: a pose with orientation error < 2 deg and width error
  < 10 % (metric, with the true camera and altitude); wrong poses on the ledge frames (a
  pose returned that misses that criterion); false poses on the negatives (any pose);
- how honest the poses' sigmas are: the share of the right poses whose width error and
  orientation error lie within their own ``sigma_width_m`` and ``sigma_orientation_deg``
  (68 % for a calibrated Gaussian).

Latency is from a frame in memory (uint16 counts) to the pose; file decoding is not in it.
CPU ms per frame (all threads of the process) and the load average before and after are
recorded too: wall-clock numbers on a machine shared with other jobs are only upper bounds.
Prints a table and writes JSON (``--out``). ``--cache F.npz`` keeps the rendered set between
runs (rendering takes about a second a frame).

To re-tune a score threshold: ``--min-score 0`` returns every pose, and a second table gives
success, wrong and false poses at the ``--sweep`` thresholds. ``--without camera`` (or
``altitude``) calls the estimator without the frame's camera (or altitude), so that no
verifier scores the poses; each pose is then judged by back-projecting its edges through
the true camera and altitude (the same criterion). ``ledgepose.pipeline.UNVERIFIED_MIN_SCORE``
was chosen so.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import platform
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ledgepose.types import RUNTIMES

__all__ = ["cli", "render_bench_set", "check_presets", "measure", "peak_rss_mib",
           "pose_is_right", "summarize", "format_table", "format_sweep"]

_PRESETS_382 = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80")
_ORIENT_TOL_DEG = 2.0
_WIDTH_TOL = 0.10


def check_presets(presets: Sequence[str]) -> tuple[str, ...]:
    """``presets`` as a tuple after checking them: known camera presets (``Camera.presets()``)
    of one frame size, at least one; ``ValueError`` naming the offender otherwise."""
    from ledgepose.camera import Camera

    presets = tuple(presets)
    if not presets:
        raise ValueError("presets must name at least one camera preset")
    unknown = [p for p in presets if p not in Camera.presets()]
    if unknown:
        raise ValueError(f"unknown camera preset(s) {unknown}; known: {list(Camera.presets())}")
    sizes = {(Camera.preset(p).width, Camera.preset(p).height) for p in presets}
    if len(sizes) > 1:
        raise ValueError(f"presets {list(presets)} have frames of different sizes "
                         f"{sorted(sizes)}; bench one size at a time")
    return presets


def render_bench_set(n: int, negatives: int, seed: int, progress: bool = False,
                     presets: Sequence[str] = _PRESETS_382) -> dict[str, Any]:
    """Rendered frames and their truth: ``frames (N, H, W) uint16`` (frame ``i`` from camera
    preset ``presets[i % len(presets)]``, one frame size; default the three 382x288 Optris
    lenses), per-frame camera dicts, altitudes, true orientation/width (NaN for negatives)
    and a positive mask (``progress``: a bar on stderr)."""
    from tqdm import tqdm

    from ledgepose.synth.thermal import render_scene

    presets = check_presets(presets)
    frames, cams, alts, orient, width, pos = [], [], [], [], [], []
    for i in tqdm(range(n + negatives), desc="rendering frames", unit="frame", file=sys.stderr,
                  disable=not progress, leave=False, mininterval=2.0):
        negative = i >= n
        scene = render_scene(seed + i, preset=presets[i % len(presets)], negative=negative)
        frames.append(scene.frame)
        cams.append(scene.camera.to_dict())
        alts.append(float(scene.altitude_m))
        led = scene.ledge
        orient.append(math.nan if led is None else float(led.orientation_deg))
        width.append(math.nan if led is None else float(led.width_m))
        pos.append(led is not None)
    return {"frames": np.stack(frames), "cameras": cams, "altitude_m": np.array(alts),
            "orientation_deg": np.array(orient), "width_m": np.array(width),
            "positive": np.array(pos)}


def _cached_set(cache: str | None, n: int, negatives: int, seed: int,
                progress: bool = False, presets: Sequence[str] = _PRESETS_382
                ) -> dict[str, Any]:
    """:func:`render_bench_set`, read from / written to ``cache`` when given."""
    key = f"{n}-{negatives}-{seed}"
    if tuple(presets) != _PRESETS_382:  # the default's key as before, so old caches stay good
        key += "-" + ",".join(presets)
    if cache and Path(cache).is_file():
        with np.load(cache, allow_pickle=False) as z:
            if str(z["key"]) == key:
                meta = json.loads(str(z["meta"]))
                return {"frames": z["frames"], **{k: np.asarray(v) if k != "cameras" else v
                                                  for k, v in meta.items()}}
    data = render_bench_set(n, negatives, seed, progress, presets)
    if cache:
        meta = {k: (v if k == "cameras" else np.asarray(v).tolist())
                for k, v in data.items() if k != "frames"}
        np.savez(cache, frames=data["frames"], key=key, meta=json.dumps(meta))
    return data


def peak_rss_mib() -> float:
    """This process's own peak resident set (MiB).

    On Linux ``VmHWM`` of ``/proc/self/status``, the high-water mark of this process's
    memory since it started its program: ``getrusage``'s ``ru_maxrss`` of a process started
    by fork + exec (a ``spawn`` worker) is at least its parent's resident set at the fork,
    which the kernel carries across exec: while the parent, holding the rendered frames, was
    the larger, every worker reported the parent's figure (537 MiB on every row for 600
    frames of 382x288, until the twenty-ninth session). Elsewhere ``ru_maxrss`` (bytes on
    macOS, KiB else)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024.0


def _write_frames(frames: np.ndarray, folder: str) -> None:
    """One ``NNNNNN.npy`` per frame in ``folder``, for :func:`_child` to read one at a time."""
    os.makedirs(folder, exist_ok=True)
    for i, f in enumerate(frames):
        np.save(os.path.join(folder, f"{i:06d}.npy"), f)


def _child(runtime: str, frames_dir: str, meta: str, threads: int, warmup: int,
           factory: str | None, shard: tuple[int, int] = (0, 1), without: str | None = None,
           min_score: float | None = None) -> dict[str, Any]:
    """Runs in a fresh process: load the estimator, time every frame of its shard (frames
    ``k, k + P, ...`` of ``shard = (k, P)``, on cores ``k * threads ...``), report.
    Frames are read from ``frames_dir`` (:func:`_write_frames`) one at a time, untimed, so
    that the peak RSS is the estimator's with one frame, not the whole set's (it was, until
    the twenty-eighth session); the peak is :func:`peak_rss_mib`'s, this process's own.
    ``without``: ``"camera"`` or ``"altitude"`` is withheld from the estimator (the pose
    is then back-projected with the true one, untimed); ``min_score``: the estimator's
    ``config.min_score`` is set to it."""
    os.environ["LEDGEPOSE_THREADS"] = str(threads)
    k, n_shards = shard
    from ledgepose.workers import pin_to_cores

    pin_to_cores(k, threads)  # "2 cores"
    import cv2
    import torch

    from ledgepose.camera import Camera

    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    info = json.loads(Path(meta).read_text())

    def frame_at(i: int) -> np.ndarray:
        return np.load(os.path.join(frames_dir, f"{i:06d}.npy"))

    cams = [Camera(**c) for c in info["cameras"]]
    t0 = time.perf_counter()
    from ledgepose.batch import with_overrides

    est = with_overrides(_make_estimator(runtime, threads, factory), min_score)
    load_s = time.perf_counter() - t0

    def given(i: int) -> dict[str, Any]:
        if without == "camera":
            return {}
        if without == "altitude":
            return {"camera": cams[i]}
        return {"camera": cams[i], "altitude_m": info["altitude_m"][i]}

    n_frames = len(info["altitude_m"])
    for i in range(min(warmup, n_frames)):
        est(frame_at(i), **given(i))
    lat, cpu, stages, poses = [], [], [], []
    mine = list(range(k, n_frames, n_shards))
    read_s = 0.0
    t_loop = time.perf_counter()
    for i in mine:
        t = time.perf_counter()
        frame = frame_at(i)
        read_s += time.perf_counter() - t  # not the estimator's time: left out of loop_s
        c, t = time.process_time(), time.perf_counter()
        pose = est(frame, **given(i))
        lat.append(1e3 * (time.perf_counter() - t))
        cpu.append(1e3 * (time.process_time() - c))
        stages.append(dict(est.last_timings))
        if pose is not None and without is not None:
            pose = _back_projected(pose, cams[i], info["altitude_m"][i], without)
        poses.append(None if pose is None else [pose.orientation_deg, pose.width_m, pose.score,
                                                pose.sigma_orientation_deg, pose.sigma_width_m])
    loop_s = time.perf_counter() - t_loop - read_s
    keys = sorted({key for st in stages for key in st})
    return {"runtime": runtime, "latency_ms": lat, "cpu_ms": cpu, "poses": poses,
            "load_s": load_s, "indices": mine, "loop_s": loop_s, "processes": n_shards,
            "peak_rss_mib": peak_rss_mib(),
            "stage_ms": {key: float(np.mean([st.get(key, 0.0) for st in stages]))
                         for key in keys}}


def _back_projected(pose: Any, camera: Any, altitude_m: float, without: str) -> Any:
    """``pose`` (found without the camera or the altitude) with the orientation and metric
    width of its edges back-projected through the true camera and altitude. Without a
    camera the edges are raw pixels; with one they are undistorted already."""
    from dataclasses import replace

    from ledgepose.geometry.projection import back_project

    bp = back_project(np.asarray(pose.edges, np.float64), camera, float(altitude_m),
                      undistorted=without == "altitude")
    return replace(pose, orientation_deg=float(bp.orientation_deg), width_m=float(bp.width_m))


def _make_estimator(runtime: str, threads: int, factory: str | None) -> Any:
    if factory:
        import importlib

        module, _, name = factory.partition(":")
        return getattr(importlib.import_module(module), name)(runtime=runtime, threads=threads)
    from ledgepose.batch import default_estimator

    return default_estimator(runtime=runtime, threads=threads)


def measure(runtime: str, frames_dir: str, meta: str, threads: int = 2, warmup: int = 10,
            factory: str | None = None, processes: int = 1, without: str | None = None,
            min_score: float | None = None) -> dict[str, Any]:
    """:func:`_child` in fresh (spawned) processes, so that peak RSS is this runtime's own.

    ``processes > 1`` shares the frames between that many at once (``threads`` cores each,
    as ``ledgepose batch --workers`` does): the result then has every frame in order, the
    largest peak RSS of one process, and ``loop_s`` the wall time of the slowest.
    ``frames_dir``: the frames, one ``.npy`` each (:func:`_write_frames`); ``without``,
    ``min_score``: as :func:`_child`'s."""
    from ledgepose.workers import exit_with_parent

    ctx = mp.get_context("spawn")
    with ctx.Pool(processes, initializer=exit_with_parent) as pool:
        parts = pool.starmap(_child, [(runtime, frames_dir, meta, threads, warmup, factory,
                                       (k, processes), without, min_score)
                                      for k in range(processes)])
    if processes == 1:
        return parts[0]
    order = np.argsort(np.concatenate([p["indices"] for p in parts]), kind="stable")
    merged: dict[str, Any] = {"runtime": runtime, "processes": processes,
                              "load_s": max(p["load_s"] for p in parts),
                              "loop_s": max(p["loop_s"] for p in parts),
                              "peak_rss_mib": max(p["peak_rss_mib"] for p in parts)}
    for key in ("latency_ms", "cpu_ms", "poses", "indices"):
        flat = [v for p in parts for v in p[key]]
        merged[key] = [flat[i] for i in order]
    n = [len(p["indices"]) for p in parts]
    keys = sorted({key for p in parts for key in p["stage_ms"]})
    merged["stage_ms"] = {key: float(np.average([p["stage_ms"].get(key, 0.0) for p in parts],
                                                weights=n)) for key in keys}
    return merged


def pose_is_right(orientation_deg: float, width_m: float, true_orientation_deg: float,
                  true_width_m: float) -> bool:
    """The success criterion: orientation within 2 deg (mod 180) and width within 10 % of
    the truth."""
    d = abs(float(orientation_deg) - float(true_orientation_deg)) % 180.0
    werr = abs(float(width_m) - float(true_width_m)) / float(true_width_m)
    return bool(min(d, 180.0 - d) < _ORIENT_TOL_DEG and werr < _WIDTH_TOL)


def summarize(raw: dict[str, Any], truth: dict[str, Any]) -> dict[str, Any]:
    """Speed and accuracy numbers of one runtime's raw measurement."""
    lat = np.asarray(raw["latency_ms"])
    pos = np.asarray(truth["positive"], bool)
    ok, per_frame, z = [], [], []
    for i in range(len(pos)):
        p = raw["poses"][i]
        good = False
        if pos[i] and p is not None and p[1] is not None:
            good = pose_is_right(p[0], p[1], truth["orientation_deg"][i], truth["width_m"][i])
        if pos[i]:
            ok.append(good)
        if good and len(p) >= 5 and p[3] and p[4]:
            z.append((abs((p[0] - truth["orientation_deg"][i] + 90.0) % 180.0 - 90.0) / p[3],
                      abs(p[1] - truth["width_m"][i]) / p[4]))
        per_frame.append({"positive": bool(pos[i]), "found": p is not None, "ok": good,
                          "score": None if p is None else float(p[2])})
    false = [raw["poses"][i] is not None for i in np.nonzero(~pos)[0]]
    # a pose returned on a ledge frame that misses the criterion is a wrong pose, as
    # dangerous to a perching UAV as a false one on an empty frame
    wrong = [f["found"] and not f["ok"] for f in per_frame if f["positive"]]
    procs = int(raw.get("processes", 1))
    return {
        "runtime": raw["runtime"], "processes": procs, "frames": int(lat.size),
        # one process: frames over the summed latency; several: over the slowest one's wall
        "frames_per_s": float(1e3 * lat.size / lat.sum()) if procs == 1
        else float(lat.size / raw["loop_s"]),
        "p50_ms": float(np.percentile(lat, 50)), "p99_ms": float(np.percentile(lat, 99)),
        "cpu_ms_per_frame": float(np.mean(raw["cpu_ms"])),
        "peak_rss_mib": float(raw["peak_rss_mib"]), "load_s": float(raw["load_s"]),
        "success_rate": float(np.mean(ok)) if ok else math.nan, "positives": int(pos.sum()),
        "false_pose_rate": float(np.mean(false)) if false else math.nan,
        "wrong_pose_rate": float(np.mean(wrong)) if wrong else math.nan,
        "negatives": int((~pos).sum()), "stage_ms": raw["stage_ms"], "per_frame": per_frame,
        # how honest the sigmas are: the right poses' errors within 1 of their own sigmas
        "orientation_within_1_sigma": float(np.mean([a < 1 for a, _ in z])) if z else math.nan,
        "width_within_1_sigma": float(np.mean([b < 1 for _, b in z])) if z else math.nan,
    }


def _row_name(row: dict[str, Any]) -> str:
    """A table row's label: the runtime, and the process count when there are several."""
    procs = row.get("processes", 1)
    return row["runtime"] + (f", {procs} processes" if procs > 1 else "")


def format_table(rows: list[dict[str, Any]]) -> str:
    """Markdown table: one row per runtime, then the per-stage breakdown."""
    head = ("| runtime | frames/s | p50 ms | p99 ms | CPU ms/frame | peak RSS MiB | success "
            "| wrong poses on ledge frames | false poses | right poses within 1 sigma: width / "
            "orientation |\n|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]

    def pct(v: float | None) -> str:
        return "-" if v is None or math.isnan(v) else f"{100 * v:.0f}"

    for r in rows:
        lines.append(f"| {_row_name(r)} | {r['frames_per_s']:.1f} | {r['p50_ms']:.1f} | "
                     f"{r['p99_ms']:.1f} | {r['cpu_ms_per_frame']:.1f} | "
                     f"{r['peak_rss_mib']:.0f} | "
                     f"{100 * r['success_rate']:.1f}% ({r['positives']}) | "
                     f"{100 * r['wrong_pose_rate']:.1f}% | "
                     f"{100 * r['false_pose_rate']:.1f}% ({r['negatives']}) | "
                     f"{pct(r.get('width_within_1_sigma'))} / "
                     f"{pct(r.get('orientation_within_1_sigma'))} % |")
    stages = [k for k in ("preprocess", "detector", "segments", "merge", "search", "refine",
                          "projection", "geometry", "total") if k in rows[0]["stage_ms"]]
    lines += ["", "| ms per frame | " + " | ".join(stages) + " |",
              "|---|" + "---|" * len(stages)]
    for r in rows:
        lines.append(f"| {_row_name(r)} | "
                     + " | ".join(f"{r['stage_ms'][k]:.2f}" for k in stages) + " |")
    return "\n".join(lines)


def format_sweep(rows: list[dict[str, Any]], thresholds: list[float]) -> str:
    """Markdown table: success, wrong and false poses of each row at each score threshold
    (the poses it returned scoring at least the threshold)."""
    lines = ["| runtime | min score | success | wrong poses on ledge frames | false poses |",
             "|---|---|---|---|---|"]
    for r in rows:
        pf = r["per_frame"]
        n_pos = sum(p["positive"] for p in pf)
        n_neg = len(pf) - n_pos
        for t in thresholds:
            kept = [p for p in pf if p["score"] is not None and p["score"] >= t]
            ok = sum(p["ok"] for p in kept)
            wrong = sum(p["positive"] and not p["ok"] for p in kept)
            false = sum(not p["positive"] for p in kept)
            lines.append(f"| {_row_name(r)} | {t:g} | "
                         f"{100 * ok / max(n_pos, 1):.1f}% ({ok} of {n_pos}) | "
                         f"{100 * wrong / max(n_pos, 1):.1f}% ({wrong}) | "
                         f"{100 * false / max(n_neg, 1):.1f}% ({false} of {n_neg}) |")
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ledgepose bench pipeline", description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=300, help="rendered frames with a ledge")
    p.add_argument("--negatives", type=int, default=100, help="rendered frames without one")
    p.add_argument("--seed", type=int, default=900_000, help="first render seed")
    p.add_argument("--preset", action="append", default=None, metavar="NAME",
                   help="camera preset of the rendered frames (repeat for several of one "
                        "frame size, used in turn; default the three 382x288 Optris lenses)")
    p.add_argument("--threads", type=int, default=2, help="threads per runtime (cores)")
    p.add_argument("--warmup", type=int, default=10, help="untimed frames first")
    p.add_argument("--runtimes", default="onnx,onnx-int8,torch",
                   help="comma list of onnx, onnx-int8, torch")
    p.add_argument("--out", default="bench_pipeline.json", help="JSON results file")
    p.add_argument("--cache", default=None, metavar="F.npz",
                   help="reuse / store the rendered frames here")
    p.add_argument("--processes", type=int, default=1,
                   help="also run each runtime as this many processes sharing the frames "
                        "(--threads cores each; frames/s is then the throughput of all)")
    p.add_argument("--estimator", default=None, metavar="MODULE:FACTORY",
                   help="advanced: estimator factory (default: the shipped model)")
    p.add_argument("--without", choices=("camera", "altitude"), default=None,
                   help="call the estimator without the frame's camera (or altitude): no "
                        "verifier; poses are judged back-projected with the true ones")
    p.add_argument("--min-score", type=float, default=None, metavar="S",
                   help="the estimator's min_score (default: its own threshold); with it a "
                        "second table gives success / false poses at the --sweep thresholds")
    p.add_argument("--sweep", default="0.05,0.1,0.2,0.3,0.4,0.5", metavar="T1,T2,...",
                   help="score thresholds of the --min-score table")
    p.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (the rendering bar, a line per measurement)")
    return p


def cli(argv: list[str]) -> int:
    """Entry point of ``ledgepose bench pipeline``."""
    args = _parser().parse_args(argv)
    runtimes = [r.strip() for r in args.runtimes.split(",") if r.strip()]
    if not runtimes or any(r not in RUNTIMES for r in runtimes) or args.n < 1 \
            or args.negatives < 0 or args.threads < 1 or args.processes < 1:
        print("ledgepose bench pipeline: bad --runtimes/--n/--negatives/--threads/--processes",
              file=sys.stderr)
        return 2
    try:
        sweep = sorted(float(t) for t in args.sweep.split(",") if t.strip())
    except ValueError:
        sweep = []
    if args.min_score is not None and (not 0.0 <= args.min_score <= 1.0 or not sweep
                                       or not all(0.0 <= t <= 1.0 for t in sweep)):
        print(f"ledgepose bench pipeline: --min-score and the --sweep thresholds must lie in "
              f"[0, 1], got {args.min_score} and {args.sweep!r}", file=sys.stderr)
        return 2
    try:
        presets = check_presets(args.preset or _PRESETS_382)
    except ValueError as exc:
        print(f"ledgepose bench pipeline: --preset: {exc}", file=sys.stderr)
        return 2
    load_before = os.getloadavg()
    truth = _cached_set(args.cache, args.n, args.negatives, args.seed, not args.quiet, presets)
    rows = []
    runs = [(rt, 1) for rt in runtimes]
    runs += [(rt, args.processes) for rt in runtimes] if args.processes > 1 else []
    with tempfile.TemporaryDirectory() as tmp:
        frames_dir, meta = os.path.join(tmp, "frames"), os.path.join(tmp, "meta.json")
        _write_frames(truth["frames"], frames_dir)
        Path(meta).write_text(json.dumps({"cameras": truth["cameras"],
                                          "altitude_m": truth["altitude_m"].tolist()}))
        for k, (rt, procs) in enumerate(runs):
            t0 = time.perf_counter()
            rows.append(summarize(measure(rt, frames_dir, meta, args.threads, args.warmup,
                                          args.estimator, procs, args.without, args.min_score),
                                  truth))
            if not args.quiet:  # between the timed runs, so it costs them nothing
                print(f"measured {k + 1} of {len(runs)}: {rt}, {procs} process(es), "
                      f"{len(truth['frames'])} frames in {time.perf_counter() - t0:.0f} s",
                      file=sys.stderr, flush=True)
    print(format_table(rows))
    if args.min_score is not None:
        print("\n" + format_sweep(rows, [t for t in sweep if t >= args.min_score]))
    h, w = truth["frames"].shape[1:3]
    result = {"bench": "pipeline", "frame_size": [int(w), int(h)], "presets": list(presets),
              "threads": args.threads,
              "seed": args.seed, "n": args.n, "negatives": args.negatives,
              "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                          "loadavg_before": list(load_before),
                          "loadavg_after": list(os.getloadavg())},
              "criteria": {"orientation_deg": _ORIENT_TOL_DEG, "width_rel": _WIDTH_TOL},
              "without": args.without, "min_score": args.min_score,
              "results": rows}
    Path(args.out).write_text(json.dumps(result, indent=2))
    print(f"\nwritten: {args.out}")
    return 0
