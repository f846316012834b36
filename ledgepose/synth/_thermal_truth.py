"""Ground truth of a rendered ledge, computed from the scene geometry (never from pixels).

Ledge coordinates on the ledge-top plane ``Z = altitude``: ``a`` along the axis
``d = (cos yaw, sin yaw)``, ``s`` across it along ``n = (-sin yaw, cos yaw)``; the ledge top is
``-w/2 <= s <= w/2, a <= a_end``; the camera centre projects to ``(a, s) = (0, s_cam)``, so the
centre-line point nearest to the optical axis is ``a = 0, s = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ledgepose.camera import Camera
from ledgepose.synth._thermal_optics import Rays, distort_normalized

__all__ = ["StripGeometry", "strip_truth", "mod180"]

_N_SAMPLES = 1201
_REFINE = 64


@dataclass(frozen=True)
class StripGeometry:
    """Where the ledge top is: plane geometry in the camera frame (metres, radians)."""

    altitude_m: float
    yaw_rad: float
    width_m: float
    s_cam_m: float
    a_end_m: float = math.inf

    @property
    def d(self) -> np.ndarray:
        return np.array([math.cos(self.yaw_rad), math.sin(self.yaw_rad)])

    @property
    def n(self) -> np.ndarray:
        return np.array([-math.sin(self.yaw_rad), math.cos(self.yaw_rad)])

    def normalized(self, a: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Plane coordinates -> normalised ray coordinates ``(N, 2)``."""
        a, s = np.broadcast_arrays(np.asarray(a, np.float64), np.asarray(s, np.float64))
        xy = a[..., None] * self.d + (s - self.s_cam_m)[..., None] * self.n
        return (xy / self.altitude_m).reshape(-1, 2)

    def plane(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalised ray coordinates ``(N, 2)`` -> plane ``(a, s)`` at the ledge top."""
        p = xy * self.altitude_m  # (no matmul: BLAS threads thrash on a busy machine)
        d, n = self.d, self.n
        return p[:, 0] * d[0] + p[:, 1] * d[1], p[:, 0] * n[0] + p[:, 1] * n[1] + self.s_cam_m


def mod180(angle_deg: float) -> float:
    """Angle folded into ``[0, 180)`` (never 180.0 from float rounding)."""
    out = angle_deg % 180.0
    return 0.0 if out >= 180.0 else float(out)


def _to_pixels(camera: Camera, xy: np.ndarray, r_valid: float) -> tuple[np.ndarray, np.ndarray]:
    """Normalised ideal coordinates -> distorted pixels, and a mask of points inside the frame."""
    uv = distort_normalized(xy, camera.dist) * [camera.fx, camera.fy] + [camera.cx, camera.cy]
    inside = ((np.hypot(xy[:, 0], xy[:, 1]) <= r_valid)
              & (uv[:, 0] >= -0.5) & (uv[:, 0] <= camera.width - 0.5)
              & (uv[:, 1] >= -0.5) & (uv[:, 1] <= camera.height - 0.5))
    return uv, inside


def _longest_run(mask: np.ndarray) -> tuple[int, int] | None:
    if not mask.any():
        return None
    m = np.concatenate([[0], mask.astype(np.int8), [0]])
    starts, ends = np.nonzero(np.diff(m) == 1)[0], np.nonzero(np.diff(m) == -1)[0]
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k] - 1)


def _refine(camera: Camera, geo: StripGeometry, s: float, a_in: float, a_out: float,
            r_valid: float) -> float:
    """The last visible ``a`` between an inside and an outside sample (two 64-point passes)."""
    for _ in range(2):
        t = np.linspace(a_in, a_out, _REFINE)
        inside = _to_pixels(camera, geo.normalized(t, s), r_valid)[1]
        if inside.all():
            return float(a_out)
        k = int(np.argmin(inside))  # first outside sample (inside[0] is True)
        a_in, a_out = t[k - 1], t[k]
    return float(a_in)


def _edge_extent(camera: Camera, geo: StripGeometry, s: float, a: np.ndarray,
                 r_valid: float) -> tuple[float, float] | None:
    """Visible ``a``-interval of the edge line ``s`` (frame and ledge end), or None."""
    inside = _to_pixels(camera, geo.normalized(a, s), r_valid)[1]
    run = _longest_run(inside)
    if run is None:
        return None
    i0, i1 = run
    a0 = a[i0] if i0 == 0 else _refine(camera, geo, s, a[i0], a[i0 - 1], r_valid)
    a1 = a[i1] if i1 == len(a) - 1 else _refine(camera, geo, s, a[i1], a[i1 + 1], r_valid)
    return float(a0), float(a1)


def _box(camera: Camera, geo: StripGeometry, a: np.ndarray, rays: Rays, ends_px: np.ndarray
         ) -> tuple[float, float, float, float] | None:
    """Tight xyxy box (distorted pixels, clipped to the frame) of the visible ledge top."""
    hw = geo.width_m / 2
    pts = [geo.normalized(a, -hw), geo.normalized(a, hw)]
    if math.isfinite(geo.a_end_m):
        pts.append(geo.normalized(geo.a_end_m, np.linspace(-hw, hw, 401)))
    pts.append((ends_px - [camera.cx, camera.cy]) / [camera.fx, camera.fy])
    uv, inside = _to_pixels(camera, np.concatenate(pts), rays.r_valid * 1.001)
    w, h = camera.width, camera.height
    ba, bs = geo.plane(rays.border_xy)
    in_strip = (np.abs(bs) <= hw) & (ba <= geo.a_end_m)
    cand = np.concatenate([uv[inside], rays.border_uv[in_strip]])
    if len(cand) == 0:
        return None
    x1, y1 = np.clip(cand.min(0), -0.5, [w - 0.5, h - 0.5])
    x2, y2 = np.clip(cand.max(0), -0.5, [w - 0.5, h - 0.5])
    return float(x1), float(y1), float(x2), float(y2)


def strip_truth(camera: Camera, geo: StripGeometry, rays: Rays,
                min_visible_px: float = 0.0) -> dict | None:
    """Truth of the visible ledge top, or None when either edge is not (enough) in the frame.

    Args:
        camera: the true camera (with its distortion).
        geo: the strip geometry.
        rays: the camera's rays (fold guard radius, undistorted frame border).
        min_visible_px: both edges must be visible over at least this many undistorted pixels.

    Returns:
        dict with ``box``, ``edges`` (undistorted px), ``orientation_deg``, ``width_px``,
        ``width_m``, ``center_m``, ``yaw_deg``.
    """
    r_valid = rays.r_valid
    a_big = 2.0 * geo.altitude_m * r_valid + abs(geo.s_cam_m) + geo.width_m
    a = np.linspace(-a_big, min(a_big, geo.a_end_m), _N_SAMPLES)
    f = np.array([camera.fx, camera.fy])
    c = np.array([camera.cx, camera.cy])
    edges = []
    for s in (-geo.width_m / 2, geo.width_m / 2):
        ext = _edge_extent(camera, geo, s, a, r_valid)
        if ext is None:
            return None
        ends = geo.normalized(np.array(ext), np.array([s, s])) * f + c
        if np.hypot(*(ends[1] - ends[0])) < max(min_visible_px, 1e-9):
            return None
        edges.append(tuple(float(v) for v in ends.ravel()))
    box = _box(camera, geo, a, rays, np.array(edges).reshape(-1, 2))
    if box is None:
        return None
    e = geo.d * f
    e /= np.linalg.norm(e)
    p1, p2 = np.array(edges[0][:2]), np.array(edges[1][:2])
    width_px = abs(e[0] * (p2 - p1)[1] - e[1] * (p2 - p1)[0])
    center = -geo.s_cam_m * geo.n
    return {
        "box": box,
        "edges": tuple(edges),
        "orientation_deg": mod180(math.degrees(math.atan2(e[1], e[0]))),
        "width_px": float(width_px),
        "width_m": float(geo.width_m),
        "center_m": (float(center[0]), float(center[1]), float(geo.altitude_m)),
        "yaw_deg": mod180(math.degrees(geo.yaw_rad)),
    }
