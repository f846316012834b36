"""``ledgepose bench landmarks``: the landmark detector on fresh synthetic scenes.

Measures, for the shipped network alone, the shipped network with its second-stage refiner
(:mod:`ledgepose.models.landmark_refiner`, when the manifest ships one; same frames) and for
the paper's FC-4096 size in the same run:
accuracy (label right and IoU >= 0.5 with the true board box; a ``None`` counts as wrong),
mean IoU over landmark frames (``None`` counts 0), accuracy at each brightness 10, 20 .. 90,
how often the asymmetric fake is taken for the concentric circles, how often it is rejected,
how often an empty scene (no board; the renderer's backgrounds and distractors) gets a
landmark, and milliseconds per frame (a 640 x 480 frame, resize included) for torch and onnxruntime;
for the refined detector also on a fake frame (the path of a rejection, with the fallback
proposals when they are on); and frames per second through ``batch()`` in batches of 32
(``--n-stream`` frames of 640 x 480, onnxruntime), as a stream or a folder is processed, in
one process with ``--threads`` threads and, with ``--processes P`` (default 2), in ``P``
processes of one thread each sharing the stream (one core each, as a folder is best processed
on two cores: the Python work between the network calls then overlaps the other process's
network call). The processes' detections are checked to equal the single process's.

The scenes come from seeds the training never used (``--seed``, default 101; see
:data:`BENCH_SEEDS`); every landmark kind appears equally often at every brightness level.
By default the paper's test size: 556 boards per level (5,004), 500 fakes, 500 empty scenes
(about 8 minutes on two cores; progress bars on stderr, ``--quiet`` for none).
"""

from __future__ import annotations

import argparse
import copy
import json
import multiprocessing as mp
import os
import queue as queue_module
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ledgepose.landmarks import LandmarkDetector, is_right
from ledgepose.models.landmark_net import (
    PAPER_CONFIG,
    LandmarkNet,
    box_iou,
    count_parameters,
    decode_landmarks,
)
from ledgepose.synth.landmarks import LandmarkSceneConfig, render_scene
from ledgepose.types import LANDMARK_CLASSES

__all__ = ["make_scenes", "score_detector", "time_detector", "time_batched", "time_processes",
           "run", "table", "cli"]

LEVELS = tuple(range(10, 100, 10))
# the command's defaults: the paper's test size (5,004 boards, 556 per level; the paper
# counted 4,973 right of 5,000) on a seed first used in the twentieth session
DEFAULT_SEED, DEFAULT_PER_LEVEL, DEFAULT_FAKE, DEFAULT_EMPTY = 101, 556, 500, 500
# seeds the bench has reported on (7: the README's 540-board runs up to the nineteenth
# session), never to choose thresholds on (``ledgepose train landmark-thresholds`` refuses
# them)
BENCH_SEEDS = (7, DEFAULT_SEED)


