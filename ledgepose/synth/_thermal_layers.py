"""Ray-cast rendering of a scene plan into a temperature image (degrees C, before the sensor).

Each pixel's undistorted ray ``(x, y, 1)`` meets the planes of the scene at known depths:
ground ``Z = A + ground_drop``, roof ``Z = A + roof_drop``, ledge top ``Z = A`` (A the
altitude), and the vertical walls of the parapet in between. In a nadir view the visibility
order of these surfaces is fixed, so they are composited back to front (ground, roof, pipes,
walls, ledge top, occluders), each with its analytic pixel coverage (see
:mod:`ledgepose.synth._thermal_texture`). With ``q = x n_x + y n_y`` and
``p = x d_x + y d_y`` a ray meets depth ``Z`` at ``a = Z p``, ``s = Z q + s_cam``.
"""

from __future__ import annotations

import math

import numpy as np

from ledgepose.camera import Camera
from ledgepose.synth._thermal_optics import Rays, distort_normalized
from ledgepose.synth._thermal_plan import Occluder, Pipe, Plan
from ledgepose.synth._thermal_texture import band, fractal, ramp, texture

__all__ = ["render_temperature"]

F32 = np.float32


class _Ctx:
    """Per-scene ray quantities shared by the layers."""

    def __init__(self, plan: Plan, rays: Rays, camera: Camera):
        geo = plan.geo
        d, n = geo.d, geo.n
        self.plan, self.rays, self.camera = plan, rays, camera
        self.q = rays.x * F32(n[0]) + rays.y * F32(n[1])
        self.p = rays.x * F32(d[0]) + rays.y * F32(d[1])
        self.gq = rays.grad_norm(float(n[0]), float(n[1]))
        self.gp = rays.grad_norm(float(d[0]), float(d[1]))
        self.gq_max = F32(self.gq.max())
        self.f = 0.5 * (camera.fx + camera.fy)
        self.alt = geo.altitude_m
        self.z_roof = geo.altitude_m + plan.roof_drop_m
        self.z_ground = geo.altitude_m + plan.ground_drop_m

    def at(self, z: float) -> tuple[np.ndarray, np.ndarray]:
        """Plane coordinates ``(a, s)`` where the rays meet depth ``z``."""
        return F32(z) * self.p, F32(z) * self.q + F32(self.plan.geo.s_cam_m)

    def end(self, a: np.ndarray, z: float, idx: np.ndarray | None = None) -> np.ndarray | float:
        """Coverage of the building side of its end ``a <= a_end`` (1 when it has no end).

        ``a`` holds all pixels, or the pixels ``idx`` (flat indices) only.
        """
        a_end = self.plan.geo.a_end_m
        if not math.isfinite(a_end):
            return 1.0
        gp = self.gp if idx is None else self.gp.ravel()[idx]
        return ramp((F32(a_end) - a) / (F32(z) * gp))


def _blend(t: np.ndarray, alpha: np.ndarray | float, value: np.ndarray | float) -> None:
    t += alpha * (value - t)


def _ground(c: _Ctx, rng: np.random.Generator) -> np.ndarray:
    plan, z = c.plan, c.z_ground
    a, s = c.at(z)
    ca, sa = F32(math.cos(plan.ground_angle_rad)), F32(math.sin(plan.ground_angle_rad))
    u, v = a * ca - s * sa, a * sa + s * ca
    foot = z / c.f
    g = F32(z) * c.gq
    t = fractal(rng, u, v, 3.0, 1.5 * plan.texture_gain, foot)
    t += F32(plan.t_ground_c)
    veg = fractal(rng, u, v, float(rng.uniform(6, 20)), 1.0, foot)
    veg -= F32(rng.uniform(-0.3, 0.6))
    veg *= F32(2.5)
    t += F32(plan.veg_delta_k) * ramp(veg)
    if plan.road is not None:
        road = band(v, plan.road.s0_m, plan.road.s1_m, g)
        _blend(t, road, F32(plan.t_ground_c + plan.road.delta_k))
        for car in plan.cars:
            du, dv = u - F32(car.u_m), v - F32(car.v_m)
            sdf = np.maximum(np.abs(du) - 2.2, np.abs(dv) - 0.9)
            t += F32(car.delta_k) * ramp(-sdf / g)
    for b in plan.ground_bands:
        t += F32(b.delta_k) * band(s, b.s0_m, b.s1_m, g + F32(b.soft_m))
    return t


