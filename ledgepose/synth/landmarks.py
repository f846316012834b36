"""Synthetic RGB landing-landmark scenes (the five designs of the landmark paper and a fake).

A 50 x 50 cm board carrying one design lies on the ground; a downward camera (50-80 deg
horizontal field of view, tilted up to ``tilt_max_deg`` in roll and pitch) sees it from 1-5 m,
at any yaw. Backgrounds are the photographs scikit-image bundles (no download) or procedural
textures (asphalt, concrete, grass, soil, tiles, planks, carpet), with distractor markings.
Each scene gets an indoor or outdoor look (light colour, vignetting, soft shadows), optical and
motion blur, the paper's brightness scale, sensor noise and 8-bit quantisation.

Brightness (paper): 0 black, 50 unchanged, 100 white. Below 50 the image is scaled by
``b / 50``; above 50 it is blended towards white by ``(b - 50) / 50``.

Kinds: the five classes of :data:`ledgepose.types.LANDMARK_CLASSES`, ``"fake"`` (concentric
rings whose centres drift to one side and whose outer rings are cut by a notch, i.e. similar to
the circles but asymmetric; a negative for the detector) and ``"none"`` (no board).

The ground-truth box is the axis-aligned box of the board's four projected corners, xyxy float
pixels of the image (u right, v down, pixel centres at integers).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ledgepose.types import LANDMARK_CLASSES

__all__ = [
    "KINDS", "LandmarkSceneConfig", "SceneTruth", "BoardPlacement", "render_design", "render_scene",
    "apply_brightness", "write_dataset", "cli",
]

KINDS: tuple[str, ...] = (*LANDMARK_CLASSES, "fake", "none")

_INK = 0.08  # printed black (reflectance)
_PAPER = 0.92  # board white


# ----------------------------------------------------------------------------- designs
def _h_shape(img: np.ndarray, s: int, scale: float = 1.0) -> None:
    """Black H centred on the canvas, ``scale`` of the board side."""
    c, half = s / 2, s * 0.35 * scale
    bar, cross = s * 0.17 * scale, s * 0.15 * scale
    for x0 in (c - half, c + half - bar):
        cv2.rectangle(img, _pt(x0, c - half), _pt(x0 + bar, c + half), _INK, -1, cv2.LINE_AA)
    cv2.rectangle(img, _pt(c - half, c - cross / 2), _pt(c + half, c + cross / 2), _INK, -1,
                  cv2.LINE_AA)


def _pt(x: float, y: float) -> tuple[int, int]:
    return int(round(x)), int(round(y))


def _rings(img: np.ndarray, s: int, n: int, ratio: float, shift: float = 0.0) -> float:
    """Alternating black / white discs with exponential radii ``r_k = R ratio^k``.

    ``shift`` moves the centre of disc ``k`` by ``k * shift * s`` to the right (the fake).
    Returns the radius of the innermost disc drawn.
    """
    r, c = s * 0.47, (s - 1) / 2  # pixel centres at integers: the canvas centre is (s - 1) / 2
    for k in range(n):
        colour = _INK if k % 2 == 0 else _PAPER
        cx = c + k * shift * s - shift * s * (n - 1) / 2
        cv2.circle(img, (round(cx * 16), round(c * 16)), round(r * 16), colour, -1, cv2.LINE_AA,
                   shift=4)
        r *= ratio
    return r / ratio


def render_design(kind: str, size_px: int = 512) -> np.ndarray:
    """The printed board of one design, float32 reflectance in [0, 1], ``(size_px, size_px)``.

    Args:
        kind: one of :data:`KINDS` except ``"none"``.
        size_px: canvas side; the canvas is the whole 50 x 50 cm board.
    """
    if kind not in KINDS or kind == "none":
        raise ValueError(f"kind must be one of {KINDS[:-1]}, got {kind!r}")
    s = int(size_px)
    img = np.full((s, s), _PAPER, np.float32)
    if kind == "t_shape":
        c, half, bar = s / 2, s * 0.36, s * 0.18
        cv2.rectangle(img, _pt(c - half, c - half), _pt(c + half, c - half + bar), _INK, -1,
                      cv2.LINE_AA)
        cv2.rectangle(img, _pt(c - bar / 2, c - half), _pt(c + bar / 2, c + half), _INK, -1,
                      cv2.LINE_AA)
    elif kind == "h_shape":
        _h_shape(img, s)
    elif kind == "eight_squares":
        border = s * 0.1
        img[:] = _INK
        cv2.rectangle(img, (0, 0), (s - 1, s - 1), _PAPER, int(round(border)) * 2)
        cell = (s - 2 * border) / 3
        for i in range(3):
            for j in range(3):
                if i == j == 1:
                    continue
                x0, y0 = border + j * cell + cell * 0.18, border + i * cell + cell * 0.18
                cv2.rectangle(img, _pt(x0, y0), _pt(x0 + cell * 0.64, y0 + cell * 0.64),
                              _PAPER, -1, cv2.LINE_AA)
    elif kind == "concentric_circles":
        _rings(img, s, 7, 0.66)
    elif kind == "h_in_circles":
        r_in = _rings(img, s, 4, 0.74)
        _h_shape(img, s, scale=r_in / (s * 0.5) * 0.95)
    else:  # fake: drifting centres and a notch through the outer rings -> asymmetric
        _rings(img, s, 7, 0.66, shift=0.035)
        cv2.rectangle(img, _pt(s * 0.02, s * 0.44), _pt(s * 0.3, s * 0.56), _PAPER, -1,
                      cv2.LINE_AA)
    return img


@lru_cache(maxsize=16)
def _design_pyramid(kind: str) -> tuple[np.ndarray, ...]:
    """The design at 1024, 512, 256, ... 32 px, each level area-averaged from the one above."""
    levels = [render_design(kind, 1024)]
    while levels[-1].shape[0] > 32:
        levels.append(cv2.pyrDown(levels[-1]))
    return tuple(levels)


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class LandmarkSceneConfig:
    """How scenes are drawn (all ranges inclusive, uniform unless said).

    Args:
        image_sizes_px: ``(width, height)`` choices for the camera.
        hfov_range_deg: horizontal field of view of the camera.
        distance_range_m: camera height above the board.
        board_size_m: side of the square board.
        tilt_max_deg: largest camera roll / pitch (perspective tilt), normal with sigma / 2.
        brightness: fixed brightness (0-100) or ``None`` for the training mix.
        p_fake, p_none: probability of a fake or an empty scene when ``kind`` is not forced.
        p_photo: probability of a photographic background (else procedural).
        p_outdoor: probability of the outdoor look (else indoor).
    """

    image_sizes_px: tuple[tuple[int, int], ...] = ((640, 480), (480, 360), (320, 240),
                                                   (416, 416), (640, 360))
    hfov_range_deg: tuple[float, float] = (50.0, 80.0)
    distance_range_m: tuple[float, float] = (1.0, 5.0)
    board_size_m: float = 0.5
    tilt_max_deg: float = 20.0
    brightness: float | None = None
    p_fake: float = 0.12
    p_none: float = 0.04
    p_photo: float = 0.55
    p_outdoor: float = 0.5


@dataclass(frozen=True)
class SceneTruth:
    """Ground truth of one scene.

    Attributes:
        kind: one of :data:`KINDS`.
        label: class index into ``LANDMARK_CLASSES``, ``-1`` for ``"fake"`` / ``"none"``.
        box: ``(x1, y1, x2, y2)`` pixels of the board (``None`` for ``"none"``).
        corners_px: the board's projected corners ``((u, v),) * 4`` (``None`` for ``"none"``).
        brightness: the paper's brightness value used (0-100).
        distance_m, yaw_deg, tilt_deg (roll, pitch), hfov_deg: the geometry.
        width, height: image size.
        background: name of the background; look: ``"indoor"`` or ``"outdoor"``.
    """

    kind: str
    label: int
    box: tuple[float, float, float, float] | None
    corners_px: tuple[tuple[float, float], ...] | None
    brightness: float
    distance_m: float
    yaw_deg: float
    tilt_deg: tuple[float, float]
    hfov_deg: float
    width: int
    height: int
    background: str
    look: str
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))


# ----------------------------------------------------------------------------- backgrounds
_PHOTOS = ("astronaut", "brick", "camera", "chelsea", "coffee", "coins", "grass", "gravel",
           "hubble_deep_field", "immunohistochemistry", "moon", "page", "rocket", "text", "clock",
           "cell", "stereo_motorcycle", "retina", "checkerboard")


@lru_cache(maxsize=1)
def _photos() -> dict[str, np.ndarray]:
    """scikit-image's bundled photographs as float32 RGB (grey ones stay single-channel)."""
    import skimage.data

    out = {}
    for name in _PHOTOS:
        try:
            img = getattr(skimage.data, name)()
        except Exception:  # a missing optional file: skip it, never download
            continue
        if isinstance(img, tuple):
            img = img[0]
        img = img[..., :3] if img.ndim == 3 else img
        out[name] = np.ascontiguousarray(img, dtype=np.float32) / 255.0
    if not out:
        raise RuntimeError("no scikit-image sample photographs found")
    return out


