"""Drawn test images with known geometry (tests and doctests; not the scene renderer).

A straight strip (the ledge) of ``width_px`` at ``angle_deg`` through ``center_px``, a
"roof" on one side and "ground" on the other, optional parallel distractor strips (pipes),
anti-aliased by exact area coverage of a linear ramp, then Gaussian blur and noise. Values
are float32 in [0, 1]. The true edges are the lines at +-width/2 from the centre line.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["draw_ledge", "true_edges"]


def _coverage(d: np.ndarray) -> np.ndarray:
    """Fraction of a unit pixel on the positive side of a line at signed distance ``d``."""
    return np.clip(d + 0.5, 0.0, 1.0)


def draw_ledge(shape: tuple[int, int] = (120, 160), angle_deg: float = 20.0,
               width_px: float = 10.0, center_px: tuple[float, float] | None = None,
               ledge: float = 0.7, roof: float = 0.45, ground: float = 0.15,
               pipes: tuple[tuple[float, float, float], ...] = (), blur_px: float = 1.0,
               noise: float = 0.01, seed: int = 0) -> np.ndarray:
    """Render the strip; ``pipes`` holds ``(offset_px, width_px, value)`` parallel strips.

    The roof lies on the side of the normal ``n = (-sin a, cos a)`` (offset > 0).
    """
    h, w = shape
    cx, cy = ((w - 1) / 2.0, (h - 1) / 2.0) if center_px is None else center_px
    a = math.radians(angle_deg)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    d = (xx - cx) * -math.sin(a) + (yy - cy) * math.cos(a)
    half = width_px / 2.0
    on_roof = _coverage(d - half)
    roof_img, ground_img = np.full_like(d, roof), np.full_like(d, ground)
    for off, pw, val in pipes:  # painted onto the roof layer (offset > 0) or the ground
        cov = _coverage(d - off + pw / 2) - _coverage(d - off - pw / 2)
        if off > 0:
            roof_img = roof_img * (1 - cov) + val * cov
        else:
            ground_img = ground_img * (1 - cov) + val * cov
    # area fractions of ground, ledge and roof in each pixel add up to one
    img = ground_img * (1 - _coverage(d + half)) + roof_img * on_roof
    img = img + ledge * (_coverage(d + half) - on_roof)
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    img = img + np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return np.clip(img, 0.0, 1.0).astype(np.float32)


def true_edges(shape: tuple[int, int], angle_deg: float, width_px: float,
               center_px: tuple[float, float] | None = None, half_length_px: float = 40.0
               ) -> np.ndarray:
    """``(2, 4)`` the two true edges of :func:`draw_ledge`, ``half_length_px`` each way."""
    h, w = shape
    cx, cy = ((w - 1) / 2.0, (h - 1) / 2.0) if center_px is None else center_px
    a = math.radians(angle_deg)
    t = np.array([math.cos(a), math.sin(a)])
    n = np.array([-math.sin(a), math.cos(a)])
    c = np.array([cx, cy])
    out = []
    for s in (-width_px / 2.0, width_px / 2.0):
        p = c + s * n
        out.append(np.concatenate([p - half_length_px * t, p + half_length_px * t]))
    return np.array(out)
