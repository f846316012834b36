"""Thermal scene renderer: a UAV's nadir thermal view of a roof ledge, with exact ground truth.

No public thermal ledge dataset exists, so the project renders its own. Each scene is a 3D
scene ray-cast per pixel through the true (distorted) camera: the ledge top, a strip of
width ``w`` on the plane ``Z = altitude``; the roof ``roof_drop`` lower on one side behind the
parapet's inner wall; the ground ``ground_drop`` lower on the other side below the facade.
Surfaces carry temperatures by scene family (sunny concrete, bitumen membrane, metal, tiles,
gravel, overcast, night) and metric textures; the roof holds seams, drains, walkways and
pipes parallel to the ledge (the parallel distractors of similar width that defeat a plain
pair search), warm occluders (boxes, AC units, people, birds) sometimes over the ledge,
shadows, chipped and rough edges, ledge ends. The sensor adds optical blur, vignetting,
column fixed-pattern noise, temporal noise (NETD), 14-bit quantisation and writes Optris
counts ``10 * T + 1000`` as uint16.

Families (``FAMILIES``; hold one out with ``SceneConfig(families=...)``): ``concrete``,
``membrane`` (hot bitumen, welded seams), ``metal`` (low emissivity: the roof looks cold,
standing seams), ``tiles``, ``gravel`` (sunny days: roof hotter than the ledge, shadows),
``overcast`` (small contrasts, no shadows) and ``night`` (the contrast may invert: the
ledge's thermal mass keeps it warmer than the roof, or not). A metal coping cap (cold in the
sun) can replace the concrete ledge top in sunny families.

Across the ledge a nadir view sees adjacent bands (ground, facade when the camera is outside
the building, ledge top, inner parapet wall when it is above the roof, roof); they are
composited as bands with analytic pixel coverage (a symmetric ramp), so after the
symmetric blur the 50 % crossing of each ledge edge is at its geometric position: the truth
is exact to far below 0.1 px (tested), the only deviation being a zero-mean edge wander of
about a millimetre and rare chips. The ground (far below, no truth on it) is rendered at half
resolution. Not modelled: corners (a second, perpendicular ledge arm), camera tilt (the
camera looks straight down), reflections of the UAV.

Conventions: pixels u right, v down, pixel centres at integers; boxes xyxy in raw
(distorted) frame pixels, clipped to the frame ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``;
``orientation_deg = atan2(dv, du) mod 180`` in undistorted pixels; camera frame X right,
Y down, Z optical axis, metres; ``yaw_deg = atan2(dY, dX) mod 180`` on the ledge plane.

Example:
    >>> scene = render_scene(3, preset="optris-pi450-o53", negative=False)
    >>> scene.frame.shape, scene.frame.dtype
    ((288, 382), dtype('uint16'))
    >>> scene.ledge is not None and 0.0 <= scene.ledge.orientation_deg < 180.0
    True
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ledgepose.camera import Camera
from ledgepose.synth._thermal_layers import render_temperature
from ledgepose.synth._thermal_optics import apply_sensor, pixel_rays, sample_camera
from ledgepose.synth._thermal_plan import FAMILIES, sample_plan
from ledgepose.synth._thermal_truth import strip_truth

__all__ = ["SceneConfig", "LedgeTruth", "Scene", "FAMILIES", "render_scene", "render_dataset",
           "render_grid", "grid_scenes", "scene_seed", "cli"]


@dataclass(frozen=True)
class SceneConfig:
    """Ranges the scenes are drawn from (uniform unless said otherwise).

    Attributes:
        presets: camera presets (``Camera.presets()``), drawn uniformly.
        families: scene families (keys of ``FAMILIES``), drawn uniformly.
        altitude_range_m: camera to ledge-top plane along the optical axis.
        width_range_m: ledge top width.
        negative_fraction: share of frames with no ledge in view.
        distortion: draw a random lens distortion (else the pinhole camera).
        k1_range_wide / k1_range_narrow: radial k1 for wide (corner ray > ~24 deg) / narrow lenses.
        intrinsics_jitter_frac, principal_jitter_px: true camera vs preset (focal, centre).
        roof_drop_range_m: ledge top to roof (parapet height above the roof).
        ground_drop_range_m: ledge top to the ground below the facade.
        min_width_px, max_width_frac: accepted ledge width in pixels (altitude redrawn).
        min_visible_px: both ledge edges visible over at least this length in a positive.
        ledge_end_prob: chance that the building (and ledge) ends inside the view.
        min_contrast_k: least |T_roof - T_ledge| and |T_ground - T_ledge|.
        texture_gain: multiplies every texture amplitude.
        pipe_rate, roof_strip_rate, occluder_rate, chip_rate: Poisson means per scene.
        ledge_occlusion_prob: chance an occluder stands at (and overlaps) the ledge.
        shadow_prob: chance of a parapet shadow on the roof / a building shadow on the ground
            (sunny families); gutter_prob: chance of a drain strip along the parapet;
            window_prob: chance the facade (seen from outside the building) has windows;
            road_prob: chance of a road (with cars) on the ground; metal_cap_prob: chance the
            ledge wears a metal coping cap (sunny families: it reflects the cold sky).
        edge_roughness_m_range: std of the edge wander (metres, zero mean).
        blur_sigma_px_range: Gaussian PSF std; netd_k_range: temporal noise std;
        fpn_column_k_range: column offset std; vignetting_k_range: corner offset;
        adc_range_c: the 14-bit ADC span (dead pixels read its ends).
        sharpen_prob: chance of the camera's edge enhancement (symmetric unsharp mask);
        gradient_k_std: std of a frame-wide linear offset (NUC drift, kelvin edge to edge);
        dead_pixel_rate: Poisson mean of stuck pixels per frame.
    """

    presets: tuple[str, ...] = tuple(Camera.presets())
    families: tuple[str, ...] = tuple(FAMILIES)
    altitude_range_m: tuple[float, float] = (1.0, 10.0)
    width_range_m: tuple[float, float] = (0.1, 0.5)
    negative_fraction: float = 0.1
    distortion: bool = True
    k1_range_wide: tuple[float, float] = (-0.25, 0.05)
    k1_range_narrow: tuple[float, float] = (-0.05, 0.02)
    intrinsics_jitter_frac: float = 0.02
    principal_jitter_px: float = 2.0
    roof_drop_range_m: tuple[float, float] = (0.05, 0.8)
    ground_drop_range_m: tuple[float, float] = (5.0, 30.0)
    min_width_px: float = 3.0
    max_width_frac: float = 0.3
    min_visible_px: float = 40.0
    ledge_end_prob: float = 0.25
    min_contrast_k: float = 1.0
    texture_gain: float = 1.0
    pipe_rate: float = 0.8
    roof_strip_rate: float = 0.5
    occluder_rate: float = 1.0
    chip_rate: float = 1.0
    ledge_occlusion_prob: float = 0.2
    shadow_prob: float = 0.6
    gutter_prob: float = 0.4
    window_prob: float = 0.6
    road_prob: float = 0.6
    metal_cap_prob: float = 0.2
    edge_roughness_m_range: tuple[float, float] = (0.0002, 0.0015)
    blur_sigma_px_range: tuple[float, float] = (0.7, 1.5)
    netd_k_range: tuple[float, float] = (0.05, 0.1)
    fpn_column_k_range: tuple[float, float] = (0.01, 0.08)
    vignetting_k_range: tuple[float, float] = (-0.8, 1.5)
    adc_range_c: tuple[float, float] = (-20.0, 150.0)
    sharpen_prob: float = 0.2
    gradient_k_std: float = 0.3
    dead_pixel_rate: float = 0.5

    def __post_init__(self) -> None:
        bad = [p for p in self.presets if p not in Camera.presets()]
        if bad or not self.presets:
            raise ValueError(f"SceneConfig.presets: unknown or empty {bad or self.presets!r}; "
                             f"choose from {Camera.presets()}")
        badf = [f for f in self.families if f not in FAMILIES]
        if badf or not self.families:
            raise ValueError(f"SceneConfig.families: unknown or empty {badf or self.families!r}; "
                             f"choose from {list(FAMILIES)}")
        if not 0.0 <= self.negative_fraction <= 1.0:
            raise ValueError(f"SceneConfig.negative_fraction must be in [0, 1], got "
                             f"{self.negative_fraction!r}")
        for name in ("altitude_range_m", "width_range_m"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"SceneConfig.{name} must satisfy 0 < lo <= hi, got {(lo, hi)}")

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SceneConfig:
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})


@dataclass(frozen=True)
class LedgeTruth:
    """Ground truth of the ledge in one frame (computed from the geometry, not the pixels).

    Attributes:
        box: ``(x1, y1, x2, y2)`` raw (distorted) frame pixels, tight around the ledge top
            strip inside the frame and before a ledge end (occluders are not subtracted, as
            an annotator would draw it).
        orientation_deg: long axis ``atan2(dv, du) mod 180`` in undistorted pixels.
        width_m: perpendicular distance of the two edges on the plane (metres).
        width_px: the same in undistorted pixels (nadir: constant along the ledge).
        edges: two edge segments ``(u1, v1, u2, v2)`` in undistorted pixels over their
            visible part; first the ground-side edge, then the roof-side edge.
        center_m: ``(X, Y, Z)`` camera frame, the point of the ledge centre line nearest to
            where the optical axis meets the ledge plane (always on the ledge here).
        yaw_deg: ledge axis on the plane, ``atan2(dY, dX) mod 180``.
    """

    box: tuple[float, float, float, float]
    orientation_deg: float
    width_m: float
    width_px: float
    edges: tuple[tuple[float, float, float, float], tuple[float, float, float, float]]
    center_m: tuple[float, float, float]
    yaw_deg: float

    def to_dict(self) -> dict[str, Any]:
        return {"box": list(self.box), "orientation_deg": self.orientation_deg,
                "width_m": self.width_m, "width_px": self.width_px,
                "edges": [list(e) for e in self.edges], "center_m": list(self.center_m),
                "yaw_deg": self.yaw_deg}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LedgeTruth:
        return cls(tuple(d["box"]), float(d["orientation_deg"]), float(d["width_m"]),
                   float(d["width_px"]), tuple(tuple(e) for e in d["edges"]),
                   tuple(d["center_m"]), float(d["yaw_deg"]))


@dataclass(frozen=True, eq=False)
class Scene:
    """One rendered frame and its truth.

    Attributes:
        frame: ``(H, W)`` uint16 Optris counts ``10 * T + 1000``.
        camera: the true camera, including the distortion used to render.
        altitude_m: camera centre to the ledge-top plane along the optical axis (nadir).
        ledge: the ledge truth, None for negatives.
        family: scene family name (hold out whole families with ``SceneConfig.families``).
        seed: the seed that re-renders this scene alone.
        params: JSON-ready scene parameters: ``preset``, ``negative``, the plan
            (``t_ledge_c``, ``t_roof_c``, ``t_ground_c``, ..., ``roof_drop_m``,
            ``ground_drop_m``, ``geo`` with ``s_cam_m`` (camera offset from the centre line,
            + towards the roof) and ``a_end_m`` (ledge end, None if none), ``pipes``,
            ``roof_bands``, ``occluders``, ...) and ``sensor`` (blur, NETD, FPN, ...).
            Useful to study failures by distractor; not a stable schema.
    """

    frame: np.ndarray
    camera: Camera
    altitude_m: float
    ledge: LedgeTruth | None
    family: str
    seed: int
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready truth (no frame)."""
        return {"seed": self.seed, "family": self.family, "altitude_m": self.altitude_m,
                "camera": self.camera.to_dict(),
                "ledge": None if self.ledge is None else self.ledge.to_dict(),
                "params": self.params}

    @classmethod
    def from_dict(cls, d: dict[str, Any], frame: np.ndarray | None = None) -> Scene:
        """Inverse of :meth:`to_dict` (``frame`` empty unless given)."""
        cam = dict(d["camera"])
        cam["dist"] = tuple(cam["dist"])
        ledge = None if d["ledge"] is None else LedgeTruth.from_dict(d["ledge"])
        return cls(np.zeros((0, 0), np.uint16) if frame is None else frame, Camera(**cam),
                   float(d["altitude_m"]), ledge, str(d["family"]), int(d["seed"]),
                   d.get("params", {}))


