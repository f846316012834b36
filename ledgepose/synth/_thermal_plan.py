"""Random scene plans for the thermal renderer: scene families (temperatures by surface and
time of day), geometry of the ledge, roof and ground, distractors and occluders.

A plan is pure data drawn from one ``numpy.random.Generator``; rendering it is deterministic.
Geometry is in ledge coordinates (``a`` along the axis, ``s`` across, roof on ``s > 0``;
see :mod:`ledgepose.synth._thermal_truth`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ledgepose.camera import Camera
from ledgepose.synth._thermal_truth import StripGeometry

__all__ = ["FAMILIES", "Family", "Plan", "Pipe", "Band", "Occluder", "Patch", "sample_plan"]


@dataclass(frozen=True)
class Family:
    """Temperature ranges (degrees C / kelvin) of one scene family."""

    ledge_c: tuple[float, float]
    roof_rel_k: tuple[float, float]  # roof minus ledge
    ground_rel_k: tuple[float, float]  # ground minus ledge
    texture_gain: float
    sun: bool
    roof_kinds: tuple[str, ...]


FAMILIES: dict[str, Family] = {
    "concrete": Family((30, 42), (3, 14), (-10, 8), 1.0, True, ("concrete",)),
    "membrane": Family((32, 45), (8, 22), (-12, 5), 0.8, True, ("membrane",)),
    "metal": Family((28, 45), (-25, -6), (-12, 5), 0.6, True, ("metal",)),
    "tiles": Family((28, 40), (2, 12), (-10, 6), 0.8, True, ("tiles",)),
    "gravel": Family((28, 40), (2, 10), (-10, 6), 1.4, True, ("gravel",)),
    "overcast": Family((16, 26), (-3, 3), (-4, 3), 0.5, False, ("concrete", "membrane", "gravel")),
    "night": Family((12, 26), (-7, 3), (-6, 4), 0.4, False,
                    ("concrete", "membrane", "gravel", "metal", "tiles")),
}


@dataclass(frozen=True)
class Pipe:
    """A cylinder lying on the roof, nearly parallel to the ledge."""

    s_m: float
    diameter_m: float
    lift_m: float
    skew_rad: float
    temp_c: float
    shade_k: float


@dataclass(frozen=True)
class Band:
    """A flat strip on the roof or ground: ``s0 <= s <= s1`` (a seam, drain, walkway, shadow)."""

    s0_m: float
    s1_m: float
    delta_k: float
    soft_m: float = 0.0


@dataclass(frozen=True)
class Occluder:
    """An upright prism (box, AC unit, person, bird): footprint centre ``(a, s)`` on its base."""

    kind: str
    a_m: float
    s_m: float
    base_z_m: float
    height_m: float
    half_a_m: float
    half_s_m: float
    angle_rad: float
    top_c: float
    side_c: float
    ellipse: bool


@dataclass(frozen=True)
class Patch:
    """A flat patch on the ground (car, tree crown, lower roof), in ground coordinates."""

    u_m: float
    v_m: float
    half_u_m: float
    half_v_m: float
    angle_rad: float
    delta_k: float
    soft_m: float
    ellipse: bool


@dataclass
class Plan:
    """Everything one scene needs; ``to_dict`` gives the JSON-ready part."""

    family: str
    roof_kind: str
    negative: bool
    geo: StripGeometry
    roof_drop_m: float
    ground_drop_m: float
    t_ledge_c: float
    t_roof_c: float
    t_ground_c: float
    t_inner_wall_c: float
    t_outer_wall_c: float
    window_delta_k: float
    texture_gain: float
    roof_pattern_m: float
    roof_pattern_k: float
    roof_pattern_parallel: bool
    ground_angle_rad: float
    veg_delta_k: float
    road: Band | None
    patches: list[Patch] = field(default_factory=list)
    roof_patches: list[Patch] = field(default_factory=list)
    road_marking_k: float = 0.0
    sidewalk_m: float = 0.0
    sidewalk_k: float = 0.0
    sun_dir: tuple[float, float] | None = None  # (a, s) unit vector towards the sun
    sun_tan: float = 0.0  # tan of the sun's zenith angle
    shadow_k: float = 0.0
    end_kind: str = "building"  # at a_end: "building" ends (ground beyond) or "parapet" only
    roof_bands: list[Band] = field(default_factory=list)
    ground_bands: list[Band] = field(default_factory=list)
    pipes: list[Pipe] = field(default_factory=list)
    occluders: list[Occluder] = field(default_factory=list)
    coping_joint_m: float = 1.0
    coping_joint_k: float = 0.0
    rough_sigma_m: float = 0.002
    roof_edge_k: float = 0.0
    roof_edge_len_m: float = 0.3
    ledge_kind: str = "concrete"
    ledge_profile_k: float = 0.0
    chips: list[tuple[float, float, int, float]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy (the nested records are flat dataclasses: ``vars`` suffices)."""
        d: dict[str, Any] = {}
        for k, v in vars(self).items():
            if isinstance(v, list):
                v = [dict(vars(x)) if hasattr(x, "__dataclass_fields__") else list(x) for x in v]
            elif hasattr(v, "__dataclass_fields__"):
                v = dict(vars(v))
            elif isinstance(v, tuple):
                v = list(v)
            d[k] = v
        d["geo"] = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in d["geo"].items()}
        return d