def _roof_pattern(c: _Ctx, a: np.ndarray, s: np.ndarray, g: np.ndarray) -> np.ndarray:
    plan = c.plan
    per, amp = F32(plan.roof_pattern_m), F32(plan.roof_pattern_k)
    along, across = (s, a) if plan.roof_pattern_parallel else (a, s)
    kind = plan.roof_kind
    if kind == "tiles":
        row = np.floor(along / per)
        shift = (row % 2) * F32(0.5)
        col = (across / (per * F32(0.8)) + shift) % 1.0
        saw = (along / per) % 1.0 - F32(0.5)
        return amp * saw + F32(0.4) * amp * (ramp((F32(0.04) - np.abs(col - 0.5) * per) / g) - 0.5)
    if kind in ("metal", "membrane", "concrete"):
        width = {"metal": 0.03, "membrane": 0.05, "concrete": 0.015}[kind]
        dist = np.abs((along / per) % 1.0 - F32(0.5)) * per
        sign = F32(1.0 if kind == "metal" else -0.6)
        return sign * amp * ramp((F32(width / 2) - dist) / g)
    return np.zeros_like(a)


def _roof(c: _Ctx, t: np.ndarray, rng: np.random.Generator) -> None:
    plan, z = c.plan, c.z_roof
    a, s = c.at(z)
    g = F32(z) * c.gq
    foot = z / c.f
    gravel = plan.roof_kind == "gravel"
    tr = fractal(rng, a, s, 0.12 if gravel else 2.0, plan.texture_gain * (1.6 if gravel else 1.2),
                 foot)
    tr += F32(plan.t_roof_c)
    tr += _roof_pattern(c, a, s, g)
    for b in plan.roof_bands:
        tr += F32(b.delta_k) * band(s, b.s0_m, b.s1_m, g + F32(b.soft_m))
    alpha = ramp((s + F32(plan.geo.width_m / 2)) / g) * c.end(a, z)
    _blend(t, alpha, tr)
    for pipe in plan.pipes:
        _pipe(c, t, pipe, z)


def _pipe(c: _Ctx, t: np.ndarray, pipe: Pipe, z_roof: float) -> None:
    zp = z_roof - pipe.lift_m - pipe.diameter_m / 2
    r = F32(pipe.diameter_m / 2)
    sp = F32(zp) * c.q + F32(c.plan.geo.s_cam_m)
    idx = np.flatnonzero(np.abs(sp - F32(pipe.s_m)) < r + F32(0.2 + 0.05 * zp))
    if len(idx) == 0:
        return
    ap = F32(zp) * c.p.ravel()[idx]
    sp = sp.ravel()[idx] - ap * F32(math.tan(pipe.skew_rad))
    cov = band(sp, pipe.s_m - r, pipe.s_m + r, F32(zp) * c.gq.ravel()[idx])
    cov *= c.end(ap, zp, idx)
    across = np.clip((sp - F32(pipe.s_m)) / r, -1, 1)
    tf = t.reshape(-1)
    tf[idx] += cov * (F32(pipe.temp_c) + F32(pipe.shade_k) * across - tf[idx])


def _band_pixels(c: _Ctx, q_lo: float, q_hi: float) -> np.ndarray:
    """Flat indices of pixels whose ``q`` lies within ``[q_lo, q_hi]`` plus a 3 px margin."""
    m = F32(3.0) * c.gq_max
    return np.flatnonzero((c.q > F32(q_lo) - m) & (c.q < F32(q_hi) + m))