def _bar(total: int, desc: str, enabled: bool) -> Any:
    """A tqdm bar on stderr (a no-op one when not ``enabled``)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="frame", file=sys.stderr, disable=not enabled,
                leave=False, mininterval=2.0)


def make_scenes(n_per_level: int, n_fake: int, seed: int = 7, n_empty: int = 0,
                progress: bool = False) -> tuple[list[np.ndarray], list[Any]]:
    """Landmark scenes at each brightness of :data:`LEVELS` (kinds cycled), then fakes, then
    empty scenes (brightness levels cycled for both); ``progress``: a bar on stderr."""
    frames, truths = [], []
    jobs = [(LandmarkSceneConfig(brightness=float(level)), LANDMARK_CLASSES[j % 5])
            for level in LEVELS for j in range(n_per_level)]
    jobs += [(LandmarkSceneConfig(brightness=float(LEVELS[j % len(LEVELS)])), kind)
             for kind, n in (("fake", n_fake), ("none", n_empty)) for j in range(n)]
    with _bar(len(jobs), "rendering scenes", progress) as bar:
        for i, (cfg, kind) in enumerate(jobs):
            rgb, t = render_scene(seed * 1_000_003 + i, cfg, kind=kind)
            frames.append(rgb)
            truths.append(t)
            bar.update(1)
    return frames, truths


def score_detector(det: LandmarkDetector, frames: list[np.ndarray], truths: list[Any],
                   batch_size: int = 64, progress: str | None = None) -> dict[str, Any]:
    """Accuracy, mean IoU, per-brightness accuracy, fake and empty-scene statistics of one
    detector (``progress``: a bar on stderr with this name)."""
    preds = []
    with _bar(len(frames), f"scoring {progress}", progress is not None) as bar:
        for i in range(0, len(frames), batch_size):
            preds += det.batch(frames[i:i + batch_size])
            bar.update(len(frames[i:i + batch_size]))
    ok, ious, per_level, fake_circles, fake_rejected, n_fake = [], [], {}, 0, 0, 0
    n_empty = empty_accepted = 0
    confusion = np.zeros((5, 6), np.int64)  # truth x (prediction, or 5: none)
    for p, t in zip(preds, truths, strict=True):
        if t.kind == "fake":
            n_fake += 1
            fake_circles += int(p is not None and p.label == "concentric_circles")
            fake_rejected += int(p is None)
            continue
        if t.kind == "none":
            n_empty += 1
            empty_accepted += int(p is not None)
            continue
        iou = 0.0 if p is None else float(box_iou(torch.tensor(p.box), torch.tensor(t.box)))
        good = p is not None and is_right(p.label, p.box, t.kind, t.box)
        confusion[t.label, 5 if p is None else LANDMARK_CLASSES.index(p.label)] += 1
        ok.append(good)
        ious.append(iou)
        per_level.setdefault(int(round(t.brightness)), []).append(good)
    acc_level = {str(k): float(np.mean(v)) for k, v in sorted(per_level.items())}
    return {
        "frames": len(ok), "accuracy": float(np.mean(ok)), "mean_iou": float(np.mean(ious)),
        "accuracy_by_brightness": acc_level, "worst_brightness_accuracy": min(acc_level.values()),
        "fake_frames": n_fake, "fake_as_circles_rate": fake_circles / max(1, n_fake),
        "fake_rejected_rate": fake_rejected / max(1, n_fake), "empty_frames": n_empty,
        "empty_accepted_rate": empty_accepted / n_empty if n_empty else None,
        "confusion": confusion.tolist(),
    }


def time_detector(det: LandmarkDetector, frame: np.ndarray, n: int = 200) -> dict[str, float]:
    """Median and p99 milliseconds per single-frame call (resize + network + decode)."""
    for _ in range(10):
        det(frame)
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        det(frame)
        times.append((time.perf_counter() - t0) * 1e3)
    med = float(np.median(times))
    return {"ms_median": med, "ms_min": float(np.min(times)),
            "ms_p99": float(np.percentile(times, 99)), "fps": 1e3 / med}


def time_batched(det: LandmarkDetector, frames: list[np.ndarray], batch: int = 32,
                 rounds: int = 5) -> dict[str, float]:
    """Frames per second through :meth:`LandmarkDetector.batch` in batches of ``batch``
    (a stream or a folder of frames): the median and the best of ``rounds`` passes over
    ``frames``."""
    det.batch(frames[:batch])
    rates = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for i in range(0, len(frames), batch):
            det.batch(frames[i:i + batch])
        rates.append(len(frames) / (time.perf_counter() - t0))
    return {"batch": batch, "frames": len(frames), "fps_median": float(np.median(rates)),
            "fps_best": float(np.max(rates))}


def _stream_child(k: int, processes: int, threads: int, frames: list[np.ndarray],
                  detector: dict[str, Any], batch: int, rounds: int, barrier: Any,
                  queue: Any) -> None:
    """Runs in a fresh process: shard ``k`` of ``processes`` (frames ``k, k + P, ...``) of the
    stream through ``batch()`` ``rounds`` times, each round started with the others at the
    barrier; puts ``(k, starts, ends, detections of the first round)`` on the queue."""
    try:
        import cv2

        from ledgepose.workers import pin_to_cores

        pin_to_cores(k, threads)

        torch.set_num_threads(threads)
        cv2.setNumThreads(threads)
        det = LandmarkDetector.from_pretrained(runtime="onnx", threads=threads, **detector)
        mine = frames[k::processes]
        det.batch(mine[:batch])  # warm-up
        starts, ends, found = [], [], None
        for _ in range(rounds):
            barrier.wait(timeout=600)
            starts.append(time.perf_counter())  # CLOCK_MONOTONIC: one clock for all processes
            out = _stream_landmarks(det, mine, batch)
            ends.append(time.perf_counter())
            found = found if found is not None else [_as_row(lm) for lm in out]
        queue.put((k, starts, ends, found))
    except BaseException as exc:  # the parent reports it instead of waiting for ever
        barrier.abort()
        # a broken barrier is only the echo of another process's failure: flagged so that
        # the parent names a process that failed on its own, whichever message came first
        echo = isinstance(exc, threading.BrokenBarrierError)
        queue.put((k, None, echo, f"{type(exc).__name__}: {exc}"))


def _as_row(lm: Any) -> list[Any] | None:
    return None if lm is None else [lm.label, [round(v, 3) for v in lm.box], round(lm.score, 4)]


def time_processes(frames: list[np.ndarray], processes: int = 2, threads: int = 1,
                   batch: int = 32, rounds: int = 7, refine: bool = True,
                   expected: list[Any] | None = None) -> dict[str, Any]:
    """Frames per second of ``processes`` spawned processes (``threads`` each, pinned to their
    own cores where the OS allows) sharing ``frames`` through :meth:`LandmarkDetector.batch`
    (onnxruntime, the shipped detector; ``refine=False``: the network alone): per round, all
    frames over the time from the first process's start to the last one's end; the median
    and the best of ``rounds`` rounds, each started together at a barrier.

    ``expected``: the single process's ``batch()`` landmarks for ``frames``; the result's
    ``same_detections`` says whether the processes found the same (label, box and score
    to 3-4 decimals), and ``mismatches`` counts the frames that differ.

    Raises:
        RuntimeError: a process failed (its error is named).
    """
    if processes < 1 or threads < 1:
        raise ValueError(f"processes and threads must be >= 1, got {processes}, {threads}")
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(processes), ctx.Queue()
    procs = [ctx.Process(target=_stream_child, daemon=True,
                         args=(k, processes, threads, frames, {"refine": refine}, batch, rounds,
                               barrier, queue)) for k in range(processes)]
    for pr in procs:
        pr.start()
    parts: dict[int, tuple[list[float], list[float], list[Any]]] = {}
    failed: dict[int, tuple[bool, str]] = {}  # process -> (a broken-barrier echo?, its error)
    try:
        while len(parts) + len(failed) < processes:
            try:
                k, starts, ends, rows = queue.get(timeout=1.0)
            except queue_module.Empty:  # a process that died before reporting is an error
                dead = [k for k, pr in enumerate(procs) if k not in parts and k not in failed
                        and pr.exitcode is not None]
                if dead:
                    barrier.abort()
                    raise RuntimeError(f"bench process {dead[0]} exited with status "
                                       f"{procs[dead[0]].exitcode} before reporting") from None
                continue
            if starts is None:
                failed[k] = (ends, rows)
            else:
                parts[k] = (starts, ends, rows)
        if failed:  # a process whose own error broke the barrier, not one of its echoes
            k = min(failed, key=lambda j: (failed[j][0], j))
            raise RuntimeError(f"bench process {k} failed: {failed[k][1]}")
    finally:
        for pr in procs:
            pr.join(timeout=30)
            if pr.is_alive():
                pr.terminate()
    rates = [len(frames) / (max(parts[k][1][r] for k in parts) - min(parts[k][0][r] for k in parts))
             for r in range(rounds)]
    found: list[Any] = [None] * len(frames)
    for k, (_, _, rows) in parts.items():
        found[k::processes] = rows
    out: dict[str, Any] = {"processes": processes, "threads": threads, "batch": batch,
                           "frames": len(frames), "rounds": rounds,
                           "fps_median": float(np.median(rates)), "fps_best": float(max(rates))}
    if expected is not None:
        want = [_as_row(lm) for lm in expected]
        out["mismatches"] = sum(_differ(a, b) for a, b in zip(found, want, strict=True))
        out["same_detections"] = out["mismatches"] == 0
    return out


def _stream_landmarks(det: LandmarkDetector, stream: list[np.ndarray], batch: int = 32
                      ) -> list[Any]:
    return [lm for i in range(0, len(stream), batch) for lm in det.batch(stream[i:i + batch])]


def _differ(a: list[Any] | None, b: list[Any] | None) -> bool:
    """Two :func:`_as_row` rows differ (label, or box / score beyond float noise)."""
    if a is None or b is None:
        return a is not b
    return a[0] != b[0] or not np.allclose(a[1], b[1], atol=2e-3) or abs(a[2] - b[2]) > 2e-4


def _paper_model(checkpoint: str | None) -> tuple[LandmarkNet, bool, dict]:
    """The FC-4096 network of a training run's checkpoint, or random weights without one.

    Raises:
        ValueError: ``checkpoint`` is given but missing, unreadable or not of an FC-4096
            :class:`LandmarkNet` (a wrong path must not give a row of random weights).
    """
    if not checkpoint:
        return LandmarkNet(PAPER_CONFIG), False, {}
    if not Path(checkpoint).is_file():
        raise ValueError(f"--paper-checkpoint: no such file {checkpoint}")
    what = f"--paper-checkpoint {checkpoint} is not a checkpoint of the paper's FC-4096 network"
    try:
        blob = torch.load(checkpoint, map_location="cpu", weights_only=True)
        state = {k: v for k, v in blob["model"].items() if k != "n_averaged"}
    except Exception as exc:  # unpickling errors vary: any of them means an unreadable file
        raise ValueError(f"{what}: {type(exc).__name__}: {exc}") from None
    model = LandmarkNet(PAPER_CONFIG)
    want = model.state_dict()
    for key, value in want.items():
        got = state.get(key)
        if got is None or tuple(got.shape) != tuple(value.shape):
            seen = "missing" if got is None else f"of shape {tuple(got.shape)}"
            raise ValueError(f"{what}: its {key} is {seen}, the network's is "
                             f"{tuple(value.shape)}")
    extra = sorted(set(state) - set(want))
    if extra:
        raise ValueError(f"{what}: it holds {extra[0]}, which the network has not")
    model.load_state_dict(state)
    return model, True, {"epoch": blob.get("epoch"), "val": blob.get("metrics")}


# the second stage's settings a detector hands to another network (:func:`_with_network`)
_CASCADE = ("proposal_threshold", "refiner_threshold", "refiner_passes", "fallback_proposals",
            "fallback_threshold", "tile_fraction", "tile_candidates", "tile_proposals",
            "tile_threshold")


def _with_network(model: LandmarkNet, like: LandmarkDetector, runtime: str,
                  threads: int) -> LandmarkDetector:
    """``like``'s refiner, tiles and thresholds behind another network ``model``."""
    return LandmarkDetector(model, runtime=runtime, threads=threads,
                            refiner=copy.deepcopy(like.refiner),
                            score_threshold=like.score_threshold,
                            **{k: getattr(like, k) for k in _CASCADE})