def _value_noise(rng: np.random.Generator, w: int, h: int, octaves: tuple[int, ...],
                 decay: float = 0.6) -> np.ndarray:
    """Multi-octave value noise in about [0, 1], ``(h, w)`` float32."""
    acc = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for cells in octaves:
        grid = rng.random((cells * h // max(w, h) + 2, cells + 2)).astype(np.float32)
        acc += amp * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= decay
    return np.clip(acc / total, 0, 1)


_TEXTURES = ("asphalt", "concrete", "grass", "soil", "tiles", "planks", "carpet", "sand")
_TEXTURE_RGB = {"asphalt": (0.25, 0.25, 0.27), "concrete": (0.55, 0.54, 0.5),
                "grass": (0.22, 0.42, 0.15), "soil": (0.36, 0.27, 0.18),
                "tiles": (0.7, 0.68, 0.62), "planks": (0.55, 0.38, 0.22),
                "carpet": (0.35, 0.2, 0.22), "sand": (0.72, 0.63, 0.45)}


def _procedural(rng: np.random.Generator, w: int, h: int) -> tuple[np.ndarray, str]:
    name = _TEXTURES[rng.integers(len(_TEXTURES))]
    base = np.array(_TEXTURE_RGB[name], np.float32) * rng.uniform(0.7, 1.3, 3)
    fine = _value_noise(rng, w, h, (128, 256), 0.8)
    coarse = _value_noise(rng, w, h, (3, 6, 12), 0.6)
    tex = 0.6 + 0.5 * coarse + rng.uniform(0.2, 0.7) * (fine - 0.5)
    if name in ("tiles", "planks"):
        period = rng.uniform(0.08, 0.3) * w
        ang = rng.uniform(0, math.pi)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        a = xx * math.cos(ang) + yy * math.sin(ang)
        b = -xx * math.sin(ang) + yy * math.cos(ang)
        line = (np.mod(a, period) < 2.5).astype(np.float32)
        if name == "tiles":
            line = np.maximum(line, (np.mod(b, period) < 2.5).astype(np.float32))
        tex = tex * (1 - 0.5 * line)
    img = np.clip(tex[..., None] * base, 0, 1)
    return img.astype(np.float32), f"texture:{name}"


def _photo(rng: np.random.Generator, w: int, h: int) -> tuple[np.ndarray, str]:
    photos = _photos()
    name = list(photos)[rng.integers(len(photos))]
    src = photos[name]
    sh, sw = src.shape[:2]
    frac = rng.uniform(0.35, 1.0)
    ch = int(min(sh, sw * h / w) * frac)
    cw = int(ch * w / h)
    y0, x0 = rng.integers(0, sh - ch + 1), rng.integers(0, max(1, sw - cw + 1))
    crop = src[y0:y0 + ch, x0:x0 + cw]
    img = cv2.resize(crop, (w, h), interpolation=cv2.INTER_AREA if cw > w else cv2.INTER_LINEAR)
    if img.ndim == 2:  # grey photo: tint it
        img = img[..., None] * rng.uniform(0.6, 1.1, 3).astype(np.float32)
    if rng.random() < 0.5:
        img = img[:, ::-1]
    if rng.random() < 0.5:
        img = img[::-1]
    return np.clip(np.ascontiguousarray(img), 0, 1).astype(np.float32), f"photo:{name}"


def _distractors(rng: np.random.Generator, img: np.ndarray) -> list[dict[str, Any]]:
    """Paint markings, patches, single rings and bars that are not landmarks (in place).

    Returns:
        one ``{"kind": "line" | "patch" | "ring" | "disc", "box": [x1, y1, x2, y2]}`` per
        distractor (pixels, unclipped; the refiner's training cuts "reject" crops around
        them). Recording them draws no random numbers: the images are as before.
    """
    h, w = img.shape[:2]
    out = []
    for _ in range(rng.integers(0, 4)):
        colour = tuple(float(c) for c in (rng.uniform(0.0, 1.0) * rng.uniform(0.8, 1.0, 3)))
        kind = rng.integers(4)
        p1 = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        size = int(rng.uniform(0.03, 0.25) * w)
        x, y = p1
        if kind == 0:
            p2 = (x + size, y + int(rng.integers(-size, size + 1)))
            t = int(rng.integers(2, 12))
            cv2.line(img, p1, p2, colour, t, cv2.LINE_AA)
            box = [x - t / 2, min(y, p2[1]) - t / 2, p2[0] + t / 2, max(y, p2[1]) + t / 2]
        elif kind == 1:
            cv2.rectangle(img, p1, (x + size, y + size // 2), colour, -1, cv2.LINE_AA)
            box = [x, y, x + size, y + size // 2]
        elif kind == 2:
            t = int(rng.integers(2, 8))
            cv2.circle(img, p1, size // 2, colour, t, cv2.LINE_AA)
            r = size // 2 + t / 2
            box = [x - r, y - r, x + r, y + r]
        else:
            cv2.circle(img, p1, size // 3, colour, -1, cv2.LINE_AA)
            r = size // 3
            box = [x - r, y - r, x + r, y + r]
        out.append({"kind": ("line", "patch", "ring", "disc")[kind],
                    "box": [float(v) for v in box]})
    return out


# ----------------------------------------------------------------------------- geometry
def _rotation(roll_deg: float, pitch_deg: float) -> np.ndarray:
    """Camera attitude relative to nadir: rotation about X (pitch) then Y (roll)."""
    a, b = math.radians(pitch_deg), math.radians(roll_deg)
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    return ry @ rx


@dataclass(frozen=True)
class BoardPlacement:
    """A fixed board pose (instead of a random one), e.g. for a simulated descent.

    Args:
        distance_m: camera height above the board plane.
        offset_m: ``(X, Y)`` of the board centre from the nadir point, metres (camera-nadir
            frame: X along image u, Y along image v when untilted).
        yaw_deg: board rotation about the vertical.
        tilt_deg: camera ``(roll, pitch)``.
    """

    distance_m: float
    offset_m: tuple[float, float] = (0.0, 0.0)
    yaw_deg: float = 0.0
    tilt_deg: tuple[float, float] = (0.0, 0.0)


def _board_corners(centre: np.ndarray, local: np.ndarray, dist: float, R: np.ndarray,
                   K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Projected corners ``(4, 2)`` and the board centre in the camera frame ``(3,)``."""
    pts = np.column_stack([centre[0] + local[:, 0], centre[1] + local[:, 1], np.full(4, dist)])
    cam = pts @ R.T
    uv = (cam @ K.T)[:, :2] / (cam @ K.T)[:, 2:]
    return uv, R @ np.array([centre[0], centre[1], dist])


def _place_board(rng: np.random.Generator, cfg: LandmarkSceneConfig, K: np.ndarray,
                 w: int, h: int, placement: BoardPlacement | None = None) -> dict[str, Any]:
    """Sample height, yaw, tilt and a board position whose corners all fall in the image
    (or use ``placement``)."""
    if placement is None:
        dist = rng.uniform(*cfg.distance_range_m)
        yaw = rng.uniform(0, 360)
        tilt = np.clip(rng.normal(0, cfg.tilt_max_deg / 2, 2), -cfg.tilt_max_deg,
                       cfg.tilt_max_deg)
    else:
        dist, yaw, tilt = placement.distance_m, placement.yaw_deg, np.array(placement.tilt_deg)
    R = _rotation(float(tilt[0]), float(tilt[1]))
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    half = cfg.board_size_m / 2
    local = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    local = local @ np.array([[c, s], [-s, c]])
    Kinv = np.linalg.inv(K)
    for attempt in range(30 if placement is None else 0):
        u, v = (rng.uniform(0.1, 0.9, 2) * (w, h)) if attempt < 29 else (w / 2, h / 2)
        ray = R.T @ (Kinv @ np.array([u, v, 1.0]))
        centre = ray * dist / ray[2]  # nadir frame, on the ground plane Z = dist
        uv, centre_cam = _board_corners(centre, local, dist, R, K)
        if (uv.min(0) >= 1).all() and (uv[:, 0] <= w - 2).all() and (uv[:, 1] <= h - 2).all():
            break
    if placement is not None:
        uv, centre_cam = _board_corners(np.array(placement.offset_m), local, dist, R, K)
    return {"distance_m": float(dist), "yaw_deg": float(yaw),
            "tilt_deg": (float(tilt[0]), float(tilt[1])), "corners": uv.astype(np.float32),
            "center_cam_m": tuple(float(v) for v in centre_cam)}


def _composite(img: np.ndarray, kind: str, corners: np.ndarray) -> None:
    """Warp the design (right pyramid level) onto the image at ``corners`` (in place)."""
    h, w = img.shape[:2]
    side = max(np.linalg.norm(corners[1] - corners[0]), np.linalg.norm(corners[3] - corners[0]))
    levels = _design_pyramid(kind)
    level = next((lv for lv in reversed(levels) if lv.shape[0] >= 1.5 * side), levels[0])
    s = level.shape[0]
    src = np.array([[0, 0], [s, 0], [s, s], [0, s]], np.float32) - 0.5
    H = cv2.getPerspectiveTransform(src, corners.astype(np.float32))
    board = cv2.warpPerspective(level, H, (w, h), flags=cv2.INTER_LINEAR)
    mask = cv2.warpPerspective(np.ones((s, s), np.float32), H, (w, h), flags=cv2.INTER_LINEAR)
    img *= 1 - mask[..., None]
    img += (board * mask)[..., None]


# ----------------------------------------------------------------------------- looks
def _light(rng: np.random.Generator, img: np.ndarray, outdoor: bool) -> np.ndarray:
    """Scene illumination: colour of the light, gain, gradient / vignette, soft shadow."""
    h, w = img.shape[:2]
    if outdoor:
        colour = np.array([1.0, rng.uniform(0.93, 1.0), rng.uniform(0.82, 1.0)], np.float32)
        gain = rng.uniform(0.9, 1.35)
    else:
        warm = rng.random() < 0.5
        colour = (np.array([1.0, 0.85, rng.uniform(0.55, 0.75)], np.float32) if warm
                  else np.array([rng.uniform(0.85, 0.95), 1.0, rng.uniform(0.85, 1.0)], np.float32))
        gain = rng.uniform(0.55, 1.0)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    ang = rng.uniform(0, 2 * math.pi)
    grad = 1 + rng.uniform(0, 0.35) * ((xx / w - 0.5) * math.cos(ang) + (yy / h - 0.5) *
                                      math.sin(ang))
    if not outdoor:
        r2 = ((xx - w / 2) / w) ** 2 + ((yy - h / 2) / h) ** 2
        grad *= 1 - rng.uniform(0.1, 0.6) * r2
    shade = grad
    if outdoor and rng.random() < 0.35:  # soft cast shadow of a straight edge
        a = rng.uniform(0, 2 * math.pi)
        d = (xx - rng.uniform(0, w)) * math.cos(a) + (yy - rng.uniform(0, h)) * math.sin(a)
        soft = 0.5 + 0.5 * np.tanh(d / rng.uniform(4, 30))
        shade = shade * (1 - rng.uniform(0.2, 0.5) * soft)
    return img * (gain * shade)[..., None] * colour


def apply_brightness(img: np.ndarray, brightness: float) -> np.ndarray:
    """The paper's brightness scale on a float image in [0, 1].

    Args:
        img: float image in [0, 1], any shape.
        brightness: 0 (black) .. 50 (unchanged) .. 100 (white).

    Returns:
        float image in [0, 1] (same shape).
    """
    if not 0 <= brightness <= 100:
        raise ValueError(f"brightness must be in [0, 100], got {brightness}")
    img = np.clip(img, 0, 1)
    if brightness <= 50:
        return img * (brightness / 50.0)
    return img + (1 - img) * ((brightness - 50) / 50.0)


def _degrade(rng: np.random.Generator, img: np.ndarray, brightness: float) -> np.ndarray:
    """Optical / motion blur, brightness, sensor noise, 8-bit quantisation -> uint8."""
    sigma = rng.uniform(0.0, 1.6)
    if sigma > 0.3:
        img = cv2.GaussianBlur(img, (0, 0), sigma)
    if rng.random() < 0.2:
        n = int(rng.integers(3, 8))
        k = np.zeros((n, n), np.float32)
        cv2.line(k, (0, int(rng.integers(n))), (n - 1, int(rng.integers(n))), 1.0, 1)
        img = cv2.filter2D(img, -1, k / k.sum())
    img = apply_brightness(img, brightness)
    noise = rng.uniform(0.0, 0.035)
    img = img + _gauss(rng, img.shape, noise)
    img = img + _gauss(rng, img.shape[:2], noise / 3)[..., None]  # luma noise
    return np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8)


def _gauss(rng: np.random.Generator, shape: tuple[int, ...], sigma: float) -> np.ndarray:
    """Gaussian noise seeded from ``rng`` (OpenCV's generator: 3x faster than numpy's here)."""
    out = np.empty((shape[0], int(np.prod(shape[1:]))), np.float32)
    cv2.setRNGSeed(int(rng.integers(2**31 - 1)))
    cv2.randn(out, 0.0, float(sigma))
    return out.reshape(shape)


def _sample_brightness(rng: np.random.Generator) -> float:
    """Training mix: a third near 50, the rest spread over 5..95 (the paper trains on 10, 90)."""
    if rng.random() < 0.33:
        return float(np.clip(rng.normal(50, 8), 0, 100))
    return float(rng.uniform(5, 95))


# ----------------------------------------------------------------------------- scenes
def _pick_kind(rng: np.random.Generator, cfg: LandmarkSceneConfig) -> str:
    r = rng.random()
    if r < cfg.p_fake:
        return "fake"
    if r < cfg.p_fake + cfg.p_none:
        return "none"
    return LANDMARK_CLASSES[rng.integers(len(LANDMARK_CLASSES))]


def render_scene(seed: int | np.random.Generator, config: LandmarkSceneConfig | None = None,
                 kind: str | None = None, placement: BoardPlacement | None = None
                 ) -> tuple[np.ndarray, SceneTruth]:
    """Render one scene.

    Args:
        seed: an int (deterministic) or a numpy ``Generator``.
        config: :class:`LandmarkSceneConfig` (default one if ``None``).
        kind: force one of :data:`KINDS`; ``None`` draws it from the config's mix.
        placement: a fixed :class:`BoardPlacement` (the board may then leave the frame; the
            box is clipped to the image).

    Returns:
        ``(rgb, truth)``: ``(H, W, 3)`` uint8 RGB and its :class:`SceneTruth`.

    Example:
        >>> rgb, truth = render_scene(0, kind="h_shape")
        >>> rgb.dtype, truth.label
        (dtype('uint8'), 1)
    """
    cfg = config or LandmarkSceneConfig()
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if kind is not None and kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS} or None, got {kind!r}")
    kind = kind or _pick_kind(rng, cfg)
    w, h = cfg.image_sizes_px[rng.integers(len(cfg.image_sizes_px))]
    hfov = rng.uniform(*cfg.hfov_range_deg)
    f = (w / 2) / math.tan(math.radians(hfov) / 2)
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    img, bg = _photo(rng, w, h) if rng.random() < cfg.p_photo else _procedural(rng, w, h)
    img = img.copy()
    distractors = _distractors(rng, img) if rng.random() < 0.6 else []
    pose = _place_board(rng, cfg, K, w, h, placement)
    if kind != "none":
        _composite(img, kind, pose["corners"])
    outdoor = rng.random() < cfg.p_outdoor
    img = _light(rng, img, outdoor)
    brightness = cfg.brightness if cfg.brightness is not None else _sample_brightness(rng)
    rgb = _degrade(rng, img.astype(np.float32), brightness)
    corners = pose["corners"]
    lo = np.maximum(corners.min(0), -0.5)
    hi = np.minimum(corners.max(0), (w - 0.5, h - 0.5))
    box = None if kind == "none" else (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    truth = SceneTruth(
        kind=kind, label=LANDMARK_CLASSES.index(kind) if kind in LANDMARK_CLASSES else -1,
        box=box, corners_px=None if kind == "none" else tuple(map(tuple, corners.tolist())),
        brightness=float(brightness), distance_m=pose["distance_m"], yaw_deg=pose["yaw_deg"],
        tilt_deg=pose["tilt_deg"], hfov_deg=float(hfov), width=w, height=h, background=bg,
        look="outdoor" if outdoor else "indoor",
        extra={"center_cam_m": pose["center_cam_m"], "fx_px": float(f),
               "distractors": distractors})
    return rgb, truth


def write_dataset(out_dir: str | Path, n: int, seed: int = 0,
                  config: LandmarkSceneConfig | None = None) -> Path:
    """Render ``n`` scenes into labelImg's layout.

    Writes ``images/NNNNNN.jpg``, ``labels/NNNNNN.txt`` (YOLO; empty for fake / none),
    ``annotations/NNNNNN.xml`` (Pascal VOC), ``classes.txt`` and ``truth.jsonl`` (one
    :class:`SceneTruth` per line, with ``"file"``). Scene ``i`` uses seed ``seed * 1_000_003 + i``.

    Returns:
        ``out_dir`` as a ``Path``.
    """
    from ledgepose.data import write_voc_xml, write_yolo_labels

    out = Path(out_dir)
    for sub in ("images", "labels", "annotations"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    (out / "classes.txt").write_text("\n".join(LANDMARK_CLASSES) + "\n")
    with open(out / "truth.jsonl", "w") as fh:
        for i in range(int(n)):
            rgb, truth = render_scene(seed * 1_000_003 + i, config)
            stem = f"{i:06d}"
            cv2.imwrite(str(out / "images" / f"{stem}.jpg"), rgb[..., ::-1],
                        [cv2.IMWRITE_JPEG_QUALITY, 92])
            boxes = [truth.box] if truth.label >= 0 else []
            labels = [truth.label] if truth.label >= 0 else []
            write_yolo_labels(out / "labels" / f"{stem}.txt", boxes, labels, truth.width,
                              truth.height)
            write_voc_xml(out / "annotations" / f"{stem}.xml", f"{stem}.jpg", boxes,
                          [LANDMARK_CLASSES[c] for c in labels], truth.width, truth.height, 3)
            fh.write(json.dumps({"file": f"images/{stem}.jpg", **truth.to_dict()}) + "\n")
    return out


def cli(argv: list[str]) -> int:
    """``ledgepose synth landmarks --n N --out DIR [--seed S] [--brightness B] [--p-fake P]
    [--p-none P]``."""
    p = argparse.ArgumentParser(prog="ledgepose synth landmarks",
                                description="Render synthetic landing-landmark scenes.")
    p.add_argument("--n", type=int, required=True, help="number of scenes")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--brightness", type=float, default=None,
                   help="fixed brightness 0-100 (default: the training mix)")
    p.add_argument("--p-fake", type=float, default=LandmarkSceneConfig.p_fake,
                   help="probability of a fake scene (default %(default)s)")
    p.add_argument("--p-none", type=float, default=LandmarkSceneConfig.p_none,
                   help="probability of an empty scene (default %(default)s)")
    args = p.parse_args(argv)
    if args.n < 1:
        p.error(f"--n must be >= 1, got {args.n}")
    if args.brightness is not None and not 0 <= args.brightness <= 100:
        p.error(f"--brightness must be in [0, 100], got {args.brightness}")
    if not (0 <= args.p_fake and 0 <= args.p_none and args.p_fake + args.p_none <= 1):
        p.error(f"--p-fake and --p-none must be >= 0 with a sum <= 1, got {args.p_fake} and "
                f"{args.p_none}")
    out = write_dataset(args.out, args.n, args.seed,
                        LandmarkSceneConfig(brightness=args.brightness, p_fake=args.p_fake,
                                            p_none=args.p_none))
    print(f"wrote {args.n} scenes to {out}")
    return 0