def _nonzero(rng: np.random.Generator, lo: float, hi: float, min_abs: float) -> float:
    x = float(rng.uniform(lo, hi))
    return x if abs(x) >= min_abs else math.copysign(min_abs + abs(x), x if x else 1.0)


def _geometry(rng: np.random.Generator, cam: Camera, config: Any, negative: bool,
              r_valid: float, ov: dict[str, Any]) -> StripGeometry:
    """Altitude, width, yaw and lateral camera offset (positives see both edges)."""
    f_min = min(cam.fx, cam.fy)
    r_in = min(cam.width / 2 / cam.fx, cam.height / 2 / cam.fy)
    for _ in range(200):
        alt = ov["altitude_m"] if ov["altitude_m"] is not None else rng.uniform(
            *config.altitude_range_m)
        w = ov["width_m"] if ov["width_m"] is not None else rng.uniform(*config.width_range_m)
        px = w * f_min / alt
        fits = config.min_width_px <= px <= config.max_width_frac * min(cam.width, cam.height)
        if fits or (ov["altitude_m"] is not None and ov["width_m"] is not None):
            break
    yaw = rng.uniform(0, 360) if ov["yaw_deg"] is None else ov["yaw_deg"] + 180 * rng.integers(2)
    if negative:
        margin = alt * r_valid + w / 2 + rng.uniform(0.05, 2.0)
        s_cam = margin if rng.uniform() < 0.6 else -margin
    else:
        lim = max(0.0, 0.8 * r_in - w / (2 * alt))
        s_cam = alt * rng.uniform(-lim, lim)
    if ov.get("camera_offset_m") is not None:
        s_cam = float(ov["camera_offset_m"])
    a_end = math.inf
    if rng.uniform() < config.ledge_end_prob:
        a_end = alt * r_in * rng.uniform(0.3, 0.95)
    return StripGeometry(float(alt), math.radians(yaw), float(w), float(s_cam), float(a_end))


