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

__all__ = ["FAMILIES", "Family", "Plan", "Pipe", "Band", "Occluder", "Car", "sample_plan"]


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
class Car:
    u_m: float
    v_m: float
    angle_rad: float
    delta_k: float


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
    cars: list[Car] = field(default_factory=list)
    roof_bands: list[Band] = field(default_factory=list)
    ground_bands: list[Band] = field(default_factory=list)
    pipes: list[Pipe] = field(default_factory=list)
    occluders: list[Occluder] = field(default_factory=list)
    coping_joint_m: float = 1.0
    coping_joint_k: float = 0.0
    rough_sigma_m: float = 0.002
    chips: list[tuple[float, float, int, float]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        d = asdict(self)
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
    _add_ground(rng, plan, fam, config)
    _add_roof(rng, plan, fam, config)
    _add_chips(rng, plan, config)
    _add_occluders(rng, plan, config, cam)
    return plan


def _add_ground(rng: np.random.Generator, plan: Plan, fam: Family, config: Any) -> None:
    if rng.uniform() < config.road_prob:
        v0 = float(rng.uniform(-15, 15))
        plan.road = Band(v0, v0 + float(rng.uniform(3, 9)),
                         float(rng.uniform(2, 10) if fam.sun else rng.uniform(0.5, 3)))
        for _ in range(int(rng.integers(0, 4))):
            plan.cars.append(Car(float(rng.uniform(-20, 20)),
                                 float(rng.uniform(plan.road.s0_m + 1, plan.road.s1_m - 1)),
                                 float(rng.normal(0, 0.05)), float(rng.uniform(-6, 12))))
    geo = plan.geo
    if fam.sun and rng.uniform() < config.shadow_prob:  # building shadow on the ground
        width = float(rng.uniform(0.5, 6.0))
        plan.ground_bands.append(Band(-geo.width_m / 2 - width, -geo.width_m / 2,
                                      -float(rng.uniform(3, 12)), float(rng.uniform(0.1, 0.5))))


def _add_roof(rng: np.random.Generator, plan: Plan, fam: Family, config: Any) -> None:
    hw = plan.geo.width_m / 2
    w = plan.geo.width_m
    if fam.sun and rng.uniform() < config.shadow_prob:  # parapet shadow on the roof
        plan.roof_bands.append(Band(hw - 0.05, hw + plan.roof_drop_m * float(rng.uniform(0.3, 2)),
                                    -float(rng.uniform(3, 12)), float(rng.uniform(0.01, 0.05))))
    if rng.uniform() < config.gutter_prob:  # drain gutter along the parapet: similar width
        plan.roof_bands.append(Band(hw, hw + w * float(rng.uniform(0.6, 1.5)),
                                    _nonzero(rng, -6, 6, 1.0)))
    for _ in range(int(rng.poisson(config.roof_strip_rate))):  # walkways, coatings, seam pairs
        s0 = hw + float(rng.uniform(0.15, 3.0))
        plan.roof_bands.append(Band(s0, s0 + w * float(rng.uniform(0.6, 1.5)),
                                    _nonzero(rng, -8, 8, 1.0)))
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
        plan.chips.append((float(rng.uniform(-span, span)), float(rng.uniform(0.02, 0.10)),
                           int(rng.choice([-1, 1])), float(rng.uniform(0.005, 0.025))))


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
        if occ.base_z_m - occ.height_m > max(0.5, 0.35 * alt):
            plan.occluders.append(occ)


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
    return Occluder(kind, a, s, float(base), h, ha, hs,
                    float(rng.uniform(0, math.pi)) if kind != "ac" else float(rng.normal(0, 0.05)),
                    float(temps[0]), float(temps[1]), kind in ("person", "bird"))
