"""Ray-cast rendering of a scene plan into a temperature image (degrees C, before the sensor).

Each pixel's undistorted ray ``(x, y, 1)`` meets the planes of the scene at known depths:
ground ``Z = A + ground_drop``, roof ``Z = A + roof_drop``, ledge top ``Z = A`` (A the
altitude), and the vertical walls of the parapet in between. In a nadir view the visibility
order of these surfaces is fixed: ground, facade, then the building's bands across the ledge
(ledge top, inner wall, roof with its pipes), then upright occluders, each with its analytic
pixel coverage (see :mod:`ledgepose.synth._thermal_texture`). With ``q = x n_x + y n_y`` and
``p = x d_x + y d_y`` a ray meets depth ``Z`` at ``a = Z p``, ``s = Z q + s_cam``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ledgepose.camera import Camera
from ledgepose.synth._thermal_optics import Rays, distort_normalized
from ledgepose.synth._thermal_plan import Occluder, Patch, Pipe, Plan
from ledgepose.synth._thermal_texture import band, frac, fractal, ramp, texture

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


def _half(a: np.ndarray) -> np.ndarray:
    """2x2 block mean: the value at the block centre for a smooth field."""
    return F32(0.25) * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2])


def _ground(c: _Ctx, rng: np.random.Generator) -> np.ndarray:
    """The ground far below, rendered at half resolution (its rays are the 2x2 block means,
    so ``cv2.resize`` back is aligned) and upsampled: none of its edges carry truth."""
    h, w = c.q.shape
    if h % 2 or w % 2:
        return _ground_at(c, rng, c.q, c.p, c.gq)
    t = _ground_at(c, rng, _half(c.q), _half(c.p), F32(2.0) * _half(c.gq))
    return cv2.resize(t, (w, h), interpolation=cv2.INTER_LINEAR)


def _patch_cover(pt: Patch, u: np.ndarray, v: np.ndarray, g: np.ndarray) -> np.ndarray:
    ca, sa = F32(math.cos(pt.angle_rad)), F32(math.sin(pt.angle_rad))
    du, dv = u - F32(pt.u_m), v - F32(pt.v_m)
    lu, lv = du * ca + dv * sa, dv * ca - du * sa
    if pt.ellipse:
        rr = np.sqrt((lu * F32(1 / pt.half_u_m)) ** 2 + (lv * F32(1 / pt.half_v_m)) ** 2)
        sdf = (rr - F32(1)) * F32(min(pt.half_u_m, pt.half_v_m))
    else:
        sdf = np.maximum(np.abs(lu) - F32(pt.half_u_m), np.abs(lv) - F32(pt.half_v_m))
    return ramp(-sdf / (g + F32(pt.soft_m)))


def _ground_at(c: _Ctx, rng: np.random.Generator, q: np.ndarray, p: np.ndarray,
               gq: np.ndarray) -> np.ndarray:
    plan, z = c.plan, c.z_ground
    a, s = F32(z) * p, F32(z) * q + F32(plan.geo.s_cam_m)
    ca, sa = F32(math.cos(plan.ground_angle_rad)), F32(math.sin(plan.ground_angle_rad))
    u, v = a * ca - s * sa, a * sa + s * ca
    foot = z / c.f
    g = F32(z) * gq
    t = fractal(rng, u, v, 3.0, 1.5 * plan.texture_gain, foot)
    t += F32(plan.t_ground_c)
    veg = fractal(rng, u, v, float(rng.uniform(6, 20)), 1.0, foot)
    veg -= F32(rng.uniform(-0.3, 0.6))
    veg *= F32(rng.uniform(2.5, 8.0))  # lawn/paving boundaries, soft to crisp
    t += F32(plan.veg_delta_k) * ramp(veg)
    if plan.road is not None:
        r0, r1 = plan.road.s0_m, plan.road.s1_m
        if plan.sidewalk_m:
            walk = band(v, r0 - plan.sidewalk_m, r1 + plan.sidewalk_m, g)
            _blend(t, walk, F32(plan.t_ground_c + plan.sidewalk_k))
        road = band(v, r0, r1, g)
        _blend(t, road, F32(plan.t_ground_c + plan.road.delta_k))
        if plan.road_marking_k:  # dashed centre line (reflective paint: cooler by day)
            mid = 0.5 * (plan.road.s0_m + plan.road.s1_m)
            dash = ramp((frac(u * F32(1 / 6.0)) - F32(0.5)) * F32(6.0) / g)
            t += F32(plan.road_marking_k) * band(v, mid - 0.07, mid + 0.07, g) * dash
    for patch in plan.patches:
        t += F32(patch.delta_k) * _patch_cover(patch, u, v, g)
    for b in plan.ground_bands:
        t += F32(b.delta_k) * band(s, b.s0_m, b.s1_m, g + F32(b.soft_m))
    return t


def _roof_pattern(c: _Ctx, a: np.ndarray, s: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Periodic roof structure: tile rows, metal standing seams, membrane welds, joints."""
    plan = c.plan
    per, amp = F32(plan.roof_pattern_m), F32(plan.roof_pattern_k)
    if amp == 0:
        return np.zeros_like(a)
    along, across = (s, a) if plan.roof_pattern_parallel else (a, s)
    kind = plan.roof_kind
    x = along * (F32(1) / per)
    if kind == "tiles":
        shift = frac(np.floor(x) * F32(0.5)) * F32(0.5)  # odd rows offset by half a tile
        col = frac(across * (F32(1.25) / per) + shift) - F32(0.5)
        saw = frac(x) - F32(0.5)
        gap = ramp((F32(0.02) - np.abs(col) * per) / g) - F32(0.5)
        return amp * (saw + F32(0.4) * gap)
    if kind in ("metal", "membrane", "concrete"):
        width = {"metal": 0.03, "membrane": 0.05, "concrete": 0.015}[kind]
        dist = np.abs(frac(x) - F32(0.5)) * per
        sign = F32(1.0 if kind == "metal" else -0.6)
        return sign * amp * ramp((F32(width / 2) - dist) / g)
    return np.zeros_like(a)