def _model_row(det_torch: LandmarkDetector, det_onnx: LandmarkDetector, frames, truths,
               frame, trained: bool, n_time: int, stream: list[np.ndarray],
               progress: str | None = None) -> dict[str, Any]:
    params = count_parameters(det_torch.model)
    if det_torch.refiner is not None:
        params += count_parameters(det_torch.refiner)
    row: dict[str, Any] = {"parameters": params, "size_mb_fp32": params * 4 / 1e6,
                           "fc_features": det_torch.model.config.fc_features, "trained": trained,
                           "refiner": det_torch.refiner is not None}
    row.update(score_detector(det_torch, frames, truths, progress=progress) if trained else {})
    row["torch"] = time_detector(det_torch, frame, n_time)
    row["onnxruntime"] = time_detector(det_onnx, frame, n_time)
    row["onnxruntime_batched"] = time_batched(det_onnx, stream)
    return row


def _second_stage(row: dict[str, Any], det_torch: LandmarkDetector, det_onnx: LandmarkDetector,
                  frame: np.ndarray, seed: int, n_time: int) -> None:
    """Add a refined detector's second-stage settings and its slow-path timing to ``row``."""
    # the timing frame must reach the second stage, or its cost is not measured
    row["timing_frame_refined"] = bool(
        float(decode_landmarks(det_onnx.raw(det_onnx.preprocess(frame)[None]))[1][0])
        >= det_onnx.proposal_threshold)
    for key in ("proposal_threshold", "refiner_threshold", "refiner_passes",
                "fallback_proposals", "fallback_threshold", "tile_fraction", "tile_threshold"):
        row[key] = getattr(det_torch, key)
    # the slow path: a fake the refiner rejects, so its fallback boxes and tiles are looked
    # at too
    fake, _ = render_scene(seed + 1, LandmarkSceneConfig(image_sizes_px=((640, 480),)),
                           kind="fake")
    row["onnxruntime_fake_frame"] = time_detector(det_onnx, fake, n_time)


