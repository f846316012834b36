"""A deliberately different, simple thermal ledge renderer for the cross-renderer check of
``ledgepose bench detector``.

It shares no code or texture model with :mod:`ledgepose.synth.thermal`: the scene is drawn
directly in image space (no camera model or ray casting): two half-planes (roof, ground)
separated by a band (the ledge top) at a random angle, offset and pixel width; sinusoidal
and blob textures instead of the main renderer's; clutter (rectangles, discs, thin lines);
box blur instead of a Gaussian PSF; row (not column) noise; and output as float degrees C,
uint8 or palette RGB instead of uint16 counts. Frame sizes include ones no preset has.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["AltScene", "render_alt_scene"]

_SIZES = ((120, 160), (240, 320), (288, 382), (480, 640), (512, 640), (256, 336))


@dataclass(frozen=True)
class AltScene:
    """Attributes:
    frame: ``(H, W)`` float32 degC, ``(H, W)`` uint8, or ``(H, W, 3)`` uint8 palette RGB.
    box: ``(x1, y1, x2, y2)`` of the ledge band in frame pixels, or None (negative).
    orientation_deg: band axis ``atan2(dv, du) mod 180`` or None.
    kind: ``"float"``, ``"uint8"`` or ``"palette"``.
    """

    frame: np.ndarray
    box: tuple[float, float, float, float] | None
    orientation_deg: float | None
    kind: str


def _texture(rng: np.random.Generator, h: int, w: int, amp: float) -> np.ndarray:
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    tex = np.zeros((h, w), np.float32)
    for _ in range(4):
        k = rng.uniform(0.01, 0.2, 2)
        tex += np.sin(k[0] * u + k[1] * v + rng.uniform(0, 6.3)).astype(np.float32)
    blobs = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 6)
    return amp * (0.25 * tex + 3.0 * blobs)


def _clutter(rng: np.random.Generator, img: np.ndarray, base_t: float) -> None:
    h, w = img.shape
    for _ in range(int(rng.integers(0, 6))):
        t = base_t + rng.uniform(-8, 20)
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        s = int(rng.integers(4, max(6, w // 8)))
        if rng.uniform() < 0.5:
            cv2.rectangle(img, (x, y), (x + s, y + int(s * rng.uniform(0.3, 2))), float(t), -1)
        else:
            cv2.circle(img, (x, y), s // 2, float(t), -1)
    for _ in range(int(rng.integers(0, 3))):  # thin pipes in any direction
        p = rng.uniform(0, 1, 4) * [w, h, w, h]
        cv2.line(img, (int(p[0]), int(p[1])), (int(p[2]), int(p[3])),
                 float(base_t + rng.uniform(-6, 10)), int(rng.integers(1, 4)))


def _band(h: int, w: int, theta: float, offset: float, width: float) -> tuple[np.ndarray, ...]:
    """Signed distance of each pixel from the band centre line, and the band mask."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    n = np.array([-np.sin(theta), np.cos(theta)], np.float32)
    d = (u - w / 2) * n[0] + (v - h / 2) * n[1] - offset
    return d, np.abs(d) <= width / 2


def render_alt_scene(seed: int, negative: bool = False) -> AltScene:
    """Render one scene deterministically from ``seed``."""
    rng = np.random.default_rng(seed + 7_000_003)
    h, w = _SIZES[int(rng.integers(len(_SIZES)))]
    theta = rng.uniform(0, np.pi)
    width = rng.uniform(4, max(5.0, 0.12 * min(h, w)))
    offset = rng.uniform(-0.25, 0.25) * min(h, w)
    t_ledge, t_roof, t_ground = 25 + rng.uniform(-10, 15), 0.0, 0.0
    t_roof = t_ledge + rng.choice([-1, 1]) * rng.uniform(3, 15)
    t_ground = t_ledge + rng.choice([-1, 1]) * rng.uniform(2, 12)
    d, band = _band(h, w, theta, offset, width)
    img = np.where(d < 0, t_roof, t_ground).astype(np.float32)
    if negative:
        img[:] = t_roof
        band = np.zeros_like(band)
    img += _texture(rng, h, w, rng.uniform(0.3, 1.5))
    img[band] = t_ledge + rng.normal(0, 0.3, int(band.sum())).astype(np.float32)
    _clutter(rng, img, t_roof)
    k = int(rng.integers(1, 4)) * 2 + 1
    img = cv2.blur(img, (k, k))
    img += rng.normal(0, rng.uniform(0.05, 0.3), (h, 1)).astype(np.float32)  # row noise
    img += rng.normal(0, rng.uniform(0.05, 0.2), (h, w)).astype(np.float32)
    box = None
    if band.any():
        vs, us = np.nonzero(band)
        box = (float(us.min()) - 0.5, float(vs.min()) - 0.5, float(us.max()) + 0.5,
               float(vs.max()) + 0.5)
    angle = None if box is None else float(np.degrees(theta) % 180.0)
    return _encode(rng, img, box, angle)


def _encode(rng: np.random.Generator, img: np.ndarray, box, angle) -> AltScene:
    kind = ("float", "uint8", "palette")[int(rng.integers(3))]
    if kind == "float":
        return AltScene(img.astype(np.float32), box, angle, kind)
    lo, hi = np.percentile(img, [0.5, 99.5])
    u8 = np.clip((img - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    if kind == "uint8":
        return AltScene(u8, box, angle, kind)
    from ledgepose.io import palette

    return AltScene(palette("iron")[u8], box, angle, kind)
