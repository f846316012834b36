"""The whole geometry stage in one call: crop -> segments -> merge -> pair search -> sub-pixel
refinement -> back-projection -> :class:`ledgepose.LedgePose`.

Each step is the plain function of its module, configured by its own frozen dataclass;
:class:`GeometryConfig` only bundles them with the crop margin.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ledgepose.camera import Camera
from ledgepose.checks import as_numpy_frame, check_positive, describe
from ledgepose.geometry.merge import MergeConfig, merge_segments
from ledgepose.geometry.projection import back_project, plane_normal, undistort_pixels
from ledgepose.geometry.refine import RefineConfig, fit_lines, refine_edges
from ledgepose.geometry.search import LedgePair, SearchConfig, find_ledge, pixel_width_range
from ledgepose.geometry.segments import SegmentConfig, detect_segments, normalize_roi, roi_bounds
from ledgepose.io import robust_normalize, to_scalar
from ledgepose.types import LedgePose

__all__ = ["GeometryConfig", "estimate", "prepare_crop", "check_inputs"]


@dataclass(frozen=True)
class GeometryConfig:
    """Settings of :func:`estimate`: one config per stage, plus the crop.

    Attributes:
        segments, merge, search, refine: the stage configs.
        crop_margin_frac: the crop grows by this fraction of the box size on every side.
        crop_margin_px: ... and by at least this many pixels.
        use_refine: run :func:`refine_edges` (off: the LSD edges are used as they are).
        unrefined_sigma_px: endpoint noise assumed for unrefined edges (uncertainty only).
    """

    segments: SegmentConfig = field(default_factory=SegmentConfig)
    merge: MergeConfig = field(default_factory=MergeConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    crop_margin_frac: float = 0.1
    crop_margin_px: float = 4.0
    use_refine: bool = True
    unrefined_sigma_px: float = 0.5


def check_inputs(frame: Any, box: Any, camera: Any, altitude_m: Any, attitude_deg: Any,
                 prior_deg: Any) -> tuple[np.ndarray, tuple[float, ...], float | None]:
    """Validate the arguments of :func:`estimate`; returns (scalar frame, box, altitude)."""
    img = to_scalar(as_numpy_frame(frame, "frame"), "frame")
    box_t = normalize_roi(box, "box")
    if camera is not None:
        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a ledgepose.Camera or None, got {describe(camera)}")
        if (camera.height, camera.width) != img.shape:
            raise ValueError(f"camera is {camera.width}x{camera.height} but frame has shape "
                             f"{img.shape} (H, W)")
    alt = check_positive(altitude_m, "altitude_m", allow_none=True)
    plane_normal(attitude_deg)  # raises on a bad attitude
    if prior_deg is not None:
        try:
            ok = math.isfinite(float(prior_deg))
        except (TypeError, ValueError):
            raise TypeError(f"prior_deg must be a number or None, got {describe(prior_deg)}") \
                from None
        if not ok:
            raise ValueError(f"prior_deg must be finite, got {prior_deg!r}")
    return img, box_t, alt


def prepare_crop(img: np.ndarray, box: tuple[float, ...], cfg: GeometryConfig
                 ) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """The box grown by the margin, clipped to the frame, robustly normalised to [0, 1]."""
    bw, bh = box[2] - box[0], box[3] - box[1]
    mx = max(cfg.crop_margin_frac * bw, cfg.crop_margin_px)
    my = max(cfg.crop_margin_frac * bh, cfg.crop_margin_px)
    x0, y0, x1, y1 = roi_bounds((box[0] - mx, box[1] - my, box[2] + mx, box[3] + my), img.shape)
    crop = img[y0:y1, x0:x1]
    if crop.size == 0 or min(crop.shape) < 3 or not np.isfinite(crop).any():
        return np.zeros((0, 0), np.float32), (x0, y0, x1, y1)
    return robust_normalize(crop, *cfg.segments.normalize_pct), (x0, y0, x1, y1)


def _width_range(camera: Camera | None, alt: float | None, cfg: SearchConfig
                 ) -> tuple[float, float]:
    if camera is None or alt is None:
        return cfg.width_range_px
    lo, hi = pixel_width_range(camera, alt, cfg.ledge_width_range_m)
    return max(lo, 2.0), hi


def _undistorted_edges(crop: np.ndarray, pair: LedgePair, origin: np.ndarray,
                       camera: Camera | None, cfg: GeometryConfig
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(raw edges in frame px, undistorted edges, endpoint sigma px) of the chosen pair."""
    raw = torch.as_tensor(pair.edges + np.tile(origin, 2))
    if not cfg.use_refine:
        und = raw if camera is None else undistort_pixels(raw.reshape(4, 2), camera).reshape(2, 4)
        return raw, und, torch.full((2,), cfg.unrefined_sigma_px, dtype=torch.float64)
    lines, det = refine_edges(crop, pair.edges, cfg.refine, return_details=True)
    if (det["weights"].sum(1) <= 0).any():
        und = raw if camera is None else undistort_pixels(raw.reshape(4, 2), camera).reshape(2, 4)
        return raw, und, torch.full((2,), cfg.unrefined_sigma_px, dtype=torch.float64)
    shift = torch.as_tensor(origin, dtype=lines.dtype)
    raw = lines + shift.repeat(2)
    if camera is None or not camera.has_distortion:
        return raw, raw, det["endpoint_sigma_px"]
    pts = det["points"] + shift
    m, k = pts.shape[:2]
    pts_u = undistort_pixels(pts.reshape(-1, 2), camera).reshape(m, k, 2)
    ends_u = undistort_pixels((det["ends"] + shift).reshape(-1, 2), camera).reshape(m, 2, 2)
    und, sig = fit_lines(pts_u, det["weights"], ends_u)
    return raw, und, sig.clamp_min(cfg.refine.min_sigma_px)


