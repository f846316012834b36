"""``ledgepose bench geometry``: the geometry stage against two baselines on rendered scenes.

Each scene (``ledgepose.synth.thermal.render_scene(scene_seed(seed, i), negative=False)``)
is handed to every method with its true box, true camera and true altitude. Rows: this
stage (:func:`ledgepose.geometry.estimate`), the paper read literally
(:func:`ledgepose.geometry.paper_baseline`) and Canny + HoughLinesP
(:func:`ledgepose.geometry.hough_baseline`); a fourth, labelled row ``geometry_truthprior``
is this stage given an angle prior that is the *true* orientation plus N(0, 3 deg) noise (a
stand-in for the detector's angle head; it uses truth, the main row does not); a fifth,
``geometry_no_edge_offset``, is this stage without the learned near-edge offset
(:mod:`ledgepose.geometry.edge_offsets`), so its effect is measured in the same run; a
sixth, ``geometry_no_cross_section``, is this stage without the learned cross-section
re-ranking (:mod:`ledgepose.geometry.cross_section`), likewise; a seventh,
``geometry_no_rerank_rule``, is this stage with the re-ranking's learned rule off
(:mod:`ledgepose.geometry.rerank_rule`; the profile score minus the rank weight per place
orders the candidates, as until the thirty-second session); an eighth,
``geometry_fit_sigmas``, is this stage with the poses' sigmas from the edge fit's noise
alone (``GeometryConfig(sigma_endpoint_scale=1, sigma_offset_px=0)``, as until the
thirty-sixth session): the same poses, other sigmas. A scene
succeeds when a pose is returned with orientation error < 2 deg and width error < 10 %.
Error statistics are over the scenes where the method returned a pose (``found``); time is
the median wall time of one call, one thread (``torch.set_num_threads(1)``,
``cv2.setNumThreads(1)``). How honest the sigmas are: the share of the right poses whose
width error and orientation error lie within 1 and 2 of their own sigmas (68.3 and 95.4 %
for a calibrated Gaussian).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["cli", "run_bench", "format_table", "METHODS"]

METHODS: tuple[str, ...] = ("geometry", "paper_literal", "canny_hough", "geometry_truthprior",
                            "geometry_no_edge_offset", "geometry_no_cross_section",
                            "geometry_no_rerank_rule", "geometry_fit_sigmas")
PRIOR_NOISE_DEG = 3.0


def _methods() -> dict[str, Callable[..., Any]]:
    from functools import partial

    from ledgepose.geometry import GeometryConfig, estimate, hough_baseline, paper_baseline

    return {"geometry": estimate, "paper_literal": paper_baseline, "canny_hough": hough_baseline,
            "geometry_truthprior": estimate,
            "geometry_no_edge_offset": partial(estimate,
                                               config=GeometryConfig(edge_offsets=False)),
            "geometry_no_cross_section": partial(estimate,
                                                 config=GeometryConfig(cross_section=False)),
            "geometry_no_rerank_rule": partial(estimate,
                                               config=GeometryConfig(cross_section_rule=False)),
            "geometry_fit_sigmas": partial(estimate, config=GeometryConfig(
                sigma_endpoint_scale=1.0, sigma_offset_px=0.0))}


def _truth_prior(truth: Any, seed: int) -> float:
    """The true orientation plus N(0, PRIOR_NOISE_DEG): a stand-in for the detector's angle
    head, used only by the row ``geometry_truthprior`` (which therefore uses truth)."""
    noise = np.random.default_rng([int(seed), 7]).normal(0.0, PRIOR_NOISE_DEG)
    return float((truth.orientation_deg + noise) % 180.0)


def _errors(pose: Any, truth: Any) -> dict[str, float]:
    """The pose's errors, and each against its own sigma (``nan`` without one)."""
    d = abs((pose.orientation_deg - truth.orientation_deg + 90.0) % 180.0 - 90.0)
    w = abs(pose.width_m - truth.width_m)
    c = float(np.linalg.norm(np.asarray(pose.center_m) - np.asarray(truth.center_m)))

    def z(err: float, sigma: float | None) -> float:
        return err / sigma if sigma else float("nan")

    return {"orientation_err_deg": float(d), "width_rel_err": float(w / truth.width_m),
            "center_err_m": c, "orientation_z": z(d, pose.sigma_orientation_deg),
            "width_z": z(w, pose.sigma_width_m)}


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    found = [r for r in rows if r["found"]]
    ok = [r["found"] and r["orientation_err_deg"] < 2.0 and r["width_rel_err"] < 0.10
          for r in rows]

    def pct(key: str, q: float) -> float | None:
        vals = [r[key] for r in found]
        return float(np.percentile(vals, q)) if vals else None

    right = [r for r, k in zip(rows, ok, strict=True) if k]

    def within(key: str, k: float) -> float | None:
        vals = np.array([r[key] for r in right], np.float64)
        return float(np.mean(vals < k)) if len(vals) else None

    return {"n": len(rows), "success": float(np.mean(ok)) if rows else 0.0,
            "found": len(found) / max(len(rows), 1),
            "orientation_err_deg_median": pct("orientation_err_deg", 50),
            "orientation_err_deg_p95": pct("orientation_err_deg", 95),
            "width_rel_err_median": pct("width_rel_err", 50),
            "width_rel_err_p95": pct("width_rel_err", 95),
            "center_err_m_median": pct("center_err_m", 50),
            "width_within_1_2_sigma": [within("width_z", 1.0), within("width_z", 2.0)],
            "orientation_within_1_2_sigma": [within("orientation_z", 1.0),
                                             within("orientation_z", 2.0)],
            "ms_per_crop_median": float(np.median([r["ms"] for r in rows])) if rows else None}