def sample_plan(rng: np.random.Generator, cam: Camera, config: Any, negative: bool,
                r_valid: float, family: str, ov: dict[str, Any]) -> Plan:
    """Draw one scene plan (geometry, temperatures, distractors, occluders)."""
    fam = FAMILIES[family]
    geo = _geometry(rng, cam, config, negative, r_valid, ov)
    t_ledge = float(rng.uniform(*fam.ledge_c))
    t_roof = t_ledge + _nonzero(rng, *fam.roof_rel_k, config.min_contrast_k)
    t_ground = t_ledge + _nonzero(rng, *fam.ground_rel_k, config.min_contrast_k)
    kind = str(rng.choice(fam.roof_kinds))
    pattern = {"concrete": (2.0, 4.0), "membrane": (0.8, 1.6), "metal": (0.3, 0.6),
               "tiles": (0.22, 0.35), "gravel": (0.04, 0.08)}[kind]
    plan = Plan(
        family=family, roof_kind=kind, negative=negative, geo=geo,
        roof_drop_m=float(rng.uniform(*config.roof_drop_range_m)),
        ground_drop_m=float(rng.uniform(*config.ground_drop_range_m)),
        t_ledge_c=t_ledge, t_roof_c=t_roof, t_ground_c=t_ground,
        t_inner_wall_c=t_ledge + _nonzero(rng, -4, 3, config.min_contrast_k),
        t_outer_wall_c=t_ledge + _nonzero(rng, -5, 3, config.min_contrast_k),
        window_delta_k=float(rng.uniform(-12, -3) if fam.sun else rng.uniform(-3, 3))
        * float(rng.uniform() < config.window_prob),
        texture_gain=fam.texture_gain * config.texture_gain,
        roof_pattern_m=float(rng.uniform(*pattern)),
        roof_pattern_k=float(rng.uniform(1.0, 4.0) * fam.texture_gain * config.texture_gain),
        roof_pattern_parallel=bool(rng.uniform() < 0.7),
        ground_angle_rad=float(0.0 if rng.uniform() < 0.5 else rng.uniform(0, math.pi)),
        veg_delta_k=float(-rng.uniform(3, 12) if fam.sun else -rng.uniform(1, 4))
        * config.texture_gain,
        road=None,
        coping_joint_m=float(rng.uniform(0.5, 1.2)),
        coping_joint_k=float(rng.uniform(-1.5, 1.5)) * config.texture_gain,
        rough_sigma_m=float(rng.uniform(*config.edge_roughness_m_range)),
    )
    if rng.uniform() < 0.5:  # the roof runs on past the parapet's end, to a bare roof edge
        plan.end_kind = "parapet"
    if fam.sun:
        phi = float(rng.uniform(0, 2 * math.pi))
        plan.sun_dir = (math.cos(phi), math.sin(phi))
        plan.sun_tan = float(rng.uniform(0.2, 1.5))
        plan.shadow_k = float(rng.uniform(3, 12)) * float(rng.uniform() < config.shadow_prob)
    _add_materials(rng, plan, fam, config)
    _add_ground(rng, plan, fam, config, cam)
    _add_roof(rng, plan, fam, config)
    _add_chips(rng, plan, config)
    _add_occluders(rng, plan, config, cam)
    return plan


def _add_ground(rng: np.random.Generator, plan: Plan, fam: Family, config: Any,
                cam: Camera) -> None:
    geo = plan.geo
    z = geo.altitude_m + plan.ground_drop_m
    half = z * max(cam.width / cam.fx, cam.height / cam.fy) * 0.6
    ca, sa = math.cos(plan.ground_angle_rad), math.sin(plan.ground_angle_rad)
    u0, v0 = -geo.s_cam_m * sa, geo.s_cam_m * ca  # ground point below the camera

    def spot() -> tuple[float, float]:
        return u0 + float(rng.uniform(-half, half)), v0 + float(rng.uniform(-half, half))

    if rng.uniform() < config.road_prob:
        c = v0 + float(rng.uniform(-half, half))
        plan.road = Band(c, c + float(rng.uniform(3, 9)),
                         float(rng.uniform(2, 10) if fam.sun else rng.uniform(0.5, 3)))
        plan.road_marking_k = float(-rng.uniform(1, 4)) * float(rng.uniform() < 0.6)
        if rng.uniform() < 0.6:  # pavements along both kerbs
            plan.sidewalk_m = float(rng.uniform(1.2, 3.5))
            plan.sidewalk_k = _nonzero(rng, -5, 5, 1.0)
        for _ in range(int(rng.integers(0, 5))):
            plan.patches.append(Patch(
                u0 + float(rng.uniform(-half, half)),
                float(rng.uniform(plan.road.s0_m + 1, plan.road.s1_m - 1)), 2.2, 0.9,
                float(rng.normal(0, 0.05)), float(rng.uniform(-6, 12)), 0.1, False))
    g = config.texture_gain
    for _ in range(int(rng.poisson(2.0))):  # tree crowns: cool by day, a little warm at night
        u, v = spot()
        r = float(rng.uniform(1.2, 4.0))
        plan.patches.append(Patch(u, v, r, r * float(rng.uniform(0.8, 1.2)), 0.0,
                                  g * float(-rng.uniform(3, 10) if fam.sun else rng.uniform(0, 2)),
                                  0.4 * r, True))
    for _ in range(int(rng.poisson(0.4))):  # lower roofs
        u, v = spot()
        plan.patches.append(Patch(u, v, float(rng.uniform(3, 10)), float(rng.uniform(3, 10)),
                                  float(rng.choice([0.0, rng.uniform(0, math.pi)])),
                                  g * float(rng.uniform(-6, 8)), 0.05, False))
    if plan.sun_dir is not None and plan.sun_dir[1] > 0 and plan.shadow_k:
        # sun over the roof side: the building's shadow lies on the ground along the facade
        width = plan.ground_drop_m * plan.sun_tan * plan.sun_dir[1]
        plan.ground_bands.append(Band(-geo.width_m / 2 - width, -geo.width_m / 2,
                                      -plan.shadow_k, 0.02 * plan.ground_drop_m))


