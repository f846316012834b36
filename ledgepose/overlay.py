"""Overlay drawing: what the pipeline saw and chose, on the frame, as an RGB uint8 image.

Layers (colours in RGB): detector boxes (orange), the searched crop (magenta), LSD segments
(yellow, thin), merged lines (cyan), the chosen edge pair (green, thick), the ledge axis as an
arrow from the pose centre (red), and the width / orientation text with their 1-sigma
(:func:`overlay_text`).

Coordinates: segments and boxes are raw frame pixels; ``pose.edges`` are undistorted pixels
and are mapped back through ``camera.distort_points`` when a camera with distortion is
given, so they sit on the raw frame. Pixel centres are at integers; with ``scale`` s a pixel
``u`` is drawn at ``(u + 0.5) * s - 0.5``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from ledgepose.camera import Camera
from ledgepose.io import robust_normalize, to_scalar
from ledgepose.types import LedgePose

__all__ = ["draw_overlay", "overlay_text", "COLORS"]

COLORS: dict[str, tuple[int, int, int]] = {
    "detection": (255, 150, 0), "crop": (230, 0, 230), "segment": (240, 230, 40),
    "merged": (0, 220, 255), "edge": (40, 255, 40), "axis": (255, 40, 40),
    "text": (255, 255, 255),
}
_SHIFT = 4  # cv2 sub-pixel drawing: coordinates x 16


def _get(obj: Any, *keys: str) -> Any:
    """First present key/attribute of a debug record (dict or object), else ``None``."""
    for key in keys:
        value = obj.get(key) if isinstance(obj, dict) else getattr(obj, key, None)
        if value is not None:
            return value
    return None


def _pt(u: float, v: float, scale: float) -> tuple[int, int]:
    f = 1 << _SHIFT
    return (int(round(((u + 0.5) * scale - 0.5) * f)), int(round(((v + 0.5) * scale - 0.5) * f)))


def _lines(img: np.ndarray, segs: Any, color: tuple[int, int, int], thick: int,
           scale: float) -> None:
    arr = np.asarray(segs, np.float64).reshape(-1, 4) if segs is not None else np.zeros((0, 4))
    for u1, v1, u2, v2 in arr:
        if np.isfinite([u1, v1, u2, v2]).all():
            cv2.line(img, _pt(u1, v1, scale), _pt(u2, v2, scale), color, thick, cv2.LINE_AA,
                     _SHIFT)


def _box(img: np.ndarray, box: Sequence[float], color: tuple[int, int, int], scale: float) -> None:
    x1, y1, x2, y2 = (float(b) for b in box)
    cv2.rectangle(img, _pt(x1, y1, scale), _pt(x2, y2, scale), color, 1, cv2.LINE_AA, _SHIFT)


def _to_raw(points: np.ndarray, camera: Camera | None) -> np.ndarray:
    if camera is None or not camera.has_distortion:
        return points
    return np.asarray(camera.distort_points(points), np.float64)


def _edges(img: np.ndarray, pose: LedgePose, camera: Camera | None, scale: float) -> None:
    for seg in pose.edges:
        t = np.linspace(0.0, 1.0, 12)[:, None]
        p = np.asarray(seg[:2], np.float64) * (1 - t) + np.asarray(seg[2:], np.float64) * t
        raw = _to_raw(p, camera)
        pts = np.array([_pt(u, v, scale) for u, v in raw], np.int32)
        cv2.polylines(img, [pts], False, COLORS["edge"], 2, cv2.LINE_AA, _SHIFT)


def overlay_text(pose: LedgePose) -> str:
    """The width and orientation of ``pose`` as the overlay writes them, each with its
    calibrated 1-sigma when the pose has one (ASCII ``+/-``: OpenCV's fonts have no
    ``±``), e.g. ``w 0.201+/-0.002 m  31.4+/-0.06 deg``; the width in pixels without a
    camera or an altitude."""
    if pose.width_m is None:
        width = f"w {pose.width_px:.1f} px"
    elif pose.sigma_width_m is not None:
        width = f"w {pose.width_m:.3f}+/-{pose.sigma_width_m:.3f} m"
    else:
        width = f"w {pose.width_m:.3f} m"
    angle = f"{pose.orientation_deg:.1f}"
    if pose.sigma_orientation_deg is not None:
        angle += f"+/-{pose.sigma_orientation_deg:.2f}"
    return f"{width}  {angle} deg"


def _axis_and_text(img: np.ndarray, pose: LedgePose, camera: Camera | None,
                   scale: float) -> None:
    e = np.asarray(pose.edges, np.float64).reshape(4, 2)
    centre = e.mean(0)
    length = max(np.linalg.norm(e[1] - e[0]), np.linalg.norm(e[3] - e[2]))
    t = math.radians(pose.orientation_deg)
    tip = centre + 0.35 * length * np.array([math.cos(t), math.sin(t)])
    c_raw, tip_raw = _to_raw(np.stack([centre, tip]), camera)
    cv2.arrowedLine(img, _pt(*c_raw, scale), _pt(*tip_raw, scale), COLORS["axis"], 2,
                    cv2.LINE_AA, _SHIFT, 0.2)
    text = f"{overlay_text(pose)}  s {pose.score:.2f}"
    org = (6, img.shape[0] - 8)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale / 2 + 0.1, (0, 0, 0), 3,
                cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale / 2 + 0.1,
                COLORS["text"], 1, cv2.LINE_AA)


def _debug_layers(img: np.ndarray, debug: Any, scale: float) -> None:
    """Detector boxes, crops, segments and merged lines from a pipeline or geometry debug."""
    for det in _get(debug, "detections") or []:
        _box(img, det.box, COLORS["detection"], scale)
    geoms = _get(debug, "geometry")
    crops = _get(debug, "crops") or []
    chosen = _get(debug, "chosen")
    if geoms is None:  # a geometry debug record on its own
        geoms, crops, chosen = [debug], [_get(debug, "crop_box", "crop", "box")], 0
    for i, g in enumerate(geoms):
        if g is None or (chosen is not None and i != chosen):
            continue
        _lines(img, _get(g, "segments"), COLORS["segment"], 1, scale)
        _lines(img, _get(g, "merged", "merged_lines", "lines"), COLORS["merged"], 1, scale)
    for i, crop in enumerate(crops):
        if crop is not None and (chosen is None or i == chosen):
            _box(img, crop, COLORS["crop"], scale)


def draw_overlay(frame: Any, pose: LedgePose | None = None, debug: Any = None,
                 camera: Camera | None = None, scale: int = 2) -> np.ndarray:
    """Draw the pipeline's view of one frame.

    Args:
        frame: the thermal frame (any form :func:`ledgepose.io.to_scalar` accepts).
        pose: the pose to draw (edges, axis arrow, width text), or ``None``.
        debug: a :class:`ledgepose.pipeline.PipelineDebug` or geometry's debug record
            (segments, merged lines, crop), or ``None``.
        camera: maps the undistorted pose edges back onto the raw frame when it has
            distortion.
        scale: integer upscaling of the output, so thin lines stay legible.

    Returns:
        ``(H * scale, W * scale, 3)`` uint8 RGB.
    """
    if not (isinstance(scale, int) and scale >= 1):
        raise ValueError(f"scale must be an integer >= 1, got {scale!r}")
    grey = (robust_normalize(to_scalar(frame)) * 255.0 + 0.5).astype(np.uint8)
    h, w = grey.shape
    img = cv2.resize(grey, (w * scale, h * scale), interpolation=cv2.INTER_LINEAR)
    img = np.ascontiguousarray(np.repeat(img[..., None], 3, axis=2))
    if debug is not None:
        _debug_layers(img, debug, scale)
    if pose is not None:
        if debug is None:
            _box(img, pose.box, COLORS["crop"], scale)
        _edges(img, pose, camera, scale)
        _axis_and_text(img, pose, camera, scale)
    else:
        cv2.putText(img, "no ledge", (6, h * scale - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    COLORS["text"], 1, cv2.LINE_AA)
    return img