def _roof_field(c: _Ctx, rng: np.random.Generator, where: np.ndarray) -> np.ndarray:
    """Roof temperature (pattern, bands, patches, pipes), computed at the flat pixel indices
    ``where`` (where the roof can be seen) and ``t_roof`` elsewhere; ``(H, W)`` float32."""
    plan, z = c.plan, c.z_roof
    flat_a = F32(z) * c.p.reshape(-1)[where]
    flat_s = F32(z) * c.q.reshape(-1)[where] + F32(plan.geo.s_cam_m)
    flat_g = F32(z) * c.gq.reshape(-1)[where]
    gravel = plan.roof_kind == "gravel"
    flat_t = fractal(rng, flat_a, flat_s, 0.1 if gravel else 2.0,
                     plan.texture_gain * (0.7 if gravel else 1.2), z / c.f)
    flat_t += F32(plan.t_roof_c)
    flat_t += _roof_pattern(c, flat_a, flat_s, flat_g)
    pad = 3.0 * z * float(c.gq_max)  # three pixels, in metres on the roof
    for b in plan.roof_bands:
        idx = np.flatnonzero(np.abs(flat_s - F32(0.5 * (b.s0_m + b.s1_m)))
                             < F32(0.5 * (b.s1_m - b.s0_m) + 2 * b.soft_m + pad))
        flat_t[idx] += F32(b.delta_k) * band(flat_s[idx], b.s0_m, b.s1_m,
                                             flat_g[idx] + F32(b.soft_m))
    for pt in plan.roof_patches:  # repairs, and shadows of objects standing on the roof
        r = math.hypot(pt.half_u_m, pt.half_v_m) + 2 * pt.soft_m + pad
        idx = np.flatnonzero((np.abs(flat_a - F32(pt.u_m)) < F32(r))
                             & (np.abs(flat_s - F32(pt.v_m)) < F32(r)))
        flat_t[idx] += F32(pt.delta_k) * _patch_cover(pt, flat_a[idx], flat_s[idx], flat_g[idx])
    if plan.roof_edge_k:  # warm/cool margin along the parapet (sheltered, heat-soaked)
        hw = plan.geo.width_m / 2
        idx = np.flatnonzero(flat_s < F32(hw + plan.roof_edge_len_m))
        margin = F32(1) - (flat_s[idx] - F32(hw)) * F32(1 / plan.roof_edge_len_m)
        flat_t[idx] += F32(plan.roof_edge_k) * np.clip(margin, 0, 1)
    tr = np.full(c.q.shape, F32(plan.t_roof_c))
    tr.reshape(-1)[where] = flat_t
    for pipe in plan.pipes:
        _pipe(c, tr, pipe, z)
    return tr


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