def _add_materials(rng: np.random.Generator, plan: Plan, fam: Family, config: Any) -> None:
    """Ledge material and the roof's warm/cool margin along the parapet."""
    plan.roof_edge_k = float(rng.uniform(-2, 2)) * config.texture_gain
    plan.roof_edge_len_m = float(rng.uniform(0.1, 0.8))
    plan.ledge_profile_k = float(rng.uniform(-1, 1)) * config.texture_gain
    if fam.sun and rng.uniform() < config.metal_cap_prob:
        # A metal coping cap reflects the cold sky: much cooler than concrete in the sun.
        plan.ledge_kind = "metal_cap"
        cold = plan.t_ledge_c - float(rng.uniform(6, 18))
        for other in (plan.t_roof_c, plan.t_ground_c, plan.t_inner_wall_c, plan.t_outer_wall_c):
            if abs(other - cold) < config.min_contrast_k:
                cold = other - config.min_contrast_k
        plan.t_ledge_c = cold


def _add_roof(rng: np.random.Generator, plan: Plan, fam: Family, config: Any) -> None:
    hw = plan.geo.width_m / 2
    w = plan.geo.width_m
    if plan.sun_dir is not None and plan.sun_dir[1] < 0 and plan.shadow_k:
        # sun over the ground side: the parapet shades a band of roof along its foot
        width = plan.roof_drop_m * plan.sun_tan * -plan.sun_dir[1]
        plan.roof_bands.append(Band(hw - 0.05, hw + width, -plan.shadow_k,
                                    0.02 * plan.roof_drop_m + 0.005))
    if rng.uniform() < config.gutter_prob:  # drain gutter along the parapet: similar width
        plan.roof_bands.append(Band(hw, hw + w * float(rng.uniform(0.6, 1.5)),
                                    _nonzero(rng, -6, 6, 1.0)))
    for _ in range(int(rng.poisson(config.roof_strip_rate))):  # walkways, coatings, seam pairs
        s0 = hw + float(rng.uniform(0.15, 3.0))
        plan.roof_bands.append(Band(s0, s0 + w * float(rng.uniform(0.6, 1.5)),
                                    _nonzero(rng, -8, 8, 1.0)))
    for _ in range(int(rng.poisson(1.0))):  # repairs, hatches flush with the roof, stains
        half = plan.geo.altitude_m * 0.8
        plan.roof_patches.append(Patch(
            float(rng.uniform(-half, half)), hw + float(rng.uniform(0.2, half)),
            float(rng.uniform(0.2, 1.5)), float(rng.uniform(0.2, 1.5)),
            float(rng.normal(0, 0.03)), _nonzero(rng, -4, 4, 0.5) * config.texture_gain,
            float(rng.uniform(0.0, 0.1)), bool(rng.uniform() < 0.3)))
    for _ in range(int(rng.poisson(config.pipe_rate))):
        dia = w * float(rng.uniform(0.6, 1.4)) if rng.uniform() < 0.6 else float(
            rng.uniform(0.04, 0.4))
        hot = rng.uniform() < 0.5
        plan.pipes.append(Pipe(
            s_m=hw + dia / 2 + float(rng.uniform(0.1, 3.0)), diameter_m=dia,
            lift_m=float(rng.uniform(0.0, 0.15)),
            skew_rad=float(rng.normal(0, math.radians(1.5))),
            temp_c=plan.t_roof_c + float(rng.uniform(5, 30) if hot else -rng.uniform(3, 15)),
            shade_k=float(rng.uniform(-3, 3))))