def _walls(c: _Ctx, t: np.ndarray) -> None:
    plan, geo = c.plan, c.plan.geo
    hw, s_cam = geo.width_m / 2, geo.s_cam_m
    tf = t.reshape(-1)
    if s_cam > hw:  # above the roof: the parapet's inner face is seen
        q_top, q_bot = (hw - s_cam) / c.alt, (hw - s_cam) / c.z_roof
        idx = _band_pixels(c, q_top, q_bot)
        if len(idx) == 0:
            return
        q, g = c.q.ravel()[idx], c.gq.ravel()[idx]
        cov = band(q, q_top, q_bot, g) * c.end(F32(c.alt) * c.p.ravel()[idx], c.alt, idx)
        frac = np.clip((q - F32(q_top)) / F32(q_bot - q_top), 0, 1)
        tw = F32(plan.t_inner_wall_c) + F32(0.3 * (plan.t_roof_c - plan.t_inner_wall_c)) * frac
        tf[idx] += cov * (tw - tf[idx])
    elif s_cam < -hw:  # outside the building: the facade is seen
        q_top, q_bot = (-hw - s_cam) / c.alt, (-hw - s_cam) / c.z_ground
        idx = _band_pixels(c, q_bot, q_top)
        if len(idx) == 0:
            return
        q, p, g = c.q.ravel()[idx], c.p.ravel()[idx], c.gq.ravel()[idx]
        cov = band(q, q_bot, q_top, g) * c.end(F32(c.alt) * p, c.alt, idx)
        zf = F32(-hw - s_cam) / np.maximum(q, F32(1e-6))  # depth where the ray meets the facade
        drop = zf - F32(c.alt)
        frac = np.clip(drop / F32(plan.ground_drop_m), 0, 1)
        tw = F32(plan.t_outer_wall_c) + F32(plan.t_ground_c - plan.t_outer_wall_c) * frac
        floor = (drop - F32(0.9)) % F32(3.0)
        bay = (zf * p) % F32(2.4)
        win = (floor < 1.4) & (bay > 0.5) & (bay < 1.9) & (drop > 0.8)
        tw += F32(plan.window_delta_k) * win
        tf[idx] += cov * (tw - tf[idx])


