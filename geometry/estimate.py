"""The whole geometry stage in one call: crop -> segments -> merge -> pair search -> sub-pixel
refinement -> back-projection -> :class:`ledgepose.LedgePose`.

Each step is the plain function of its module, configured by its own frozen dataclass;
:class:`GeometryConfig` only bundles them with the crop margin.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numpy as np
import torch
from ledgepose.geometry.boxfit import BoxFrame, make_box_frame
from ledgepose.geometry.cross_section import default_cross_section_model, rerank_order
from ledgepose.geometry.edge_offsets import correct_edges, default_edge_model
from ledgepose.geometry.lines import angle_diff_deg, segment_angles_deg
from ledgepose.geometry.merge import MergeConfig, merge_segments
from ledgepose.geometry.projection import back_project_many, plane_normal, undistort_pixels
from ledgepose.geometry.refine import RefineConfig, correct_wall_edge, refine_edges
from ledgepose.geometry.search import LedgePair, SearchConfig, find_ledges, pixel_width_range
from ledgepose.geometry.segments import SegmentConfig, detect_segments, normalize_roi, roi_bounds

from ledgepose.camera import Camera
from ledgepose.checks import as_numpy_frame, check_positive, describe
from ledgepose.io import robust_normalize, to_scalar
from ledgepose.types import LedgePose

__all__ = ["GeometryConfig", "estimate", "prepare_crop", "check_inputs", "distort_np"]

_CRIT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 60, 1e-12)


@dataclass(frozen=True)
class GeometryConfig:
    """Settings of :func:`estimate`: one config per stage, plus the crop.

    Attributes:
        segments, merge, search, refine: the stage configs.
        crop_margin_frac: the crop grows by this fraction of the box size on every side.
        crop_margin_px: ... and by at least this many pixels.
        use_refine: run :func:`refine_edges` (off: the LSD edges are used as they are).
        refine_max_turn_deg: a pair whose refined edge turned by more than this (degrees)
            from its merged line keeps its unrefined edges, as when the refinement finds no
            support: a long merged line has its angle right, and a refinement that tilts it
            has been pulled by an occluder or a neighbouring band. Chosen on 500 geometry
            bench scenes of seed 1 (83.4 % success without the guard, 84.8 % at 1 deg,
            84.4 / 84.2 / 84.2 % at 2 / 3 / 5 deg) and confirmed on the bench's scenes
            (seed 0: 84.4 -> 85.4 %, orientation failures 16 -> 5;
            ``docs/experiments/s22/refine_guard.py``). ``math.inf``: no guard.
        unrefined_sigma_px: endpoint noise assumed for unrefined edges (uncertainty only).
        sigma_endpoint_scale: the pose's sigmas take each edge endpoint's noise as this
            many times the edge fit's own 1-sigma (:func:`refine_edges`'
            ``endpoint_sigma_px``, or ``unrefined_sigma_px``) ...
        sigma_offset_px: ... plus this 1-sigma of each edge's position as a whole (shared
            by its endpoints: a blurred step, a wall, roughness), pixels
            (:func:`back_project`'s ``offset_sigma_px``). The fit's residuals see only the
            noise along the edge, not such biases: with ``1.0`` and ``0.0`` (the sigmas of
            the fit alone, as until the thirty-sixth session) the right poses' width errors
            were a median 3.4-3.7 sigmas and their orientation errors 1.55 (a calibrated
            1-sigma gives 0.674). The defaults are calibrated on the right poses of 4,000
            rendered scenes (seeds 2-5, true boxes): the scale so the orientation errors'
            median is 0.674 sigmas (an edge's offset does not turn it), then the offset so
            the width errors' is. On seeds 0 and 1 (875 right poses) 59.2 / 82.1 % of the
            width errors and 63.7 / 85.3 % of the orientation errors lie within 1 / 2
            sigmas: the tails are heavier than a Gaussian's
            (``docs/experiments/s36/README.md``). A wrong pose (another pair) lies far
            outside its sigmas: its score, not its sigma, tells it.
        wall_correction: move the nadir-side edge to the top/wall corner when a wall
            broadens its step (:func:`correct_wall_edge`; needs a camera). Off by default:
            on the rendered scenes it lowered the success rate (52 -> 55 % without it;
            79.2 -> 74.8 % on the geometry bench of 2026-12-18).
        edge_offsets: move the nadir-side edge by the shipped learned offset
            (:mod:`ledgepose.geometry.edge_offsets`; needs a camera; skipped when no model
            is shipped).
        edge_offsets_max_px: the largest shift it may apply (pixels).
        undistort_crop: with a distorted camera, work on the crop resampled to undistorted
            pixels (straight edges); off: raw crop, endpoints undistorted at the end.
        box_fit: treat the box as tight around the ledge top and score each candidate by
            how well its strip explains the box (:mod:`ledgepose.geometry.boxfit`); turn it
            off for loose boxes.
        box_fit_delta_px: margin of the grown box of that test (raw pixels).
        coarse_min_width_px: when > 0 and the width range reaches it, a large crop
            (>= ``coarse_min_area_px``) is first searched with LSD at ``coarse_factor`` x
            its scale, and the full-scale LSD runs only when that finds no pair this wide
            scoring >= ``coarse_min_score``. Off by default: measured on 100 rendered
            scenes (CPU time, busy machine) it saved ~18 % with ``coarse_min_score=0`` but
            cost 1.3 points of success, and with a score gate both passes ran too often.
        crop_to_frame: with a distorted camera, the undistorted crop's margin stops at the
            bounding box of the undistorted frame; off (default), it may reach up to half
            the frame's size beyond it, filled by replicating the border. On: a box around
            the whole frame gives a crop of half the pixels (536 x 404 -> 384 x 290 at
            382 x 288), but through the pipeline with the shipped verifier (trained on the
            wider crops) 127 right / 9 false poses of 300 + 300 tuning frames against 135 /
            10, and 120 / 7 against 129 / 6 held out, for about 1 ms a frame less
            (``docs/experiments/s18/seg_eval.sh toframe offframe``, eighteenth session).
        alternatives: how many of the pair search's best candidates are measured
            (:func:`find_ledges`). The best gives the pose; each further one is refined and
            back-projected the same way and goes to the debug dict's ``alternatives``, for a
            caller that can judge poses better than the ranking (the pipeline's verifier:
            ``PipelineConfig.pair_alternatives``). Each costs a refinement and a
            back-projection.
        cross_section: re-rank the pair search's best ``cross_section_candidates`` pairs
            by the shipped cross-section model (:mod:`ledgepose.geometry.cross_section`;
            skipped when no model is shipped) before the best one (and the alternatives)
            are finished and measured (``find_ledges(reorder=...)``); its time counts in the
            ``search`` timing.
        cross_section_candidates: how many pairs it re-ranks (``None``: the model's own
            number).
        cross_section_rule: order them by the model's learned rule when it has one
            (:mod:`ledgepose.geometry.rerank_rule`) and a camera and an altitude are given
            (as in its training); off, or without them: by the profile score minus the
            model's rank weight per place in the search's order.
    """

    segments: SegmentConfig = field(default_factory=SegmentConfig)
    merge: MergeConfig = field(default_factory=MergeConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    crop_margin_frac: float = 0.1
    crop_margin_px: float = 10.0
    use_refine: bool = True
    refine_max_turn_deg: float = 1.0
    unrefined_sigma_px: float = 0.5
    sigma_endpoint_scale: float = 2.38
    sigma_offset_px: float = 0.144
    undistort_crop: bool = True
    wall_correction: bool = False
    edge_offsets: bool = True
    edge_offsets_max_px: float = 3.0
    box_fit: bool = True
    coarse_min_width_px: float = 0.0
    coarse_min_area_px: int = 20000
    coarse_factor: float = 0.5
    coarse_min_score: float = 0.3
    box_fit_delta_px: float = 6.0
    crop_to_frame: bool = False
    alternatives: int = 1
    cross_section: bool = True
    cross_section_candidates: int | None = None
    cross_section_rule: bool = True

    def __post_init__(self) -> None:
        c = self.cross_section_candidates
        if c is not None and (isinstance(c, bool) or not isinstance(c, int) or c < 1):
            raise ValueError(f"cross_section_candidates must be None or an integer >= 1, "
                             f"got {c!r}")
        if isinstance(self.alternatives, bool) or not isinstance(self.alternatives, int) \
                or self.alternatives < 1:
            raise ValueError(f"alternatives must be an integer >= 1, got {self.alternatives!r}")
        for name, zero_ok in (("sigma_endpoint_scale", False), ("sigma_offset_px", True)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0 or (v == 0 and not zero_ok):
                raise ValueError(f"{name} must be a finite number {'>= 0' if zero_ok else '> 0'}"
                                 f", got {v!r}")
        t = self.refine_max_turn_deg
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not t > 0:
            raise ValueError(f"refine_max_turn_deg must be a number > 0 (math.inf: no guard), "
                             f"got {t!r}")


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


def distort_np(camera: Camera, uv: np.ndarray) -> np.ndarray:
    """Ideal (undistorted) pixels ``(..., 2)`` -> raw pixels, OpenCV model, closed form."""
    d = np.zeros(8)
    d[: len(camera.dist)] = camera.dist
    k1, k2, p1, p2, k3, k4, k5, k6 = d
    x = (uv[..., 0] - camera.cx) / camera.fx
    y = (uv[..., 1] - camera.cy) / camera.fy
    r2 = x * x + y * y
    rad = (1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3) / (1 + k4 * r2 + k5 * r2 ** 2 + k6 * r2 ** 3)
    xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd * camera.fx + camera.cx, yd * camera.fy + camera.cy], axis=-1)


@dataclass(frozen=True)
class _Crop:
    """The working image of one estimate: float [0, 1], in undistorted pixels when the
    camera has distortion (so edges are straight), else a plain crop of the raw frame."""

    image: np.ndarray
    origin: np.ndarray            # working-frame pixel of crop pixel (0, 0)
    box: tuple[float, ...]        # the box in crop pixels
    bounds: tuple[int, int, int, int]
    camera: Camera | None = None  # set when the crop is undistorted

    def to_raw(self, lines: np.ndarray) -> np.ndarray:
        """Crop-pixel segments ``(N, 4)`` -> raw frame pixels (endpoints mapped)."""
        pts = np.asarray(lines, np.float64).reshape(-1, 2) + self.origin
        if self.camera is not None:
            pts = distort_np(self.camera, pts)
        return pts.reshape(-1, 4).astype(np.float32)


def _undistorted_bbox(box: tuple[float, ...], camera: Camera, points: int
                      ) -> tuple[float, float, float, float]:
    """``(x0, y0, x1, y1)``: the bounding box, in undistorted pixels, of the raw-pixel box
    ``box``'s outline (``points`` points a side)."""
    t = np.linspace(0.0, 1.0, points)
    x1, y1, x2, y2 = box
    ring = np.concatenate([np.stack([x1 + (x2 - x1) * t, np.full(points, y1)], 1),
                           np.stack([x1 + (x2 - x1) * t, np.full(points, y2)], 1),
                           np.stack([np.full(points, x1), y1 + (y2 - y1) * t], 1),
                           np.stack([np.full(points, x2), y1 + (y2 - y1) * t], 1)])
    und = cv2.undistortPoints(ring.reshape(-1, 1, 2), camera.K, np.asarray(camera.dist),
                              None, None, camera.K, _CRIT).reshape(-1, 2)
    return (float(und[:, 0].min()), float(und[:, 1].min()), float(und[:, 0].max()),
            float(und[:, 1].max()))


def _undistorted_crop(img: np.ndarray, box: tuple[float, ...], camera: Camera,
                      cfg: GeometryConfig) -> _Crop:
    """Resample the box (+ margin) onto undistorted pixels with ``cv2.remap`` (bilinear)."""
    ub = _undistorted_bbox(box, camera, 9)
    bw, bh = ub[2] - ub[0], ub[3] - ub[1]
    mx = max(cfg.crop_margin_frac * bw, cfg.crop_margin_px)
    my = max(cfg.crop_margin_frac * bh, cfg.crop_margin_px)
    if cfg.crop_to_frame:  # no margin beyond what the frame shows (undistorted)
        frame = (-0.5, -0.5, camera.width - 0.5, camera.height - 0.5)
        lo_x, lo_y, hi_x, hi_y = _undistorted_bbox(frame, camera, 33)
    else:  # keep far off-frame regions out
        lim = 0.5 * (camera.width + camera.height)
        lo_x, lo_y, hi_x, hi_y = -lim, -lim, camera.width + lim, camera.height + lim
    x0 = int(np.floor(max(ub[0] - mx, lo_x)))
    y0 = int(np.floor(max(ub[1] - my, lo_y)))
    xe = int(np.ceil(min(ub[2] + mx, hi_x))) + 1
    ye = int(np.ceil(min(ub[3] + my, hi_y))) + 1
    # OpenCV builds the undistorted -> raw map directly: same K, principal point moved to
    # the crop origin (the closed-form model of distort_np, in C++)
    new_k = camera.K.copy()
    new_k[0, 2] -= x0
    new_k[1, 2] -= y0
    mx_, my_ = cv2.initUndistortRectifyMap(camera.K, np.asarray(camera.dist), None, new_k,
                                           (xe - x0, ye - y0), cv2.CV_32FC1)
    src = np.ascontiguousarray(img, dtype=np.float32)
    warped = cv2.remap(src, mx_, my_, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    norm = robust_normalize(warped, *cfg.segments.normalize_pct)
    origin = np.array([x0, y0], np.float64)
    box_c = (ub[0] - x0, ub[1] - y0, ub[2] - x0, ub[3] - y0)
    return _Crop(norm, origin, box_c, (x0, y0, xe, ye), camera)


def _make_crop(img: np.ndarray, box: tuple[float, ...], camera: Camera | None,
               cfg: GeometryConfig) -> _Crop:
    if camera is not None and camera.has_distortion and cfg.undistort_crop:
        return _undistorted_crop(img, box, camera, cfg)
    crop, bounds = prepare_crop(img, box, cfg)
    o = np.array(bounds[:2], np.float64)
    return _Crop(crop, o, (box[0] - o[0], box[1] - o[1], box[2] - o[0], box[3] - o[1]), bounds)


def _width_range(camera: Camera | None, alt: float | None, cfg: SearchConfig
                 ) -> tuple[float, float]:
    if camera is None or alt is None:
        return cfg.width_range_px
    lo, hi = pixel_width_range(camera, alt, cfg.ledge_width_range_m)
    return max(lo, 2.0), hi


def _refined(crop: _Crop, pairs: list[LedgePair], cfg: GeometryConfig
             ) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(edges in crop px, endpoint sigma px) of each pair: refined (all pairs' edges in one
    :func:`refine_edges` call), or as the search gave them where the refinement failed."""
    out = [(torch.as_tensor(p.edges), torch.full((2,), cfg.unrefined_sigma_px,
                                                 dtype=torch.float64)) for p in pairs]
    if not cfg.use_refine:
        return out
    lines = torch.cat([e for e, _ in out])
    ref, det = refine_edges(crop.image, lines, cfg.refine, return_details=True)
    # a pair is kept only when each of its edges had support, none collapsed (an edge
    # fitted to nothing can shrink to a point; its angle is then undefined) and none turned
    # by more than refine_max_turn_deg
    length = torch.hypot(ref[:, 2] - ref[:, 0], ref[:, 3] - ref[:, 1])
    before = torch.hypot(lines[:, 2] - lines[:, 0], lines[:, 3] - lines[:, 1])
    turn = angle_diff_deg(segment_angles_deg(ref.numpy()), segment_angles_deg(lines.numpy()))
    good = (det["weights"].sum(1) > 0) & torch.isfinite(ref).all(1) & (length >= 0.5 * before) \
        & torch.as_tensor(turn <= cfg.refine_max_turn_deg)
    for k in range(len(pairs)):
        if bool(good[2 * k:2 * k + 2].all()):
            out[k] = (ref[2 * k:2 * k + 2], det["endpoint_sigma_px"][2 * k:2 * k + 2])
    return out


def _edges(crop: _Crop, lines: torch.Tensor, sig: torch.Tensor, camera: Camera | None,
           cfg: GeometryConfig, nadir: np.ndarray | None = None,
           debug: dict[str, Any] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """(undistorted edges in frame px, endpoint sigma px) of a pair whose edges in crop px
    (refined by :func:`_refined`) are ``lines``."""
    if cfg.wall_correction and nadir is not None:
        lines = torch.as_tensor(correct_wall_edge(crop.image, lines.numpy(), nadir))
    if debug is not None:
        debug["edges_crop"] = lines.numpy().copy()
    model = default_edge_model() if cfg.edge_offsets and nadir is not None else None
    if model is not None:
        fixed, shift = correct_edges(crop.image, lines.numpy(), nadir, model,
                                     cfg.edge_offsets_max_px)
        lines = torch.as_tensor(fixed, dtype=lines.dtype)
        if debug is not None:
            debug["edge_shift_px"] = shift
    lines = lines + torch.as_tensor(crop.origin, dtype=lines.dtype).repeat(2)
    if crop.camera is None and camera is not None and camera.has_distortion:
        lines = undistort_pixels(lines.reshape(4, 2), camera).reshape(2, 4)
    return lines, sig


def estimate(frame: Any, box: Any, camera: Camera | None = None, altitude_m: float | None = None,
             attitude_deg: Any = None, config: GeometryConfig | None = None,
             prior_deg: float | None = None, return_debug: bool = False) -> Any:
    """Ledge pose inside ``box`` of one thermal frame.

    With a camera that has lens distortion, the box (plus margin) is first resampled onto
    undistorted pixels, so that the ledge edges are straight lines for LSD, merging, the
    search and the refinement; otherwise the raw crop is used.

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
        return_debug: also return a dict with ``segments`` and ``merged`` (raw frame px,
            endpoints mapped), ``pair`` (:class:`LedgePair`, working-crop px),
            ``edges_raw`` (the chosen edges after refinement and the learned near-edge offset,
            raw frame px), ``crop_box``
            (the raw-frame box searched), ``width_range_px``, ``timings_ms`` (per stage),
            the working crop (``crop_image`` float ``(h, w)``, ``crop_origin`` the frame pixel
            of crop pixel (0, 0), undistorted when ``crop_undistorted``; ``nadir_crop`` the nadir
            point in crop px or None), ``edges_crop`` (the refined edges in crop px before
            the learned edge offset) and ``edge_shift_px`` (that offset, when applied);
            ``endpoint_sigma_px`` ``(2,)`` the edge fit's endpoint sigmas and ``fit_sigmas``
            the pose's ``(sigma_orientation_deg, sigma_width_m)`` under that noise alone
            (``None`` without camera or altitude; what the pipeline's pose verifier reads);
            ``alternatives``: with ``config.alternatives`` > 1, the further pairs' dicts
            (``pair``, ``edges_raw``, ``edges_crop``, ``endpoint_sigma_px``, ``fit_sigmas``,
            ``pose`` scored by its pair), best
            first (empty otherwise); ``box_crop`` the box in working-crop px;
            ``cross_section``: when the re-ranking ran, its ``info`` dict
            (:func:`ledgepose.geometry.cross_section.rerank_order`).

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
                             "edges_raw": None, "alternatives": [], "timings_ms": timings}
    t0 = time.perf_counter()
    crop = _make_crop(img, box_t, camera, cfg)
    wr = _width_range(camera, alt, cfg.search)
    debug["width_range_px"] = wr
    debug["crop_box"] = _raw_box(crop)
    pose = None
    if crop.image.size and min(crop.image.shape) >= 3:
        pose = _run(crop, box_t, camera, alt, attitude_deg, prior_deg, wr, cfg, debug, t0,
                    img.shape)
    return (pose, debug) if return_debug else pose


def _nadir(camera: Camera | None, attitude_deg: Any, crop: _Crop) -> np.ndarray | None:
    """Where the plane normal through the camera meets the image, crop pixels (undistorted
    when the crop is; a raw crop is treated as undistorted, good enough for a side test)."""
    if camera is None:
        return None
    n = plane_normal(attitude_deg).numpy()
    uv = np.array([camera.fx * n[0] / n[2] + camera.cx, camera.fy * n[1] / n[2] + camera.cy])
    return uv - crop.origin


def _segment_configs(cfg: GeometryConfig, shape: tuple[int, ...], wr: tuple[float, float]
                     ) -> list[SegmentConfig]:
    """LSD passes to try in turn: on a large crop that may hold a wide ledge, first LSD at a
    coarser scale (its cost scales with the pixels; a wide ledge's edges are found as well
    and are refined at full resolution anyway), then, when that finds no wide pair, LSD at
    the configured scale."""
    sc = cfg.segments
    if (cfg.coarse_min_width_px > 0 and wr[1] >= cfg.coarse_min_width_px
            and shape[0] * shape[1] >= cfg.coarse_min_area_px and "lsd" in sc.detector):
        return [replace(sc, lsd_scale=sc.lsd_scale * cfg.coarse_factor), sc]
    return [sc]


def _box_frame(crop: _Crop, box: tuple[float, ...], cfg: GeometryConfig,
               frame_hw: tuple[int, int]) -> BoxFrame:
    """The raw-frame box as a :class:`BoxFrame` for the crop's working pixels."""
    cam, o = crop.camera, crop.origin

    def to_box(pts: np.ndarray) -> np.ndarray:
        q = np.asarray(pts, np.float64) + o
        return q if cam is None else distort_np(cam, q)

    def to_work(pts: np.ndarray) -> np.ndarray:
        q = np.asarray(pts, np.float64)
        if cam is not None:
            q = cv2.undistortPoints(q.reshape(-1, 1, 2), cam.K, np.asarray(cam.dist), None,
                                    None, cam.K, _CRIT).reshape(-1, 2)
        return q - o

    clip = (-0.5, -0.5, frame_hw[1] - 0.5, frame_hw[0] - 0.5)
    return make_box_frame(box, to_box, to_work, cfg.box_fit_delta_px, clip=clip)


def _raw_box(crop: _Crop) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = crop.bounds
    if crop.camera is None:
        return (float(x0), float(y0), float(x1 - 1), float(y1 - 1))
    ring = crop.to_raw(np.array([[0, 0, x1 - x0 - 1, 0], [0, y1 - y0 - 1, x1 - x0 - 1,
                                                            y1 - y0 - 1]], np.float64))
    pts = ring.reshape(-1, 2)
    return (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()),
            float(pts[:, 1].max()))


def _run(crop: _Crop, box: tuple[float, ...], camera: Camera | None, alt: float | None,
         attitude_deg: Any, prior_deg: float | None, wr: tuple[float, float],
         cfg: GeometryConfig, debug: dict[str, Any], t0: float,
         frame_hw: tuple[int, ...]) -> LedgePose | None:
    timings = debug["timings_ms"]

    def lap(name: str) -> None:
        nonlocal t0
        t1 = time.perf_counter()
        timings[name] = timings.get(name, 0.0) + 1e3 * (t1 - t0)  # summed over passes
        t0 = t1

    nadir = _nadir(camera, attitude_deg, crop)
    bf = _box_frame(crop, box, cfg, frame_hw) if cfg.box_fit else None
    debug["crop_image"], debug["crop_origin"], debug["nadir_crop"] = (
        crop.image, crop.origin, nadir)
    debug["crop_undistorted"] = crop.camera is not None
    debug["box_crop"] = tuple(float(v) for v in crop.box)
    xs = default_cross_section_model() if cfg.cross_section else None
    reorder = None
    if xs is not None:
        # the rule was fitted on searches with a camera and an altitude (a metric width
        # range); without them the profile rule orders the candidates
        use_rule = cfg.cross_section_rule and camera is not None and alt is not None

        def reorder(edges: list[np.ndarray], factors: dict[str, np.ndarray]) -> list[int]:
            order, debug["cross_section"] = rerank_order(
                crop.image, edges, crop.box, nadir, xs, factors if use_rule else None, wr)
            return order

    pairs: list[LedgePair] = []
    for seg_cfg in _segment_configs(cfg, crop.image.shape, wr):
        seg = detect_segments(crop.image, None, seg_cfg)
        debug["segments"] = crop.to_raw(seg)
        lap("segments")
        merged = merge_segments(seg, cfg.merge)
        debug["merged"] = crop.to_raw(merged)
        lap("merge")
        pairs = find_ledges(merged, cfg.search, wr, prior_deg, image=crop.image, box=crop.box,
                            nadir_px=nadir, box_frame=bf, k=cfg.alternatives, reorder=reorder,
                            reorder_k=(cfg.cross_section_candidates or xs.candidates)
                            if xs is not None else 1)
        lap("search")
        if pairs and pairs[0].width_px >= cfg.coarse_min_width_px \
                and pairs[0].score >= cfg.coarse_min_score:
            break  # the coarse pass found a wide ledge: no full-resolution LSD needed
    debug["pair"] = pairs[0] if pairs else None
    if not pairs:
        return None
    with torch.inference_mode():
        refined = _refined(crop, pairs, cfg)
    unds, sigs, dbgs = [], [], []
    for k, pair in enumerate(pairs):
        # the best pair's edges and debug go to ``debug``, the others' to its alternatives
        d: dict[str, Any] = debug if k == 0 else {"pair": pair}
        with torch.inference_mode():
            und, sig = _edges(crop, *refined[k], camera, cfg, nadir, d)
        und = und.clone()
        d["endpoint_sigma_px"] = sig.numpy().copy()
        d["edges_raw"] = (und.numpy().copy() if camera is None or not camera.has_distortion
                          else distort_np(camera, und.numpy().reshape(-1, 2)).reshape(2, 4))
        unds.append(und)
        sigs.append(sig)
        dbgs.append(d)
    lap("refine")
    poses, fit_sigmas = _poses(box, pairs, torch.stack(unds), torch.stack(sigs), camera, alt,
                               attitude_deg, cfg)
    lap("projection")
    for d, s in zip(dbgs, fit_sigmas, strict=True):
        d["fit_sigmas"] = s
    for d, pose in zip(dbgs[1:], poses[1:], strict=True):
        d["pose"] = pose
        debug["alternatives"].append(d)
    return poses[0]


def _poses(box: tuple[float, ...], pairs: list[LedgePair], und: torch.Tensor,
           sig: torch.Tensor, camera: Camera | None, alt: float | None, attitude_deg: Any,
           cfg: GeometryConfig) -> tuple[list[LedgePose], list[tuple[float, float] | None]]:
    """The LedgePose of each pair (``und (K, 2, 4)`` its undistorted edges, ``sig (K, 2)``
    the edge fit's endpoint sigmas; metric fields only with camera and altitude),
    back-projected in one batch, and each pose's ``(sigma_orientation_deg, sigma_width_m)``
    under the fit's own noise alone (``None`` without metric fields)."""
    metric = camera is not None and alt is not None
    if metric:
        fit = sig.numpy()
        # an edge fit without a finite sigma takes the unrefined edges' assumed noise
        fit = np.where(np.isfinite(fit), fit, cfg.unrefined_sigma_px)
        bps = back_project_many(und, camera, alt, attitude_deg, undistorted=True,
                                sigma_px=cfg.sigma_endpoint_scale * fit,
                                offset_sigma_px=cfg.sigma_offset_px, reference_sigma_px=fit)
    else:
        cam = camera or Camera(1.0, 1.0, 0.0, 0.0, 1, 1)
        bps = back_project_many(und, cam, 1.0, undistorted=True)
    out = []
    for pair, e, bp in zip(pairs, und, bps, strict=True):
        edges = tuple(tuple(float(v) for v in row) for row in e.numpy())
        if not metric:
            out.append(LedgePose(box=tuple(box), score=float(pair.score),  # type: ignore
                                 edges=edges, orientation_deg=float(bp.orientation_deg),
                                 width_px=float(bp.width_px)))
            continue
        out.append(LedgePose(
            box=tuple(box), score=float(pair.score), edges=edges,  # type: ignore[arg-type]
            orientation_deg=bp.orientation_deg.item(), width_px=bp.width_px.item(),
            width_m=bp.width_m.item(), yaw_deg=bp.yaw_deg.item(),
            center_m=tuple(bp.center_m.detach().tolist()),  # type: ignore[arg-type]
            sigma_orientation_deg=bp.sigma_orientation_deg, sigma_width_m=bp.sigma_width_m))
    return out, [bp.reference_sigmas for bp in bps]