def _add_chips(rng: np.random.Generator, plan: Plan, config: Any) -> None:
    """Chipped edge notches: (a centre, length, side (-1 ground edge / +1 roof edge), depth)."""
    span = 3 * plan.geo.altitude_m
    for _ in range(int(rng.poisson(config.chip_rate))):
        plan.chips.append((float(rng.uniform(-span, span)), float(rng.uniform(0.02, 0.08)),
                           int(rng.choice([-1, 1])), float(rng.uniform(0.004, 0.02))))


def _add_occluders(rng: np.random.Generator, plan: Plan, config: Any, cam: Camera) -> None:
    geo = plan.geo
    alt = geo.altitude_m
    r_in = min(cam.width / 2 / cam.fx, cam.height / 2 / cam.fy)
    z_roof = alt + plan.roof_drop_m
    for _ in range(int(rng.poisson(config.occluder_rate))):
        kind = str(rng.choice(["box", "ac", "person", "bird"], p=[0.35, 0.25, 0.2, 0.2]))
        on_ledge = kind == "bird" or rng.uniform() < config.ledge_occlusion_prob
        a = float(rng.uniform(-1, 1) * alt * r_in * 1.2)
        occ = _occluder(rng, plan, kind, a, on_ledge, z_roof)
        if (occ.a_m + math.hypot(occ.half_a_m, occ.half_s_m) > geo.a_end_m
                and plan.end_kind == "building"):
            continue  # it would stand beyond the end of the building
        if occ.base_z_m - occ.height_m > max(0.5, 0.35 * alt):
            _add_shadow(plan, occ, z_roof)
        if occ.base_z_m - occ.height_m > max(0.5, 0.35 * alt):
            plan.occluders.append(occ)


def _add_shadow(plan: Plan, occ: Occluder, z_roof: float) -> None:
    """The sun shadow an object standing on the roof casts on the roof (a flat patch)."""
    if plan.sun_dir is None or not plan.shadow_k or abs(occ.base_z_m - z_roof) > 1e-9:
        return
    da, ds = (-occ.height_m * plan.sun_tan * c for c in plan.sun_dir)
    r = max(occ.half_a_m, occ.half_s_m)
    plan.roof_patches.append(Patch(occ.a_m + da / 2, occ.s_m + ds / 2, r + abs(da) / 2,
                                   r + abs(ds) / 2, 0.0, -plan.shadow_k, 0.03, occ.ellipse))


def _occluder(rng: np.random.Generator, plan: Plan, kind: str, a: float, on_ledge: bool,
              z_roof: float) -> Occluder:
    geo = plan.geo
    sizes = {"box": ((0.15, 0.6), (0.15, 0.6), (0.1, 0.8)),
             "ac": ((0.4, 0.8), (0.3, 0.5), (0.4, 1.0)),
             "person": ((0.22, 0.26), (0.12, 0.16), (1.5, 1.85)),
             "bird": ((0.1, 0.16), (0.05, 0.08), (0.12, 0.25))}[kind]
    ha, hs, h = (float(rng.uniform(*r)) for r in sizes)
    if on_ledge:
        s = float(rng.uniform(-0.5, 0.5) * geo.width_m + (0 if kind == "bird" else hs))
        base = geo.altitude_m if kind == "bird" else z_roof
        if kind != "bird":  # next to the ledge on the roof, overlapping it in view
            s = geo.width_m / 2 + hs * float(rng.uniform(0.3, 1.2))
    else:
        s = geo.width_m / 2 + hs + float(rng.uniform(0.3, 4.0))
        base = z_roof
    temps = {"box": (plan.t_roof_c + rng.uniform(-8, 8), plan.t_roof_c + rng.uniform(-5, 5)),
             "ac": (plan.t_roof_c + rng.uniform(3, 20), plan.t_roof_c + rng.uniform(0, 8)),
             "person": (rng.uniform(30, 36), rng.uniform(26, 32)),
             "bird": (rng.uniform(36, 40), rng.uniform(30, 36))}[kind]
    aligned = kind == "ac" or (kind == "box" and rng.uniform() < 0.7)
    return Occluder(kind, a, s, float(base), h, ha, hs,
                    float(rng.normal(0, 0.04)) if aligned else float(rng.uniform(0, math.pi)),
                    float(temps[0]), float(temps[1]), kind in ("person", "bird"))
