"""``ledgepose bench detector``: accuracy and speed of the ledge detector.

Accuracy on frames rendered from seeds never trained on (``scene_seed(777, i)``; training
used dataset seeds 101/102 and validation 201/202), every camera preset in turn (160x120 to
640x512, random lens distortion), every scene family (including any held out of training),
every tenth frame of each preset a negative (10 %); plus a heavy-clutter set and frames from
a deliberately different renderer (:mod:`ledgepose.bench._alt_renderer`). Metrics: AP50,
recall at IoU 0.5 at the detector's thresholds (its score threshold, and its near-axis
threshold where it has one: :func:`ledgepose.detector.kept_at_threshold`), false positives
per negative frame, angle error.

Speed: ms per 382x288 frame end to end (normalise, letterbox, network, decode, NMS) and
network only, torch eager vs onnxruntime (2 threads), for the shipped width and for the
full-width DarkNet-19 (the paper's network; random weights, speed only), in one run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ledgepose.detector import (
    DetectorConfig,
    LedgeDetector,
    kept_at_threshold,
    shipped_detector_config,
)
from ledgepose.models.yolov2 import YOLOv2, YOLOv2Config
from ledgepose.train.det_metrics import detection_metrics

__all__ = ["Sample", "axis_group", "render_samples", "evaluate_samples", "measure_latency",
           "run", "cli"]

BENCH_SEED = 777


@dataclass(frozen=True)
class Sample:
    """One benchmark frame with its truth and group labels."""

    frame: np.ndarray
    boxes: np.ndarray  # (M, 4) frame pixels
    angles: np.ndarray  # (M,) degrees
    preset: str
    family: str
    source: str  # "main", "clutter" or "alt"


def _scene_sample(scene: Any, source: str) -> Sample:
    if scene.ledge is None:
        boxes, angles = np.zeros((0, 4)), np.zeros(0)
    else:
        boxes = np.asarray([scene.ledge.box], np.float64)
        angles = np.asarray([scene.ledge.orientation_deg])
    return Sample(scene.frame, boxes, angles, scene.params["preset"], scene.family, source)


AXIS_BINS_DEG = (5.0, 15.0, 30.0)  # bounds of the axis-deviation groups, up to 45 deg


def axis_group(angle_deg: float) -> str:
    """The group ``axis:LO-HI`` of a ledge whose long axis lies ``min(a mod 90, 90 - a mod 90)``
    degrees from the nearest image axis (bins of :data:`AXIS_BINS_DEG`, then up to 45): a
    ledge near an image axis has a thin box, so a few pixels across cost much IoU."""
    a = float(angle_deg) % 90.0
    dev = min(a, 90.0 - a)
    lo = 0.0
    for hi in AXIS_BINS_DEG:
        if dev < hi:
            return f"axis:{lo:g}-{hi:g}"
        lo = hi
    return f"axis:{lo:g}-45"


def _group_order(name: str) -> tuple[str, Any]:
    """Sort key of a report group: by kind, then axis bins by their lower bound (not as
    text, which puts 15-30 before 5-15), other groups by name."""
    kind, _, rest = name.partition(":")
    return kind, float(rest.split("-")[0]) if kind == "axis" else rest


def _negative(i: int, n_presets: int) -> bool:
    """Every tenth frame of each preset's turn is a negative (10 %, spread over presets)."""
    return (i // n_presets) % 10 == 9


def render_samples(n: int, n_clutter: int, n_alt: int, seed: int = BENCH_SEED) -> list[Sample]:
    """The benchmark frames: ``n`` main, ``n_clutter`` heavy clutter, ``n_alt`` other renderer."""
    from ledgepose.bench._alt_renderer import render_alt_scene
    from ledgepose.camera import Camera
    from ledgepose.synth.thermal import SceneConfig, render_scene, scene_seed

    presets = Camera.presets()
    out = []
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), preset=presets[i % len(presets)],
                          negative=_negative(i, len(presets)))
        out.append(_scene_sample(sc, "main"))
    clutter = SceneConfig(occluder_rate=3.0, pipe_rate=2.5, roof_strip_rate=1.5,
                          texture_gain=1.6, ledge_occlusion_prob=0.4)
    for i in range(n_clutter):
        sc = render_scene(scene_seed(seed + 1, i), clutter, preset=presets[i % len(presets)],
                          negative=_negative(i, len(presets)))
        out.append(_scene_sample(sc, "clutter"))
    for i in range(n_alt):
        alt = render_alt_scene(scene_seed(seed + 2, i), negative=i % 10 == 9)
        boxes = np.zeros((0, 4)) if alt.box is None else np.asarray([alt.box])
        angles = np.zeros(0) if alt.box is None else np.asarray([alt.orientation_deg])
        out.append(Sample(alt.frame, boxes, angles, f"alt-{alt.frame.shape[1]}x"
                          f"{alt.frame.shape[0]}", f"alt-{alt.kind}", "alt"))
    return out