def _facade(c: _Ctx, t: np.ndarray) -> None:
    """The outer wall, seen when the camera is outside the building (``s_cam < -w/2``).

    Composited from its bottom edge on; the building band later paints over its top edge.
    """
    plan, geo = c.plan, c.plan.geo
    hw, s_cam = geo.width_m / 2, geo.s_cam_m
    if s_cam >= -hw:
        return
    q_top, q_bot = (-hw - s_cam) / c.alt, (-hw - s_cam) / c.z_ground
    idx = _band_pixels(c, q_bot, q_top)
    if len(idx) == 0:
        return
    q, p, g = c.q.ravel()[idx], c.p.ravel()[idx], c.gq.ravel()[idx]
    cov = ramp((q - F32(q_bot)) / g) * c.end(F32(c.alt) * p, c.alt, idx)
    zf = F32(-hw - s_cam) / np.maximum(q, F32(1e-6))  # depth where the ray meets the facade
    drop = np.clip(zf - F32(c.alt), 0, None)
    down = np.clip(drop / F32(plan.ground_drop_m), 0, 1)
    tw = F32(plan.t_outer_wall_c) + F32(plan.t_ground_c - plan.t_outer_wall_c) * down
    if plan.window_delta_k:
        floor = frac((drop - F32(0.9)) * F32(1 / 3.0)) * F32(3.0)
        bay = frac(zf * p * F32(1 / 2.4)) * F32(2.4)
        win = (floor < 1.4) & (bay > 0.5) & (bay < 1.9) & (drop > 0.8)
        tw += F32(plan.window_delta_k) * win
    tf = t.reshape(-1)
    tf[idx] += cov * (tw - tf[idx])