def _roughness(c: _Ctx, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Edge offsets (metres, + widens) of the ground and roof edges on an ``a`` grid."""
    plan = c.plan
    a_lo, a_hi = float(c.p.min()) * c.alt - 0.1, float(c.p.max()) * c.alt + 0.1
    da = 0.002
    n = int((a_hi - a_lo) / da) + 2
    out = []
    for side in (-1, 1):
        white = rng.standard_normal(n // 8 + 4)
        smooth = np.interp(np.arange(n) / 8.0, np.arange(len(white)), white)
        r = plan.rough_sigma_m * smooth
        grid = a_lo + da * np.arange(n)
        for a0, length, sd, depth in plan.chips:
            if sd == side:
                r -= depth * np.clip(1 - np.abs(grid - a0) / (length / 2), 0, 1) ** 0.3
        out.append(r.astype(np.float32))
    return out[0], out[1], a_lo, da


def _ledge(c: _Ctx, t: np.ndarray, rng: np.random.Generator) -> None:
    plan, z = c.plan, c.alt
    hw = F32(plan.geo.width_m / 2)
    s_full = F32(z) * c.q + F32(plan.geo.s_cam_m)
    idx = np.flatnonzero(np.abs(s_full) < hw + F32(0.03) + F32(3 * z) * c.gq_max)
    r_lo, r_hi, a0, da = _roughness(c, rng)
    tile_draws = rng.uniform(size=3)
    if len(idx) == 0:
        return
    s = s_full.ravel()[idx]
    a = F32(z) * c.p.ravel()[idx]
    k = np.clip(((a - F32(a0)) * F32(1 / da)).astype(np.int32), 0, len(r_lo) - 1)
    g = F32(z) * c.gq.ravel()[idx]
    cov = ramp((s + hw + r_lo[k]) / g) * ramp((hw + r_hi[k] - s) / g) * c.end(a, z, idx)
    tl = texture(int(tile_draws[0] * 4), a, s, 0.4, (tile_draws[1] * 512, tile_draws[2] * 512),
                 level=3 if z / c.f < 0.02 else 1)
    tl *= F32(0.5 * plan.texture_gain)
    tl += F32(plan.t_ledge_c)
    joint = np.abs((a / F32(plan.coping_joint_m)) % 1.0 - F32(0.5)) * F32(plan.coping_joint_m)
    tl += F32(plan.coping_joint_k) * ramp((F32(0.006) - joint) / (F32(z) * c.gp.ravel()[idx]))
    tf = t.reshape(-1)
    tf[idx] += cov * (tl - tf[idx])


def _occluder(c: _Ctx, t: np.ndarray, o: Occluder) -> None:
    cam = c.camera
    box = _occluder_bbox(c, o)
    if box is None:
        return
    u0, v0, u1, v1 = box
    q, p = c.q[v0:v1, u0:u1], c.p[v0:v1, u0:u1]
    g = c.gq[v0:v1, u0:u1]
    ca, sa = F32(math.cos(o.angle_rad)), F32(math.sin(o.angle_rad))
    z_top = o.base_z_m - o.height_m
    shift = math.hypot(abs(o.a_m), abs(o.s_m - c.plan.geo.s_cam_m)) * o.height_m / o.base_z_m
    steps = int(np.clip(math.ceil(shift / max(0.5 * min(o.half_a_m, o.half_s_m), 1e-3)), 1, 16))
    cov_all = np.zeros(q.shape, np.float32)
    cov_top = None
    for z in np.linspace(z_top, o.base_z_m, steps + 1):
        a = F32(z) * p - F32(o.a_m)
        s = F32(z) * q + F32(c.plan.geo.s_cam_m - o.s_m)
        la, ls = a * ca + s * sa, -a * sa + s * ca
        if o.ellipse:
            rr = np.sqrt((la / F32(o.half_a_m)) ** 2 + (ls / F32(o.half_s_m)) ** 2)
            sdf = (rr - 1) * F32(min(o.half_a_m, o.half_s_m))
        else:
            sdf = np.maximum(np.abs(la) - F32(o.half_a_m), np.abs(ls) - F32(o.half_s_m))
        cov = ramp(-sdf / (F32(z) * g))
        if cov_top is None:
            cov_top = cov
            if o.kind in ("person", "ac"):
                hot = ramp((F32(0.35 * min(o.half_a_m, o.half_s_m) * 2) - np.hypot(la, ls))
                           / (F32(z) * g))
        np.maximum(cov_all, cov, out=cov_all)
    value = F32(o.side_c) + F32(o.top_c - o.side_c) * cov_top
    if o.kind in ("person", "ac"):
        value += F32(3.0 if o.kind == "person" else 8.0) * hot * cov_top
    sub = t[v0:v1, u0:u1]
    _blend(sub, cov_all, value)
    del cam


def _occluder_bbox(c: _Ctx, o: Occluder) -> tuple[int, int, int, int] | None:
    geo, cam = c.plan.geo, c.camera
    r = math.hypot(o.half_a_m, o.half_s_m)
    ang = np.linspace(0, 2 * math.pi, 16, endpoint=False)
    pts = []
    for z in (o.base_z_m - o.height_m, o.base_z_m):
        a = o.a_m + r * np.cos(ang)
        s = o.s_m + r * np.sin(ang)
        xy = (a[:, None] * geo.d + (s - geo.s_cam_m)[:, None] * geo.n) / z
        pts.append(xy)
    xy = np.concatenate(pts)
    if np.hypot(xy[:, 0], xy[:, 1]).max() > c.rays.r_valid * 1.5:
        return None
    uv = distort_normalized(xy, cam.dist) * [cam.fx, cam.fy] + [cam.cx, cam.cy]
    u0, v0 = np.floor(uv.min(0)).astype(int) - 3
    u1, v1 = np.ceil(uv.max(0)).astype(int) + 4
    u0, u1 = max(u0, 0), min(u1, cam.width)
    v0, v1 = max(v0, 0), min(v1, cam.height)
    if u1 <= u0 or v1 <= v0:
        return None
    return int(u0), int(v0), int(u1), int(v1)


def render_temperature(plan: Plan, rays: Rays, camera: Camera,
                       rng: np.random.Generator) -> np.ndarray:
    """Scene temperature seen by each pixel, ``(H, W)`` float32 degrees C (no sensor effects)."""
    c = _Ctx(plan, rays, camera)
    t = _ground(c, rng)
    _roof(c, t, rng)
    _walls(c, t)
    _ledge(c, t, rng)
    for o in plan.occluders:
        _occluder(c, t, o)
    return t