def scene_seed(seed: int, index: int) -> int:
    """Seed of scene ``index`` of a dataset rendered with ``seed`` (``SeedSequence([seed, i])``)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def render_scene(seed: int, config: SceneConfig = SceneConfig(), *, preset: str | None = None,
                 negative: bool | None = None, altitude_m: float | None = None,
                 width_m: float | None = None, yaw_deg: float | None = None,
                 family: str | None = None, camera_offset_m: float | None = None) -> Scene:
    """Render one scene, deterministically from ``seed``.

    Args:
        seed: scene seed (the same seed gives the same frame and truth).
        config: the ranges to draw from.
        preset, negative, altitude_m, width_m, yaw_deg, family: fix one quantity instead of
            drawing it (the random stream is drawn identically either way). ``yaw_deg`` is the
            ledge axis; which side the roof lies on is still drawn. ``camera_offset_m`` is the
            camera's lateral position from the ledge centre line on the plane, positive
            toward the roof (0: straight above the ledge, no wall seen; beyond ``-w/2`` the
            facade shows). An offset that puts the ledge out of view raises ValueError.

    Returns:
        a :class:`Scene`.

    Raises:
        ValueError: an unknown preset or family, or a non-positive altitude or width.
    """
    rng = np.random.default_rng(int(seed))
    draw_preset = config.presets[int(rng.integers(len(config.presets)))]
    draw_negative = bool(rng.uniform() < config.negative_fraction)
    draw_family = config.families[int(rng.integers(len(config.families)))]
    preset = draw_preset if preset is None else preset
    family = draw_family if family is None else family
    negative = draw_negative if negative is None else bool(negative)
    if preset not in Camera.presets():
        raise ValueError(f"preset: unknown camera preset {preset!r}; choose {Camera.presets()}")
    if family not in FAMILIES:
        raise ValueError(f"family: unknown scene family {family!r}; choose {list(FAMILIES)}")
    for name, v in (("altitude_m", altitude_m), ("width_m", width_m)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    cam = sample_camera(rng, preset, config)
    rays = pixel_rays(cam)
    ov = {"altitude_m": altitude_m, "width_m": width_m, "yaw_deg": yaw_deg,
          "camera_offset_m": camera_offset_m}
    for _ in range(50):
        plan = sample_plan(rng, cam, config, negative, rays.r_valid, family, ov)
        truth = strip_truth(cam, plan.geo, rays, config.min_visible_px)
        if (truth is None) == negative:
            break
    else:
        raise ValueError(f"could not place the ledge {'out of' if negative else 'in'} view for "
                         f"seed {seed} (camera_offset_m={camera_offset_m!r}, "
                         f"altitude_m={altitude_m!r}, width_m={width_m!r})")
    temp = render_temperature(plan, rays, cam, rng)
    frame, sensor = apply_sensor(temp, rng, config)
    params = {"preset": preset, "negative": negative, **plan.to_dict(), "sensor": asdict(sensor)}
    ledge = None if truth is None else LedgeTruth(**truth)
    return Scene(frame, cam, float(plan.geo.altitude_m), ledge, family, int(seed), params)


def _write_png16(path: Path, frame: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), frame):
        raise OSError(f"could not write {path}")


def _write_labels(path: Path, scene: Scene) -> None:
    boxes = [] if scene.ledge is None else [scene.ledge.box]
    try:
        from ledgepose.data import write_yolo_labels
    except ImportError:  # pragma: no cover - data.py ships with the package
        write_yolo_labels = None
    if write_yolo_labels is not None:
        write_yolo_labels(path, boxes, [0] * len(boxes), scene.camera.width, scene.camera.height)
        return
    lines = []
    for x1, y1, x2, y2 in boxes:  # pragma: no cover
        w, h = scene.camera.width, scene.camera.height
        lines.append(f"0 {(x1 + x2) / 2 / w:.6f} {(y1 + y2) / 2 / h:.6f} "
                     f"{(x2 - x1) / w:.6f} {(y2 - y1) / h:.6f}")
    path.write_text("".join(line + "\n" for line in lines))


def render_dataset(out_dir: str | Path, n: int, seed: int = 0,
                   config: SceneConfig = SceneConfig(), progress: bool = True,
                   command: str | None = None) -> Path:
    """Render ``n`` scenes into ``out_dir`` (YOLO layout plus full truth).

    Writes ``images/000000.png`` (16-bit counts), ``labels/000000.txt`` (YOLO ``0 cx cy w h``,
    empty for negatives), ``truth/000000.json`` (:meth:`Scene.to_dict`) and ``dataset.json``
    (seed, n, config, counts, command). Scene ``i`` uses ``scene_seed(seed, i)``, so any
    frame can be re-rendered alone with ``render_scene(scene_seed(seed, i), config)``.

    Returns:
        ``Path(out_dir)``.
    """
    if not (isinstance(n, (int, np.integer)) and n >= 0):
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    out = Path(out_dir)
    for sub in ("images", "labels", "truth"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    counts: dict[str, Any] = {"positives": 0, "negatives": 0, "families": {}, "presets": {}}
    it = range(int(n))
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="synth thermal", unit="frame")
    for i in it:
        scene = render_scene(scene_seed(seed, i), config)
        name = f"{i:06d}"
        _write_png16(out / "images" / f"{name}.png", scene.frame)
        _write_labels(out / "labels" / f"{name}.txt", scene)
        (out / "truth" / f"{name}.json").write_text(json.dumps(scene.to_dict()))
        counts["negatives" if scene.ledge is None else "positives"] += 1
        for key, val in (("families", scene.family), ("presets", scene.params["preset"])):
            counts[key][val] = counts[key].get(val, 0) + 1
    meta = {"seed": int(seed), "n": int(n), "config": config.to_dict(), "counts": counts,
            "command": command, "scene_seed": "np.random.SeedSequence([seed, i])"
                                              ".generate_state(1)[0]"}
    (out / "dataset.json").write_text(json.dumps(meta, indent=2))
    return out


def _edge_polyline(scene: Scene, edge: tuple[float, ...], n: int = 64) -> np.ndarray:
    """An undistorted-pixel segment as a polyline in raw (distorted) frame pixels."""
    from ledgepose.synth._thermal_optics import distort_normalized

    cam = scene.camera
    t = np.linspace(0.0, 1.0, n)[:, None]
    uv = np.array(edge[:2]) * (1 - t) + np.array(edge[2:]) * t
    xy = (uv - [cam.cx, cam.cy]) / [cam.fx, cam.fy]
    return distort_normalized(xy, cam.dist) * [cam.fx, cam.fy] + [cam.cx, cam.cy]


def _tile(scene: Scene, size: tuple[int, int], overlay: bool) -> np.ndarray:
    import cv2

    from ledgepose.io import palette, robust_normalize

    img = (robust_normalize(scene.frame) * 255).astype(np.uint8)
    rgb = palette("iron")[img] if overlay else np.repeat(img[..., None], 3, -1)
    k = 4  # draw at 4x for sub-pixel placement
    h, w = img.shape
    rgb = np.ascontiguousarray(rgb[:, :, ::-1])
    if overlay and scene.ledge is not None:
        x1, y1, x2, y2 = scene.ledge.box
        cv2.rectangle(rgb, (int(round((x1 + 0.5) * k)), int(round((y1 + 0.5) * k))),
                      (int(round((x2 + 0.5) * k)), int(round((y2 + 0.5) * k))),
                      (0, 255, 0), 1, cv2.LINE_AA, 2)
        for edge, col in zip(scene.ledge.edges, ((255, 255, 0), (0, 255, 255)), strict=True):
            pts = np.round((_edge_polyline(scene, edge) + 0.5) * k).astype(np.int32)
            cv2.polylines(rgb, [pts], False, col, 1, cv2.LINE_AA, 2)
    rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA if w > size[0] else cv2.INTER_NEAREST)
    label = f"{scene.family} {scene.params['preset'].replace('optris-pi450-', '')} " \
            f"{scene.altitude_m:.1f}m" + ("" if scene.ledge is None else
                                          f" w={scene.ledge.width_m:.2f}m")
    if scene.ledge is None:
        label += " NEG"
    cv2.putText(rgb, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1,
                cv2.LINE_AA)
    return rgb[:, :, ::-1]


def grid_scenes(n: int = 16, seed: int = 0, config: SceneConfig = SceneConfig()) -> list[Scene]:
    """``n`` scenes spread over families and presets, every fifth a negative."""
    fams, pres = config.families, config.presets
    return [render_scene(scene_seed(seed, i), config, family=fams[i % len(fams)],
                         preset=pres[(i * 3) % len(pres)], negative=(i % 5 == 4))
            for i in range(n)]


def render_grid(path: str | Path, n: int = 16, seed: int = 0,
                config: SceneConfig = SceneConfig(), cols: int = 4) -> Path:
    """Save a picture of ``n`` scenes: raw frames (grey, robust stretch) on the left, the
    same frames in the iron palette with the truth box (green) and edges (cyan: ground
    side, yellow: roof side) drawn through the lens distortion, on the right.

    Returns:
        the path written (PNG).
    """
    import cv2

    scenes = grid_scenes(n, seed, config)
    size = (382, 288)
    rows = -(-n // cols)
    halves = []
    for overlay in (False, True):
        canvas = np.zeros((rows * (size[1] + 4), cols * (size[0] + 4), 3), np.uint8)
        for i, sc in enumerate(scenes):
            r, c = divmod(i, cols)
            canvas[r * (size[1] + 4):r * (size[1] + 4) + size[1],
                   c * (size[0] + 4):c * (size[0] + 4) + size[0]] = _tile(sc, size, overlay)
        halves.append(canvas)
    img = np.concatenate([halves[0], np.full((halves[0].shape[0], 12, 3), 255, np.uint8),
                          halves[1]], 1)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img[:, :, ::-1])
    return path


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ledgepose synth thermal",
                                description="Render synthetic nadir thermal roof-ledge scenes.")
    p.add_argument("--n", type=int, required=True, help="number of frames")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", action="append", choices=Camera.presets(),
                   help="camera preset (repeat for several; default all)")
    p.add_argument("--family", action="append", choices=list(FAMILIES),
                   help="scene family (repeat for several; default all)")
    p.add_argument("--negatives", type=float, default=SceneConfig.negative_fraction,
                   help="fraction of frames without a ledge")
    p.add_argument("--no-distortion", action="store_true", help="pinhole cameras only")
    p.add_argument("--grid", help="also save a picture of 16 scenes to this PNG")
    p.add_argument("--quiet", action="store_true")
    return p


def cli(argv: list[str]) -> int:
    """``ledgepose synth thermal --n N --out DIR --seed S [--preset NAME ...] [--negatives F]``."""
    args = _parser().parse_args(argv)
    if args.n < 0 or not 0.0 <= args.negatives <= 1.0:
        print("ledgepose synth thermal: --n must be >= 0 and --negatives in [0, 1]",
              file=sys.stderr)
        return 2
    kw: dict[str, Any] = {"negative_fraction": args.negatives,
                          "distortion": not args.no_distortion}
    if args.preset:
        kw["presets"] = tuple(args.preset)
    if args.family:
        kw["families"] = tuple(args.family)
    config = SceneConfig(**kw)
    cmd = "ledgepose synth thermal " + " ".join(argv)
    out = render_dataset(args.out, args.n, args.seed, config, progress=not args.quiet,
                         command=cmd)
    if args.grid:
        render_grid(args.grid, 16, args.seed, config)
    if not args.quiet:
        print(f"wrote {args.n} frames to {out}")
    return 0