def run(n_per_level: int = DEFAULT_PER_LEVEL, n_fake: int = DEFAULT_FAKE,
        seed: int = DEFAULT_SEED, threads: int = 2,
        paper_checkpoint: str | None = None, n_time: int = 200, n_stream: int = 64,
        n_empty: int = DEFAULT_EMPTY, processes: int = 2, progress: bool = False
        ) -> dict[str, Any]:
    """The whole benchmark; returns the JSON-ready result (``processes`` 0 or 1: no
    multi-process stream timing; ``progress``: bars on stderr while rendering and scoring).

    With a ``paper_checkpoint`` the FC-4096 network is also scored behind the shipped
    refiner (its tiles and thresholds as shipped): the row ``paper FC-4096 + refiner``.

    Raises:
        ValueError: a ``paper_checkpoint`` that is missing or of another network.
    """
    torch.set_num_threads(threads)
    paper, trained, info = _paper_model(paper_checkpoint)  # a bad path fails before the work
    t0 = time.time()
    frames, truths = make_scenes(n_per_level, n_fake, seed, n_empty, progress)
    render_s = time.time() - t0
    frame, _ = render_scene(seed, LandmarkSceneConfig(image_sizes_px=((640, 480),)))
    # frames of 640 x 480 (every kind in turn) for the batched throughput
    stream = [render_scene(seed + 10 + k, LandmarkSceneConfig(image_sizes_px=((640, 480),)),
                           kind=LANDMARK_CLASSES[k % 5])[0] for k in range(n_stream)]
    shipped_t = LandmarkDetector.from_pretrained(threads=threads, refine=False)
    shipped_o = LandmarkDetector.from_pretrained(runtime="onnx", threads=threads, refine=False)
    name = f"shipped ({shipped_t.name})"
    rows = {name: _model_row(shipped_t, shipped_o, frames, truths, frame, True, n_time, stream,
                             name if progress else None)}
    if processes > 1:
        rows[name]["onnxruntime_processes"] = time_processes(
            stream, processes, 1, refine=False, expected=_stream_landmarks(shipped_o, stream))
    refined_t = LandmarkDetector.from_pretrained(threads=threads)
    if refined_t.refiner is not None:
        refined_o = LandmarkDetector.from_pretrained(runtime="onnx", threads=threads)
        name = f"shipped ({shipped_t.name}) + refiner"
        row = _model_row(refined_t, refined_o, frames, truths, frame, True, n_time, stream,
                         name if progress else None)
        if processes > 1:
            row["onnxruntime_processes"] = time_processes(
                stream, processes, 1, expected=_stream_landmarks(refined_o, stream))
        _second_stage(row, refined_t, refined_o, frame, seed, n_time)
        rows[name] = row
    paper_o = LandmarkDetector(copy.deepcopy(paper), runtime="onnx", threads=threads)
    paper_t = LandmarkDetector(copy.deepcopy(paper), threads=threads)
    row = _model_row(paper_t, paper_o, frames, truths, frame, trained, n_time, stream,
                     "paper FC-4096" if progress else None)
    row["checkpoint"] = paper_checkpoint if trained else None
    row["training"] = info
    rows["paper FC-4096"] = row
    if trained and refined_t.refiner is not None:
        name = "paper FC-4096 + refiner"
        cascade = [_with_network(copy.deepcopy(paper), refined_t, rt, threads)
                   for rt in ("torch", "onnx")]
        row = _model_row(*cascade, frames, truths, frame, True, n_time, stream,
                         name if progress else None)
        _second_stage(row, *cascade, frame, seed, n_time)
        row["checkpoint"] = paper_checkpoint
        rows[name] = row
    return {"seed": seed, "n_per_level": n_per_level, "n_fake": n_fake, "n_empty": n_empty,
            "threads": threads,
            "cpu_count": os.cpu_count(), "load_average_1min": os.getloadavg()[0],
            "render_s": render_s, "models": rows}