def run_bench(n: int = 500, seed: int = 0, methods: tuple[str, ...] = METHODS,
              progress: bool = False) -> dict[str, Any]:
    """Render ``n`` positive scenes and measure every method on each; returns the report."""
    import cv2
    import torch

    from ledgepose.synth.thermal import render_scene, scene_seed

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    fns = _methods()
    per: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
    for i in range(n):
        sc = render_scene(scene_seed(seed, i), negative=False)
        truth = sc.ledge
        for m in methods:
            kw = {"prior_deg": _truth_prior(truth, sc.seed)} if m == "geometry_truthprior" else {}
            t0 = time.perf_counter()
            pose = fns[m](sc.frame, truth.box, camera=sc.camera, altitude_m=sc.altitude_m, **kw)
            ms = 1e3 * (time.perf_counter() - t0)
            row: dict[str, Any] = {"scene": i, "seed": sc.seed, "family": sc.family,
                                   "ms": ms, "found": pose is not None}
            if pose is not None:
                row.update(_errors(pose, truth))
            per[m].append(row)
        if progress and (i + 1) % 50 == 0:
            print(f"  {i + 1}/{n} scenes", flush=True)
    return {"n": n, "seed": seed, "summary": {m: _summary(per[m]) for m in methods},
            "scenes": per}


def format_table(report: dict[str, Any]) -> str:
    """Markdown table of the summary rows."""
    head = ("| method | success | found | orient. err median / p95 (deg) | "
            "width rel. err median / p95 | centre err median (m) | ms / crop (median) | "
            "right poses within 1 / 2 sigma: width; orientation |")
    lines = [head, "|---|---|---|---|---|---|---|---|"]

    def f(v: Any, spec: str) -> str:
        return "-" if v is None else format(v, spec)

    def cover(pair: list[float | None]) -> str:
        return " / ".join(f(None if v is None else 100 * v, ".0f") for v in pair) + " %"

    for m, s in report["summary"].items():
        lines.append(
            f"| {m} | {100 * s['success']:.1f} % | {100 * s['found']:.1f} % | "
            f"{f(s['orientation_err_deg_median'], '.3f')} / "
            f"{f(s['orientation_err_deg_p95'], '.3f')} | "
            f"{f(s['width_rel_err_median'], '.2%')} / {f(s['width_rel_err_p95'], '.2%')} | "
            f"{f(s['center_err_m_median'], '.4f')} | {f(s['ms_per_crop_median'], '.2f')} | "
            f"{cover(s['width_within_1_2_sigma'])}; {cover(s['orientation_within_1_2_sigma'])} |")
    return "\n".join(lines)


def cli(argv: list[str]) -> int:
    """``ledgepose bench geometry --n 500 [--json out.json] [--seed S]``."""
    ap = argparse.ArgumentParser(prog="ledgepose bench geometry",
                                 description="Geometry stage vs baselines on rendered scenes.")
    ap.add_argument("--n", type=int, default=500, help="number of scenes (default 500)")
    ap.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    ap.add_argument("--json", type=Path, default=None, help="write the full report here")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error("--n must be >= 1")
    report = run_bench(args.n, args.seed, progress=not args.quiet)
    print(f"ledgepose bench geometry --n {args.n} --seed {args.seed}")
    print(format_table(report))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps(report, indent=1))
        tmp.replace(args.json)
    return 0