def evaluate_samples(det: LedgeDetector, samples: list[Sample]) -> dict[str, Any]:
    """Metrics overall (main set), per preset, per family and per source, and per axis
    deviation (:func:`axis_group`) of the main set's ledges (no negatives there, so no
    false-positive rate)."""
    low = LedgeDetector(det.model, det.input_hw, det.runtime,
                        DetectorConfig(score_threshold=0.005, threads=det.threads),
                        onnx_path=det._runner.path if det._runner is not None else None)
    preds = []
    for i in range(0, len(samples), 16):
        for dets in low.batch([s.frame for s in samples[i:i + 16]]):
            scores = np.asarray([d.score for d in dets])
            angles = np.asarray([np.nan if d.angle_deg is None else d.angle_deg for d in dets])
            preds.append({"boxes": np.asarray([d.box for d in dets]).reshape(-1, 4),
                          "scores": scores, "angles": np.nan_to_num(angles),
                          "kept": kept_at_threshold(scores, angles, det.config)})
    groups: dict[str, list[int]] = defaultdict(list)
    for k, s in enumerate(samples):
        groups[f"source:{s.source}"].append(k)
        if s.source == "main":
            groups[f"preset:{s.preset}"].append(k)
            groups[f"family:{s.family}"].append(k)
            if len(s.angles):
                groups[axis_group(s.angles[0])].append(k)
    thr = det.config.score_threshold
    report = {}
    for name, idx in sorted(groups.items(), key=lambda kv: _group_order(kv[0])):
        report[name] = detection_metrics([preds[k] for k in idx],
                                         [samples[k].boxes for k in idx],
                                         [samples[k].angles for k in idx], score_threshold=thr)
    return report


def _time_ms(fns: list[Any], reps: int) -> list[tuple[float, float]]:
    """(median, best) wall ms over ``reps`` calls of each of ``fns`` after one warm-up each,
    interleaved (call 1 of each, then call 2 of each, ...) so that a load change on this
    shared machine hits every row alike. The best-of is the closer estimate of the
    uncontended cost; both are reported."""
    for fn in fns:
        fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(reps):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return [(1000.0 * float(np.median(t)), 1000.0 * float(np.min(t))) for t in times]


def measure_latency(dets: list[LedgeDetector], frame: np.ndarray, reps: int
                    ) -> list[dict[str, float]]:
    """ms per frame for each detector, median and best-of, interleaved: end to end
    (``det(frame)``) and network only (decode included)."""
    from ledgepose.preprocess import preprocess_frames

    xs = [preprocess_frames([frame], d.pre)[0] for d in dets]
    e2e = _time_ms([lambda d=d: d(frame) for d in dets], reps)
    net = _time_ms([lambda d=d, x=x: d.raw_outputs(x) for d, x in zip(dets, xs, strict=True)],
                   reps)
    return [{"end_to_end_ms": e[0], "end_to_end_best_ms": e[1], "network_ms": n[0],
             "network_best_ms": n[1]} for e, n in zip(e2e, net, strict=True)]