def _fmt(v: Any, pct: bool = True) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.1f}%" if pct else f"{v:.3f}"


def table(result: dict[str, Any]) -> str:
    """Markdown table of a :func:`run` result."""
    head = ("| model | params | MB | accuracy | mean IoU | worst brightness | fake->circles | "
            "fake rejected | empty accepted | torch ms | ORT ms | ORT fps | "
            "ORT fps, batches of 32 | same, P processes x 1 thread |")
    lines = [head, "|" + "---|" * 14]
    for name, r in result["models"].items():
        multi = r.get("onnxruntime_processes")
        multi_fps = (f"{multi['fps_median']:.0f} (P = {multi['processes']}"
                     f"{'' if multi.get('same_detections', True) else ', DIFFERENT answers'})"
                     if multi else "-")
        lines.append(
            f"| {name} | {r['parameters'] / 1e6:.2f} M | {r['size_mb_fp32']:.1f} | "
            f"{_fmt(r.get('accuracy'))} | {_fmt(r.get('mean_iou'), False)} | "
            f"{_fmt(r.get('worst_brightness_accuracy'))} | {_fmt(r.get('fake_as_circles_rate'))} | "
            f"{_fmt(r.get('fake_rejected_rate'))} | {_fmt(r.get('empty_accepted_rate'))} | "
            f"{r['torch']['ms_median']:.2f} | "
            f"{r['onnxruntime']['ms_median']:.2f} | {r['onnxruntime']['fps']:.0f} | "
            f"{r['onnxruntime_batched']['fps_median']:.0f} | "
            f"{multi_fps} |")
    lines.append("")
    lines.append("| brightness | " + " | ".join(str(b) for b in LEVELS) + " |")
    lines.append("|" + "---|" * (len(LEVELS) + 1))
    for name, r in result["models"].items():
        by = r.get("accuracy_by_brightness")
        if by:
            lines.append(f"| {name} | " + " | ".join(_fmt(by.get(str(b))) for b in LEVELS) + " |")
    lines.append(f"\n{result['cpu_count']} CPUs, {result['threads']} threads, load average "
                 f"{result['load_average_1min']:.1f} at the end (other jobs slow the timings).")
    for name, r in result["models"].items():
        if r.get("refiner"):
            fallback = (f"{r['fallback_proposals']} proposals when the best is rejected "
                        f"(probability >= {r['fallback_threshold']:.2f})"
                        if r["fallback_proposals"] > 1 else "no fallback proposals")
            tiles = r.get("tile_fraction") or 0
            fallback += (f", a second look on four tiles of {tiles:.2f} x the frame when no "
                         f"landmark is found (probability >= {r['tile_threshold']:.2f})"
                         if tiles else ", no tiles")
            slow = [w for w, on in (("the fallback", r["fallback_proposals"] > 1),
                                    ("the tiles", tiles)) if on]
            lines.append(f"\n{name}: proposals from network score >= "
                         f"{r['proposal_threshold']:.2f}, refiner probability >= "
                         f"{r['refiner_threshold']:.2f}, {r['refiner_passes']} refiner "
                         f"pass(es), {fallback}; the timing frame "
                         f"{'reaches' if r['timing_frame_refined'] else 'does NOT reach'}"
                         " the refiner; on a fake frame (rejected"
                         f"{', so ' + ' and '.join(slow) + ' run' if slow else ''}) "
                         f"onnxruntime takes {r['onnxruntime_fake_frame']['ms_median']:.2f} ms.")
        if not r.get("trained"):
            lines.append(f"\n{name}: not trained; size and speed only (random weights).")
    return "\n".join(lines)


