"""Optics and sensor of the thermal scene renderer: lens distortion sampling, per-pixel rays,
and the microbolometer chain (blur, vignetting, fixed-pattern and temporal noise, 14-bit ADC,
Optris counts).

Conventions: pixels u right, v down, pixel centres at integers; normalised ray coordinates
``x = X / Z``, ``y = Y / Z`` in the camera frame (X right, Y down, Z optical axis). Distortion
is the OpenCV model ``(k1, k2, p1, p2, k3)``, the same one :class:`ledgepose.Camera` uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from ledgepose.camera import Camera

__all__ = ["Rays", "distort_normalized", "pixel_rays", "sample_camera", "apply_sensor",
           "undistort_pixels"]

_COARSE_STEP_PX = 8


def distort_normalized(xy: np.ndarray, dist: tuple[float, ...]) -> np.ndarray:
    """Apply OpenCV distortion to normalised coordinates. Shape ``(N, 2)`` -> ``(N, 2)``."""
    k1, k2, p1, p2, k3 = (tuple(dist) + (0.0,) * 5)[:5]
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], -1)


def undistort_pixels(uv: np.ndarray, camera: Camera) -> np.ndarray:
    """Distorted pixels ``(N, 2)`` -> normalised undistorted coordinates ``(N, 2)`` float64."""
    uv = np.ascontiguousarray(np.asarray(uv, np.float64).reshape(-1, 1, 2))
    if not camera.has_distortion:
        out = (uv[:, 0] - [camera.cx, camera.cy]) / [camera.fx, camera.fy]
        return out
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 1e-11)
    d = np.asarray(camera.dist, np.float64)
    return cv2.undistortPoints(uv, camera.K, d, criteria=crit)[:, 0].astype(np.float64)


@dataclass(frozen=True)
class Rays:
    """Per-pixel undistorted rays of one camera.

    Attributes:
        x, y: ``(H, W)`` float32 normalised ray coordinates of each pixel centre.
        jac: ``(4, h, w)`` float32 ``dx/du, dx/dv, dy/du, dy/dv`` on the coarse grid (or
            ``(4, 1, 1)`` constants without distortion); only used to turn a distance on a
            plane into pixels for the width of the coverage ramps.
        r_valid: undistorted normalised radius beyond which points are certainly outside the
            frame (a little beyond the frame corners); guards against the fold of strong
            barrel distortion when projecting geometry.
        border_uv, border_xy: ``(N, 2)`` points on the frame border (every 1 px, distorted
            pixels) and their undistorted normalised coordinates.
    """

    x: np.ndarray
    y: np.ndarray
    jac: np.ndarray
    r_valid: float
    border_uv: np.ndarray
    border_xy: np.ndarray

    def grad_norm(self, dir_x: float, dir_y: float) -> np.ndarray:
        """``|d(x*dir_x + y*dir_y)/d(u, v)|`` per pixel, float32 ``(H, W)``."""
        gu = self.jac[0] * dir_x + self.jac[2] * dir_y
        gv = self.jac[1] * dir_x + self.jac[3] * dir_y
        g = np.sqrt(gu * gu + gv * gv).astype(np.float32)
        h, w = self.x.shape
        if g.shape == (1, 1):
            return np.full((h, w), g[0, 0], np.float32)
        s = _COARSE_STEP_PX
        up = cv2.resize(g, (g.shape[1] * s, g.shape[0] * s), interpolation=cv2.INTER_LINEAR)
        return np.ascontiguousarray(up[16:16 + h, 16:16 + w])


def _frame_border(x: np.ndarray, y: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Points on the frame border (pixel edges ``-0.5`` and ``W - 0.5``, every 1 px) and their
    rays: linear extrapolation from the first two pixel rows/columns (error ~1e-4 px), plus
    the four corners exactly."""
    h, w = x.shape
    u, v = np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)
    pts, rays = [], []
    for uv, r in (
        (np.stack([u, np.full(w, -0.5)], -1), (1.5 * x[0] - 0.5 * x[1], 1.5 * y[0] - 0.5 * y[1])),
        (np.stack([u, np.full(w, h - 0.5)], -1),
         (1.5 * x[-1] - 0.5 * x[-2], 1.5 * y[-1] - 0.5 * y[-2])),
        (np.stack([np.full(h, -0.5), v], -1),
         (1.5 * x[:, 0] - 0.5 * x[:, 1], 1.5 * y[:, 0] - 0.5 * y[:, 1])),
        (np.stack([np.full(h, w - 0.5), v], -1),
         (1.5 * x[:, -1] - 0.5 * x[:, -2], 1.5 * y[:, -1] - 0.5 * y[:, -2])),
    ):
        pts.append(uv)
        rays.append(np.stack(r, -1).astype(np.float64))
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    pts.append(corners)
    rays.append(undistort_pixels(corners, camera))
    return np.concatenate(pts), np.concatenate(rays)


