"""Procedural textures at metric scale and analytic edge coverage for the thermal renderer.

Textures are smooth periodic noise tiles (a fixed bank, generated once from a constant seed,
so renders stay deterministic by scene seed) sampled at surface coordinates in metres:
the same surface seen from twice as high shows its texture at half the pixel scale. Octaves
finer than the pixel footprint are dropped, as the optics would average them.

Coverage: a surface bounded by ``lo <= c <= hi`` (``c`` a plane coordinate, linear across one
pixel) covers ``ramp((c - lo) / g) * ramp((hi - c) / g)`` of a pixel, ``g`` the change of ``c``
per pixel. The ramp is symmetric, so after any symmetric blur the 50 % crossing of the edge is
exactly at the geometric edge, which is what makes sub-pixel edge truth exact.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

__all__ = ["noise_bank", "texture", "fractal", "ramp", "band", "frac", "TEXELS_PER_CELL"]

TEXELS_PER_CELL = 16.0
_BANK_SIZE = 512
_BANK_TILES = 4
_OCTAVES = 4
_GAIN = 0.55


@lru_cache(maxsize=1)
def noise_bank() -> np.ndarray:
    """``(4 tiles, 4 levels, 513, 513)`` float32 periodic fractal noise (one wrapped texel).

    Level ``k`` holds the first ``k + 1`` octaves (feature sizes 16, 8, 4, 2 texels, amplitude
    x0.55 per octave), normalised so that the full sum has unit std; a surface seen with a
    coarse pixel footprint samples a lower level (the optics average the fine octaves away).
    """
    rng = np.random.default_rng(20261213)
    n = _BANK_SIZE
    f = np.fft.fftfreq(n)
    f2 = f[None, :] ** 2 + f[:, None] ** 2
    filt = np.exp(-2.0 * (np.pi * TEXELS_PER_CELL / 2.5) ** 2 * f2)
    base = np.fft.ifft2(np.fft.fft2(rng.standard_normal((_BANK_TILES, _OCTAVES, n, n))) * filt).real
    base /= base.std(axis=(2, 3), keepdims=True)
    idx = np.arange(n)
    out = np.zeros((_BANK_TILES, _OCTAVES, n + 1, n + 1), np.float32)
    norm = math.sqrt(sum(_GAIN ** (2 * j) for j in range(_OCTAVES)))
    for t in range(_BANK_TILES):
        acc = np.zeros((n, n))
        for j in range(_OCTAVES):
            k = (idx * 2**j) % n  # octave j repeats 2**j times: still periodic on the tile
            acc += _GAIN**j * base[t, j][np.ix_(k, k)]
            out[t, j, :n, :n] = acc / norm
    out[:, :, n, :] = out[:, :, 0, :]  # one wrapped row and column for bilinear sampling
    out[:, :, :, n] = out[:, :, :, 0]
    return out


def texture(tile: int, a_m: np.ndarray, b_m: np.ndarray, cell_m: float,
            offset: tuple[float, float] = (0.0, 0.0), level: int = 0) -> np.ndarray:
    """Sample bank tile ``tile`` (its first ``level + 1`` octaves) at metric coordinates.

    ``cell_m`` is the feature size of the coarsest octave. Shape: ``a_m``, ``b_m`` ``(H, W)``
    float32 (or ``(N,)``) -> the same shape, float32.
    """
    k = TEXELS_PER_CELL / cell_m
    mx = a_m * np.float32(k) + np.float32(offset[0])
    my = b_m * np.float32(k) + np.float32(offset[1])
    src = noise_bank()[tile % _BANK_TILES, min(max(level, 0), _OCTAVES - 1)]
    # Wrap by hand into the padded tile: remap's own BORDER_WRAP is 3x slower.
    for m in (mx, my):  # m - floor(m / n) * n: np.mod on floats is several times slower
        m -= np.floor(m * np.float32(1.0 / _BANK_SIZE)) * np.float32(_BANK_SIZE)
    if mx.ndim == 1:  # remap wants 2D maps shorter than 32767: fold into rows of 1024
        n = len(mx)
        if n == 0:
            return np.zeros(0, np.float32)
        pad = (-n) % 1024
        mx2 = np.pad(mx, (0, pad)).reshape(-1, 1024)
        my2 = np.pad(my, (0, pad)).reshape(-1, 1024)
        out = cv2.remap(src, mx2, my2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return out.reshape(-1)[:n]
    return cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def fractal(rng: np.random.Generator, a_m: np.ndarray, b_m: np.ndarray, cell_m: float,
            amp_k: float, footprint_m: float) -> np.ndarray:
    """Fractal noise of coarsest feature ``cell_m`` and std about ``amp_k`` (kelvin).

    Octaves whose feature size is below ~0.7 pixel footprint are left out. One remap.
    """
    tile = int(rng.integers(_BANK_TILES))
    off = (float(rng.uniform(0, _BANK_SIZE)), float(rng.uniform(0, _BANK_SIZE)))
    level = 0
    while level + 1 < _OCTAVES and cell_m / 2 ** (level + 1) >= 0.7 * footprint_m:
        level += 1
    out = texture(tile, a_m, b_m, cell_m, off, level)
    out *= np.float32(amp_k)
    return out


def frac(x: np.ndarray) -> np.ndarray:
    """``x mod 1`` for floats (``x - floor(x)``; much faster than ``np.mod``)."""
    return x - np.floor(x)


def ramp(x: np.ndarray) -> np.ndarray:
    """``clip(x + 0.5, 0, 1)``: area of a pixel on the positive side of an edge at ``-x`` px."""
    y = x + np.float32(0.5)
    return np.clip(y, np.float32(0.0), np.float32(1.0), out=y)


def band(c: np.ndarray, lo: float | np.ndarray, hi: float | np.ndarray,
         g: np.ndarray | float) -> np.ndarray:
    """Coverage of ``lo <= c <= hi`` per pixel; ``g`` is the change of ``c`` per pixel."""
    inv = np.float32(1.0) / g
    return ramp((c - lo) * inv) * ramp((hi - c) * inv)