def cli(argv: list[str]) -> int:
    """``ledgepose bench landmarks [--n-per-level N] [--n-fake N] [--json F] ...``."""
    p = argparse.ArgumentParser(prog="ledgepose bench landmarks",
                                description="Benchmark the landmark detector.")
    p.add_argument("--n-per-level", type=int, default=DEFAULT_PER_LEVEL,
                   help="landmark frames per brightness level 10..90 (default: 556, the "
                        "paper's 5,000 test frames)")
    p.add_argument("--n-fake", type=int, default=DEFAULT_FAKE, help="fake-landmark frames")
    p.add_argument("--n-empty", type=int, default=DEFAULT_EMPTY,
                   help="empty frames (no board), counted when they get a landmark")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED,
                   help="scene seed (never trained or tuned on)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--n-time", type=int, default=200, help="timed calls per runtime")
    p.add_argument("--n-stream", type=int, default=64,
                   help="640 x 480 frames timed through batch() in batches of 32")
    p.add_argument("--processes", type=int, default=2,
                   help="also time the stream in this many processes of one thread each "
                        "(0 or 1: not)")
    p.add_argument("--paper-checkpoint", default=None,
                   help="checkpoint of an FC-4096 training run (best.pt): scored alone and "
                        "behind the shipped refiner; without it the paper size is measured "
                        "for size and speed only")
    p.add_argument("--json", default=None, help="write the result here")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    if args.processes < 0:
        p.error(f"--processes must be >= 0, got {args.processes}")
    if args.n_stream < 1:
        p.error(f"--n-stream must be at least 1, got {args.n_stream}")
    for name in ("n_per_level", "n_fake", "n_empty"):
        if getattr(args, name) < 0:
            p.error(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    try:
        result = run(args.n_per_level, args.n_fake, args.seed, args.threads,
                     args.paper_checkpoint, args.n_time, args.n_stream, args.n_empty,
                     args.processes, progress=not args.quiet)
    except ValueError as exc:
        print(f"ledgepose bench landmarks: {exc}", file=sys.stderr)
        return 2
    print(table(result))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    return 0