def _cr_weights(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    i0 = np.floor(t).astype(int)
    f = t - i0
    w = np.stack([((-f + 2) * f - 1) * f / 2, ((3 * f - 5) * f * f + 2) / 2,
                  ((-3 * f + 4) * f + 1) * f / 2, (f - 1) * f * f / 2])
    return i0 - 1, w


def _catmull_rom(n_out: int, origin: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Catmull-Rom taps for output pixels ``0..n_out-1`` from nodes at ``origin + step i``.

    Returns ``(first node index (n_out,), weights (4, n_out))``. Catmull-Rom (a = -0.5)
    reproduces quadratics exactly; OpenCV's bicubic (a = -0.75) does not even reproduce a
    linear ramp, and ``cv2.remap`` quantises positions to 1/32 px of the source grid.
    """
    return _cr_weights((np.arange(n_out) - origin) / step)


def _interp2(coarse: np.ndarray, taps_u: tuple, taps_v: tuple) -> np.ndarray:
    """Separable Catmull-Rom upsampling by gathers (no BLAS: it thrashes on a loaded box)."""
    iu, wu = taps_u
    iv, wv = taps_v
    tmp = sum(coarse[:, iu + k] * wu[k] for k in range(4)).astype(np.float32)
    wv = wv.astype(np.float32)
    out = tmp[iv] * wv[0][:, None]
    for k in range(1, 4):
        out += tmp[iv + k] * wv[k][:, None]
    return out


def _interpolated_rays(camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays by exact undistortion on a coarse grid (nodes ``8 i - 12.5`` px) and Catmull-Rom
    interpolation; also the coarse Jacobian (for :meth:`Rays.grad_norm`)."""
    w, h = camera.width, camera.height
    s = _COARSE_STEP_PX
    nu, nv = (w + 32) // s + 2, (h + 32) // s + 2
    gu = s * np.arange(nu) - 12.5
    gv = s * np.arange(nv) - 12.5
    guu, gvv = np.meshgrid(gu, gv)
    xy = undistort_pixels(np.stack([guu.ravel(), gvv.ravel()], -1), camera)
    coarse = xy.reshape(nv, nu, 2)
    tu, tv = _catmull_rom(w, -12.5, s), _catmull_rom(h, -12.5, s)
    x = _interp2(coarse[..., 0], tu, tv)
    y = _interp2(coarse[..., 1], tu, tv)
    cx, cy = coarse[..., 0], coarse[..., 1]
    jac = np.stack([np.gradient(cx, axis=1), np.gradient(cx, axis=0),
                    np.gradient(cy, axis=1), np.gradient(cy, axis=0)]) / s
    return x, y, jac.astype(np.float32)


_LUT_SIZE = 4096


def _is_radial(camera: Camera) -> bool:
    d = tuple(camera.dist) + (0.0,) * 5
    return d[2] == 0.0 and d[3] == 0.0 and all(v == 0.0 for v in d[5:])


def _radial_lut(camera: Camera, r_max: float) -> np.ndarray:
    """``F(r_d) = r_u / r_d`` on ``_LUT_SIZE`` distorted radii in ``[0, r_max]`` (Newton on
    the radial polynomial ``r_d = r_u (1 + k1 r_u^2 + k2 r_u^4 + k3 r_u^6)``)."""
    k1, k2, _, _, k3 = (tuple(camera.dist) + (0.0,) * 5)[:5]
    rd = np.linspace(0.0, r_max, _LUT_SIZE)
    ru = rd * (1 - k1 * rd * rd)  # first-order inverse, then Newton (quadratic convergence)
    for _ in range(8):
        r2 = ru * ru
        g = ru * (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) - rd
        dg = 1 + r2 * (3 * k1 + r2 * (5 * k2 + r2 * 7 * k3))
        ru -= g / dg
    f = np.ones_like(rd)
    f[1:] = ru[1:] / rd[1:]
    return f


@lru_cache(maxsize=4)
def _zeros(h: int, w: int) -> np.ndarray:
    z = np.zeros((h, w), np.float32)
    z.flags.writeable = False
    return z


def _radial_rays(camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays of a purely radial lens: ``(x, y) = (x_d, y_d) F(r_d)`` with ``F`` from a 4096-entry
    table (``cv2.remap`` lookup, error < 0.002 px); also the coarse Jacobian (nodes
    ``8 i - 12.5`` px, for :meth:`Rays.grad_norm`)."""
    w, h = camera.width, camera.height
    s = _COARSE_STEP_PX
    nu, nv = (w + 32) // s + 2, (h + 32) // s + 2
    gu, gv = s * np.arange(nu) - 12.5, s * np.arange(nv) - 12.5
    r_max = 1.01 * math.hypot(max(abs(gu[0] - camera.cx), abs(gu[-1] - camera.cx)) / camera.fx,
                              max(abs(gv[0] - camera.cy), abs(gv[-1] - camera.cy)) / camera.fy)
    lut = _radial_lut(camera, r_max)
    xd = ((np.arange(w) - camera.cx) / camera.fx).astype(np.float32)[None, :]
    yd = ((np.arange(h) - camera.cy) / camera.fy).astype(np.float32)[:, None]
    r = np.sqrt(xd * xd + yd * yd)
    r *= np.float32((_LUT_SIZE - 1) / r_max)
    table = np.repeat(lut.astype(np.float32)[None], 2, 0)  # two rows: no border handling
    f = cv2.remap(table, r, _zeros(h, w), cv2.INTER_LINEAR)
    x, y = xd * f, yd * f
    cxd = ((gu - camera.cx) / camera.fx)[None, :]
    cyd = ((gv - camera.cy) / camera.fy)[:, None]
    fc = np.interp(np.hypot(cxd, cyd), np.linspace(0.0, r_max, _LUT_SIZE), lut)
    cx, cy = cxd * fc, cyd * fc
    jac = np.stack([np.gradient(cx, axis=1), np.gradient(cx, axis=0),
                    np.gradient(cy, axis=1), np.gradient(cy, axis=0)]) / s
    return x, y, jac.astype(np.float32)


@lru_cache(maxsize=8)
def pixel_rays(camera: Camera) -> Rays:
    """Undistorted normalised ray of every pixel centre of ``camera`` (cached per camera:
    the arrays are shared, never write to them).

    Without distortion this is exact and closed-form. A purely radial lens (the renderer's)
    uses a radial lookup table; any other lens OpenCV's iterative undistortion on a coarse
    grid (every 8 px) and Catmull-Rom interpolation
    (error well below 0.01 px for the smooth lens models sampled here; tested).
    """
    w, h = camera.width, camera.height
    if not camera.has_distortion:
        u = np.arange(w, dtype=np.float32)
        v = np.arange(h, dtype=np.float32)
        x = np.broadcast_to((u - camera.cx) / camera.fx, (h, w)).astype(np.float32)
        y = np.broadcast_to(((v - camera.cy) / camera.fy)[:, None], (h, w)).astype(np.float32)
        jac = np.array([1.0 / camera.fx, 0.0, 0.0, 1.0 / camera.fy],
                       np.float32).reshape(4, 1, 1)
    elif _is_radial(camera):
        x, y, jac = _radial_rays(camera)
    else:
        x, y, jac = _interpolated_rays(camera)
    border, border_xy = _frame_border(x, y, camera)
    r_border = float(np.hypot(border_xy[:, 0], border_xy[:, 1]).max())
    for arr in (x, y, jac, border, border_xy):
        arr.flags.writeable = False  # shared through the cache
    return Rays(x, y, jac, 1.05 * r_border, border, border_xy)


def _distortion_is_monotonic(camera: Camera, dist: tuple[float, ...]) -> bool:
    """The radial map must increase well past the frame corner (no fold inside the frame)."""
    w, h = camera.width, camera.height
    r_corner = np.hypot(max(camera.cx + 0.5, w - 0.5 - camera.cx) / camera.fx,
                        max(camera.cy + 0.5, h - 0.5 - camera.cy) / camera.fy)
    r = np.linspace(0.0, 2.5 * r_corner, 600)
    rd = np.hypot(*distort_normalized(np.stack([r, np.zeros_like(r)], -1), dist).T)
    reach = np.nonzero(rd >= 1.15 * r_corner)[0]
    if len(reach) == 0:
        return False
    slope = np.diff(rd[: reach[0] + 1]) / np.diff(r[: reach[0] + 1])
    return bool(slope.min() > 0.35)


def sample_camera(rng: np.random.Generator, preset: str, config: Any) -> Camera:
    """The true camera of one scene: preset intrinsics, jittered, plus a random lens distortion.

    ``k1`` is drawn from ``config.k1_range_wide`` for lenses whose corner ray is wider than
    ~24 deg off-axis, else from ``config.k1_range_narrow``; small ``k2, p1, p2`` are added.
    The draw is shrunk until the radial map does not fold inside the frame.
    """
    cam = Camera.preset(preset)
    j = config.intrinsics_jitter_frac
    f = 1.0 + rng.uniform(-j, j)
    cam = replace(cam, fx=cam.fx * f, fy=cam.fy * f * (1.0 + rng.uniform(-j, j) / 4),
                  cx=cam.cx + rng.uniform(-1, 1) * config.principal_jitter_px,
                  cy=cam.cy + rng.uniform(-1, 1) * config.principal_jitter_px)
    draws = rng.uniform(size=2), rng.normal(size=3)
    if not config.distortion:
        return cam
    r_corner = np.hypot(cam.width / 2 / cam.fx, cam.height / 2 / cam.fy)
    lo, hi = config.k1_range_wide if r_corner > 0.45 else config.k1_range_narrow
    k1 = lo + (hi - lo) * draws[0][0]
    k2 = 0.1 * abs(k1) * draws[1][0]
    p1 = p2 = 0.0  # decentring is negligible in practice; a radial lens renders faster
    for _ in range(20):
        dist = (k1, k2, p1, p2, 0.0)
        if _distortion_is_monotonic(cam, dist):
            return replace(cam, dist=dist)
        k1, k2 = 0.8 * k1, 0.8 * k2
    return cam


@dataclass(frozen=True)
class SensorDraw:
    """The sensor parameters drawn for one frame (recorded in the truth)."""

    blur_sigma_px: float
    blur_aspect: float
    sharpen_k: float
    vignetting_k: float
    gradient_k: tuple[float, float]
    fpn_col_k: float
    netd_k: float
    dead_pixels: int


def _optics(temp_c: np.ndarray, draw: SensorDraw) -> np.ndarray:
    """Gaussian PSF (slightly anisotropic) and, sometimes, the camera's edge enhancement.

    Both filters are symmetric, so the 50 % crossing of a straight edge does not move.
    """
    sx = draw.blur_sigma_px
    t = cv2.GaussianBlur(temp_c, (0, 0), sx, sigmaY=sx * draw.blur_aspect,
                         borderType=cv2.BORDER_REPLICATE)
    if draw.sharpen_k:
        low = cv2.GaussianBlur(t, (0, 0), 2.0 * sx, borderType=cv2.BORDER_REPLICATE)
        t += np.float32(draw.sharpen_k) * (t - low)
    return t


def _draw_sensor(rng: np.random.Generator, config: Any) -> SensorDraw:
    return SensorDraw(
        blur_sigma_px=float(rng.uniform(*config.blur_sigma_px_range)),
        blur_aspect=float(np.exp(rng.uniform(-0.2, 0.2))),
        sharpen_k=float(rng.uniform(0.2, 0.8)) * float(rng.uniform() < config.sharpen_prob),
        vignetting_k=float(rng.uniform(*config.vignetting_k_range)),
        gradient_k=(float(rng.normal(0, config.gradient_k_std)),
                    float(rng.normal(0, config.gradient_k_std))),
        fpn_col_k=float(rng.uniform(*config.fpn_column_k_range)),
        netd_k=float(rng.uniform(*config.netd_k_range)),
        dead_pixels=int(rng.poisson(config.dead_pixel_rate)))


def apply_sensor(temp_c: np.ndarray, rng: np.random.Generator, config: Any
                 ) -> tuple[np.ndarray, SensorDraw]:
    """Optics (blur, edge enhancement), vignetting and a NUC-drift gradient, column/row
    fixed-pattern noise, temporal noise, dead pixels, 14-bit ADC, Optris counts.

    Args:
        temp_c: ``(H, W)`` float32 scene temperature (degrees C) at the detector.
        config: the scene config (ranges of the sensor parameters).

    Returns:
        ``(counts (H, W) uint16 = 10 * T + 1000, the drawn sensor parameters)``.
    """
    h, w = temp_c.shape
    draw = _draw_sensor(rng, config)
    t = _optics(temp_c, draw)
    t += draw.vignetting_k * _radius2(h, w)
    gu = np.linspace(-0.5, 0.5, w, dtype=np.float32) * np.float32(draw.gradient_k[0])
    gv = np.linspace(-0.5, 0.5, h, dtype=np.float32) * np.float32(draw.gradient_k[1])
    t += (rng.standard_normal(w, dtype=np.float32) * draw.fpn_col_k + gu)[None, :]
    t += (rng.standard_normal(h, dtype=np.float32) * (0.3 * draw.fpn_col_k) + gv)[:, None]
    t += _noise_crop(rng, h, w) * np.float32(draw.netd_k)
    if draw.dead_pixels:
        t[rng.integers(0, h, draw.dead_pixels), rng.integers(0, w, draw.dead_pixels)] = (
            rng.choice(np.asarray(config.adc_range_c, np.float32), draw.dead_pixels))
    t_min, t_max = config.adc_range_c
    lsb = (t_max - t_min) / (2**14 - 1)
    code = np.clip(np.rint((t - np.float32(t_min)) * np.float32(1 / lsb)), 0, 2**14 - 1)
    # ADC code -> degrees C -> Optris counts 10 * T + 1000 (ledgepose.io.celsius_to_counts),
    # folded into one affine map in float32.
    counts = np.rint(code * np.float32(10 * lsb) + np.float32(10 * t_min + 1000))
    return np.clip(counts, 0, 65535).astype(np.uint16), draw


_NOISE_SIZE = 1024


@lru_cache(maxsize=1)
def _noise_bank() -> np.ndarray:
    """A fixed 1024x1024 field of unit Gaussian noise (drawing 110k normals costs ~2 ms)."""
    return np.random.default_rng(7).standard_normal((_NOISE_SIZE, _NOISE_SIZE), np.float32)


def _noise_crop(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Unit white noise ``(h, w)``: a random crop of the bank, randomly flipped."""
    bank = _noise_bank()
    if h > _NOISE_SIZE or w > _NOISE_SIZE:
        return rng.standard_normal((h, w), dtype=np.float32)
    i, j = rng.integers(0, _NOISE_SIZE - h + 1), rng.integers(0, _NOISE_SIZE - w + 1)
    crop = bank[i:i + h, j:j + w]
    fu, fv = rng.integers(2, size=2)
    return crop[:: -1 if fv else 1, :: -1 if fu else 1]


_R2_CACHE: dict[tuple[int, int], np.ndarray] = {}


def _radius2(h: int, w: int) -> np.ndarray:
    """Squared radius from the frame centre, 1 at the corners (cached per size)."""
    if (h, w) not in _R2_CACHE:
        v, u = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((u - (w - 1) / 2) ** 2 + (v - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 +
                                                                ((h - 1) / 2) ** 2)
        _R2_CACHE[(h, w)] = r2.astype(np.float32)
    return _R2_CACHE[(h, w)]