def _roughness(c: _Ctx, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Edge offsets (metres, + widens) of the ground and roof edges on an ``a`` grid."""
    plan = c.plan
    a_lo, a_hi = float(c.p.min()) * c.alt - 0.1, float(c.p.max()) * c.alt + 0.1
    da = 0.002
    n = int((a_hi - a_lo) / da) + 2
    out = []
    grid = a_lo + da * np.arange(n)
    for side in (-1, 1):
        coarse = rng.standard_normal(n // 20 + 4)  # wander correlated over ~4 cm
        fine = rng.standard_normal(n // 4 + 4)
        r = plan.rough_sigma_m * (np.interp(np.arange(n) / 20.0, np.arange(len(coarse)), coarse)
                                  + 0.4 * np.interp(np.arange(n) / 4.0, np.arange(len(fine)),
                                                    fine))
        for a0, length, sd, depth in plan.chips:
            if sd == side:
                x = np.clip(np.abs(grid - a0) / (length / 2), 0, 1)
                r -= depth * 0.5 * (1 + np.cos(np.pi * x))
        out.append(r.astype(np.float32))
    return out[0], out[1], a_lo, da


def _building(c: _Ctx, t: np.ndarray, rng: np.random.Generator) -> None:
    """Roof, inner wall and ledge top, composited as adjacent bands across the ledge.

    Across the ledge (coordinate ``q``) a nadir view sees, in order: ground, facade (camera
    outside), ledge top, inner wall (camera above the roof), roof. Each band is blended over
    the previous from its own start boundary on, so every boundary pixel mixes exactly the
    two surfaces that meet there (a plain painter's composite would leak the hidden roof
    edge into the ledge's ground-side edge pixels).
    """
    plan, geo = c.plan, c.plan.geo
    hw, s_cam, alt = geo.width_m / 2, geo.s_cam_m, c.alt
    b1, b2 = (-hw - s_cam) / alt, (hw - s_cam) / alt
    b3 = max(b2, (hw - s_cam) / c.z_roof) if s_cam > hw else b2
    q_roof = b3
    if math.isfinite(geo.a_end_m) and plan.end_kind == "parapet":
        q_roof = min(b3, (-hw - s_cam) / c.z_roof)
    roof = np.flatnonzero(c.q > F32(q_roof - 0.03 / alt) - F32(3.0) * c.gq_max)
    tr = _roof_field(c, rng, roof)
    r_lo, r_hi, a0, da = _roughness(c, rng)
    draws = rng.uniform(size=3)
    idx = _band_pixels(c, b1 - 0.03 / alt, b3 + 0.03 / alt)
    before = t.reshape(-1)[idx].copy()
    q_r, g_r, tf = c.q.reshape(-1)[roof], c.gq.reshape(-1)[roof], t.reshape(-1)
    alpha = _roof_alpha(c, q_r, g_r, F32(b3), roof)
    tf[roof] += alpha * (tr.reshape(-1)[roof] - tf[roof])
    if len(idx) == 0:
        return
    q, p, g = c.q.ravel()[idx], c.p.ravel()[idx], c.gq.ravel()[idx]
    a = F32(alt) * p
    k = np.clip(((a - F32(a0)) * F32(1 / da)).astype(np.int32), 0, len(r_lo) - 1)
    e1 = F32(b1) - r_lo[k] * F32(1 / alt)
    e2 = F32(b2) + r_hi[k] * F32(1 / alt)
    e3 = np.maximum(e2, F32(b3)) if s_cam > hw else e2
    tb = before
    _blend(tb, ramp((q - e1) / g) * c.end(a, alt, idx), _ledge_field(c, a, q, p, idx, draws))
    if s_cam > hw:  # above the roof: the parapet's inner face is seen
        down = np.clip((q - F32(b2)) / F32(max(b3 - b2, 1e-9)), 0, 1)
        tw = F32(plan.t_inner_wall_c) + F32(0.3 * (plan.t_roof_c - plan.t_inner_wall_c)) * down
        _blend(tb, ramp((q - e2) / g) * c.end(a, alt, idx), tw)
    _blend(tb, _roof_alpha(c, q, g, e3, idx), tr.ravel()[idx])
    t.reshape(-1)[idx] = tb


def _roof_alpha(c: _Ctx, q: np.ndarray, g: np.ndarray, start: np.ndarray | np.float32,
                idx: np.ndarray) -> np.ndarray:
    """Roof coverage at pixels ``idx``: from ``start`` (the ledge or inner wall) on; past a
    ledge end the roof ends too ("building"), or runs on to its own bare edge at ``-w/2``
    ("parapet": only the parapet ends)."""
    plan = c.plan
    z = c.z_roof
    alpha = ramp((q - start) / g)
    if not math.isfinite(plan.geo.a_end_m):
        return alpha
    inside = c.end(F32(z) * c.p.reshape(-1)[idx], z, idx)
    if plan.end_kind == "parapet":
        bare = F32((-plan.geo.width_m / 2 - plan.geo.s_cam_m) / z)
        return alpha * inside + ramp((q - bare) / g) * (1 - inside)
    return alpha * inside


def _ledge_field(c: _Ctx, a: np.ndarray, q: np.ndarray, p: np.ndarray, idx: np.ndarray,
                 draws: np.ndarray) -> np.ndarray:
    """Ledge-top temperature (coping texture and joints) at the pixels ``idx``."""
    plan, z = c.plan, c.alt
    s = F32(z) * q + F32(plan.geo.s_cam_m)
    tl = texture(int(draws[0] * 4), a, s, 0.4, (draws[1] * 512, draws[2] * 512),
                 level=3 if z / c.f < 0.02 else 1)
    tl *= F32(0.5 * plan.texture_gain)
    tl += F32(plan.t_ledge_c)
    if plan.ledge_profile_k:  # rounded or bevelled coping: the rims differ a little
        rim = s * F32(2 / plan.geo.width_m)
        tl += F32(plan.ledge_profile_k) * np.minimum(rim * rim, F32(1))
    joint = np.abs(frac(a / F32(plan.coping_joint_m)) - F32(0.5)) * F32(plan.coping_joint_m)
    tl += F32(plan.coping_joint_k) * ramp((F32(0.006) - joint) / (F32(z) * c.gp.ravel()[idx]))
    return tl


def _occluder(c: _Ctx, t: np.ndarray, o: Occluder) -> None:
    """An upright prism: its footprint swept from top to base depth (so its sides show
    towards the frame edges), the top face at ``top_c``, the sides at ``side_c``."""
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
    cov_top = hot = None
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
    if hot is not None:  # a head, a fan outlet
        value += F32(3.0 if o.kind == "person" else 8.0) * hot * cov_top
    sub = t[v0:v1, u0:u1]
    _blend(sub, cov_all, value)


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
    _facade(c, t)
    _building(c, t, rng)
    for o in plan.occluders:
        _occluder(c, t, o)
    return t