def estimate(frame: Any, box: Any, camera: Camera | None = None, altitude_m: float | None = None,
             attitude_deg: Any = None, config: GeometryConfig | None = None,
             prior_deg: float | None = None, return_debug: bool = False) -> Any:
    """Ledge pose inside ``box`` of one thermal frame.

    Args:
        frame: ``(H, W)`` thermal frame (uint16 counts, uint8, float degC) or ``(H, W, 3)``
            RGB palette export.
        box: ``(x1, y1, x2, y2)`` raw-frame pixels around the ledge (a detector's box); the
            search runs in the box grown by ``config.crop_margin_*``.
        camera: optional :class:`ledgepose.Camera` of this frame (undistortion, metric output).
        altitude_m: camera-to-ledge-plane distance along the optical axis; with ``camera``
            it sets the pixel width range and enables the metric fields.
        attitude_deg: optional ``(roll, pitch)`` (see :mod:`ledgepose.geometry.projection`).
        config: :class:`GeometryConfig`.
        prior_deg: expected orientation (e.g. the detector's angle head), degrees.
        return_debug: also return a dict with ``segments`` and ``merged`` (frame px),
            ``pair`` (:class:`LedgePair`, crop px), ``edges_raw`` (chosen edges after
            refinement, raw frame px), ``crop_box`` (x0, y0, x1, y1), ``width_range_px``
            and ``timings_ms`` (per stage).

    Returns:
        :class:`ledgepose.LedgePose`, or ``None`` when no ledge is found (not an error);
        ``(pose, debug)`` with ``return_debug``. Metric fields are ``None`` without camera
        or altitude.

    Raises:
        TypeError / ValueError: bad arguments (named in the message).
    """
    cfg = config or GeometryConfig()
    if not isinstance(cfg, GeometryConfig):
        raise TypeError(f"config must be a GeometryConfig or None, got {describe(cfg)}")
    img, box_t, alt = check_inputs(frame, box, camera, altitude_m, attitude_deg, prior_deg)
    timings: dict[str, float] = {}
    debug: dict[str, Any] = {"segments": np.zeros((0, 4), np.float32),
                             "merged": np.zeros((0, 4), np.float32), "pair": None,
                             "edges_raw": None, "timings_ms": timings}
    t0 = time.perf_counter()
    crop, bounds = prepare_crop(img, box_t, cfg)
    origin = np.array(bounds[:2], np.float64)
    debug["crop_box"] = tuple(float(b) for b in bounds)
    wr = _width_range(camera, alt, cfg.search)
    debug["width_range_px"] = wr
    pose = None
    if crop.size:
        pose = _run(crop, origin, box_t, camera, alt, attitude_deg, prior_deg, wr, cfg,
                    debug, t0)
    return (pose, debug) if return_debug else pose


def _run(crop: np.ndarray, origin: np.ndarray, box: tuple[float, ...], camera: Camera | None,
         alt: float | None, attitude_deg: Any, prior_deg: float | None,
         wr: tuple[float, float], cfg: GeometryConfig, debug: dict[str, Any],
         t0: float) -> LedgePose | None:
    timings = debug["timings_ms"]

    def lap(name: str) -> None:
        nonlocal t0
        t1 = time.perf_counter()
        timings[name] = 1e3 * (t1 - t0)
        t0 = t1

    seg = detect_segments(crop, None, cfg.segments)
    debug["segments"] = seg + np.tile(origin, 2).astype(np.float32)
    lap("segments")
    merged = merge_segments(seg, cfg.merge)
    debug["merged"] = merged + np.tile(origin, 2).astype(np.float32)
    lap("merge")
    box_c = (box[0] - origin[0], box[1] - origin[1], box[2] - origin[0], box[3] - origin[1])
    pair = find_ledge(merged, cfg.search, wr, prior_deg, image=crop, box=box_c)
    debug["pair"] = pair
    lap("search")
    if pair is None:
        return None
    with torch.inference_mode():
        raw, und, sig = _undistorted_edges(crop, pair, origin, camera, cfg)
    debug["edges_raw"] = raw.numpy().copy()
    lap("refine")
    pose = _pose(box, pair, und, sig, camera, alt, attitude_deg)
    lap("projection")
    return pose


def _pose(box: tuple[float, ...], pair: LedgePair, und: torch.Tensor, sig: torch.Tensor,
          camera: Camera | None, alt: float | None, attitude_deg: Any) -> LedgePose:
    """Assemble the LedgePose (metric fields only with camera and altitude)."""
    und = und.detach().clone()
    edges = tuple(tuple(float(v) for v in e) for e in und.numpy())
    if camera is None or alt is None:
        cam = camera or Camera(1.0, 1.0, 0.0, 0.0, 1, 1)
        bp = back_project(und, cam, 1.0, undistorted=True)
        return LedgePose(box=tuple(box), score=float(pair.score), edges=edges,  # type: ignore
                         orientation_deg=float(bp.orientation_deg), width_px=float(bp.width_px))
    bp = back_project(und, camera, alt, attitude_deg, undistorted=True, sigma_px=sig.numpy())
    return LedgePose(
        box=tuple(box), score=float(pair.score), edges=edges,  # type: ignore[arg-type]
        orientation_deg=bp.orientation_deg.item(), width_px=bp.width_px.item(),
        width_m=bp.width_m.item(), yaw_deg=bp.yaw_deg.item(),
        center_m=tuple(bp.center_m.detach().tolist()),  # type: ignore[arg-type]
        sigma_orientation_deg=bp.sigma_orientation_deg, sigma_width_m=bp.sigma_width_m)