def _latency_table(shipped: LedgeDetector, reps: int, full_width: bool, threads: int,
                   log, int8: LedgeDetector | None = None) -> list[dict[str, Any]]:
    """One row per (width, input size, runtime); the runtimes of one network and size are
    timed interleaved."""
    from ledgepose.synth.thermal import render_scene

    frame = render_scene(BENCH_SEED, preset="optris-pi450-o53", negative=False).frame
    rows = []
    sizes = [shipped.input_hw] + ([(288, 384)] if shipped.input_hw != (288, 384) else [])
    widths = [shipped.model.config.width] + ([1.0] if full_width else [])
    for width in widths:
        for hw in sizes:
            if width == shipped.model.config.width:
                model = shipped.model
            else:
                model = YOLOv2(YOLOv2Config(width=width, anchors=shipped.model.config.anchors))
            dets = [LedgeDetector(model.eval(), hw, runtime, DetectorConfig(threads=threads))
                    for runtime in ("torch", "onnx")]
            if int8 is not None and model is shipped.model and hw == shipped.input_hw:
                dets.append(int8)
            times = measure_latency(dets, frame, reps if width < 1 else max(3, reps // 4))
            for det, t in zip(dets, times, strict=True):
                r = {"width": width, "input_hw": list(hw), "runtime": det.runtime,
                     "params_m": sum(p.numel() for p in model.parameters()) / 1e6, **t}
                log(f"  latency width {width} {hw[0]}x{hw[1]} {det.runtime}: "
                    f"{r['end_to_end_ms']:.1f} ms end to end (best {r['end_to_end_best_ms']:.1f})"
                    f", {r['network_ms']:.1f} ms network (best {r['network_best_ms']:.1f})")
                rows.append(r)
    return rows


def run(det: LedgeDetector, n: int = 550, n_clutter: int = 100, n_alt: int = 100,
        reps: int = 30, full_width: bool = True, seed: int = BENCH_SEED,
        log=print, int8: LedgeDetector | None = None) -> dict[str, Any]:
    """The whole benchmark; returns the JSON-ready report. With ``int8`` (the same network
    on ``runtime="onnx-int8"``) its accuracy on the same frames (``accuracy_int8``) and its
    latency row are added."""
    torch.set_num_threads(det.threads)
    t0 = time.perf_counter()
    samples = render_samples(n, n_clutter, n_alt, seed)
    log(f"rendered {len(samples)} frames in {time.perf_counter() - t0:.0f} s")
    acc = evaluate_samples(det, samples)
    acc8 = evaluate_samples(int8, samples) if int8 is not None else None
    log(f"measuring latency (382x288 frame, {det.threads} threads)")
    lat = _latency_table(det, reps, full_width, det.threads, log, int8)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {"detector": det.name, "input_hw": list(det.input_hw), "load_avg_1min": load,
            "score_threshold": det.config.score_threshold,
            "axis_score_threshold": det.config.axis_score_threshold,
            "axis_window_deg": det.config.axis_window_deg, "threads": det.threads,
            "seed": seed, "n_main": n, "n_clutter": n_clutter, "n_alt": n_alt,
            "accuracy": acc, "latency": lat,
            **({"accuracy_int8": acc8} if acc8 is not None else {})}


def format_report(rep: dict[str, Any]) -> str:
    """Plain-text tables of a :func:`run` report."""
    lines = [f"ledge detector {rep['detector']} (input {rep['input_hw'][0]}x"
             f"{rep['input_hw'][1]}, threshold {rep['score_threshold']}"
             + ("" if rep.get("axis_score_threshold") is None else
                f", {rep['axis_score_threshold']} within {rep['axis_window_deg']:g} deg of an "
                f"image axis") + ")", "",
             f"{'set':34s} {'frames':>6s} {'AP50':>6s} {'recall':>6s} {'FP/neg':>6s} "
             f"{'angle err med':>13s}"]
    for name, m in rep["accuracy"].items():
        lines.append(f"{name:34s} {m['n_frames']:6d} {m['ap50']:6.3f} {m['recall']:6.3f} "
                     f"{m['fp_per_negative']:6.3f} {m['angle_err_median_deg']:11.2f} deg")
    for name, m in rep.get("accuracy_int8", {}).items():
        if name.startswith("source:"):
            lines.append(f"{'int8 ' + name:34s} {m['n_frames']:6d} {m['ap50']:6.3f} "
                         f"{m['recall']:6.3f} {m['fp_per_negative']:6.3f} "
                         f"{m['angle_err_median_deg']:11.2f} deg")
    lines += ["", f"{'width':>5s} {'input':>8s} {'runtime':>9s} {'params M':>8s} "
                  f"{'end-to-end ms (best)':>21s} {'network ms (best)':>18s}"]
    for r in rep["latency"]:
        lines.append(f"{r['width']:5.2f} {r['input_hw'][0]:>4d}x{r['input_hw'][1]:<3d} "
                     f"{r['runtime']:>9s} {r['params_m']:8.2f} {r['end_to_end_ms']:12.1f} "
                     f"({r['end_to_end_best_ms']:6.1f}) {r['network_ms']:10.1f} "
                     f"({r['network_best_ms']:5.1f})")
    return "\n".join(lines)


def cli(argv: list[str]) -> int:
    """``ledgepose bench detector [--n 550] [--json out.json] [--weights best.pt]
    [--threshold T]``."""
    ap = argparse.ArgumentParser(prog="ledgepose bench detector", description=__doc__.split(
        "\n")[0])
    ap.add_argument("--n", type=int, default=550, help="main frames (>= 500 for the report)")
    ap.add_argument("--clutter", type=int, default=100, help="heavy-clutter frames")
    ap.add_argument("--alt", type=int, default=100, help="frames from the other renderer")
    ap.add_argument("--seed", type=int, default=BENCH_SEED)
    ap.add_argument("--weights", type=Path, help="a training best.pt instead of the shipped one")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=30, help="latency repetitions")
    ap.add_argument("--no-full-width", action="store_true", help="skip width 1.0 timings")
    ap.add_argument("--no-int8", action="store_true",
                    help="skip the shipped INT8 model (measured by default when shipped)")
    ap.add_argument("--threshold", type=float, default=None,
                    help="score threshold for recall and false positives (default: the shipped "
                         "manifest's, with --weights too, so that the rows compare; the "
                         "manifest's near-axis threshold applies either way)")
    ap.add_argument("--json", type=Path, default=None, help="write the report here")
    a = ap.parse_args(argv)
    if a.threshold is not None and not 0.0 < a.threshold < 1.0:
        ap.error(f"--threshold must lie in (0, 1), got {a.threshold}")
    try:
        cfg = shipped_detector_config(threads=a.threads, **(
            {} if a.threshold is None else {"score_threshold": a.threshold}))
        det = (LedgeDetector.from_weights(a.weights, runtime="onnx", config=cfg) if a.weights
               else LedgeDetector.from_pretrained(runtime="onnx", config=cfg))
    except ValueError as exc:
        print(f"ledgepose bench detector: {exc}")
        return 1
    int8 = None
    if not (a.weights or a.no_int8):
        try:
            int8 = LedgeDetector.from_pretrained(runtime="onnx-int8", config=cfg)
        except ValueError as exc:
            print(f"no INT8 rows: {exc}")
    rep = run(det, a.n, a.clutter, a.alt, a.reps, not a.no_full_width, a.seed, int8=int8)
    print(format_report(rep))
    print(json.dumps(rep))
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = a.json.with_suffix(a.json.suffix + ".tmp")
        tmp.write_text(json.dumps(rep, indent=1))
        tmp.replace(a.json)
    return 0
