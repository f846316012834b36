"""Reading thermal frames and turning them into one scalar channel.

``read_frame(path)`` accepts 8/16-bit PNG/TIFF (grey), ``.npy`` (degrees C or counts),
and palette-coloured JPEG/PNG exports (iron, rainbow, jet, ...), which are inverted to a
scalar relative temperature in [0, 1] by nearest palette colour. ``robust_normalize`` maps
any scalar frame to float32 [0, 1] by percentiles.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ledgepose.checks import as_numpy_frame, describe

__all__ = [
    "read_frame", "to_scalar", "counts_to_celsius", "celsius_to_counts", "robust_normalize",
    "invert_palette", "palette", "PALETTES", "IMAGE_SUFFIXES",
]

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".npy")
PALETTES = ("iron", "rainbow", "jet", "inferno", "hot", "turbo")
_CV_MAPS = {"rainbow": cv2.COLORMAP_RAINBOW, "jet": cv2.COLORMAP_JET,
            "inferno": cv2.COLORMAP_INFERNO, "hot": cv2.COLORMAP_HOT,
            "turbo": cv2.COLORMAP_TURBO}
# "Ironbow" as thermal cameras export it: black -> indigo -> magenta -> orange -> yellow -> white.
_IRON_KNOTS = np.array([
    [0.00, 0, 0, 0], [0.15, 32, 0, 110], [0.35, 145, 10, 150], [0.55, 220, 60, 60],
    [0.75, 250, 150, 0], [0.90, 255, 220, 40], [1.00, 255, 255, 245]], np.float64)


def counts_to_celsius(counts: np.ndarray, scale: float = 10.0,
                      offset: float = 1000.0) -> np.ndarray:
    """Optris counts -> degrees C: ``T = (counts - offset) / scale`` (float32)."""
    return ((counts.astype(np.float32) - offset) / scale).astype(np.float32)


def celsius_to_counts(t_c: np.ndarray, scale: float = 10.0,
                      offset: float = 1000.0) -> np.ndarray:
    """Degrees C -> Optris uint16 counts ``10 * T + 1000``, rounded and clipped to uint16."""
    counts = np.rint(np.asarray(t_c, np.float64) * scale + offset)
    return np.clip(counts, 0, 65535).astype(np.uint16)


@cache
def palette(name: str) -> np.ndarray:
    """The 256x3 uint8 **RGB** colour table of a named palette."""
    if name == "iron":
        x = np.linspace(0, 1, 256)
        rgb = [np.interp(x, _IRON_KNOTS[:, 0], _IRON_KNOTS[:, c]) for c in (1, 2, 3)]
        return np.clip(np.rint(np.stack(rgb, -1)), 0, 255).astype(np.uint8)
    if name in _CV_MAPS:
        bgr = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], _CV_MAPS[name])[:, 0]
        return bgr[:, ::-1].copy()
    raise ValueError(f"unknown palette {name!r}; choose one of {PALETTES}")


def invert_palette(rgb: np.ndarray, names: tuple[str, ...] = PALETTES,
                   max_residual: float = 12.0) -> tuple[np.ndarray, str]:
    """Map a palette-coloured RGB image back to a scalar in [0, 1].

    Each candidate palette is tried; the one whose nearest colours fit best (mean RGB
    distance) wins. When none fits within ``max_residual`` (e.g. a photo, not a thermal
    export), luminance is used and the name is ``"luminance"``. Burnt-in text and logos fit
    no palette; they only raise the residual of their own pixels.

    Returns:
        ``(scalar (H, W) float32 in [0, 1], palette name)``.
    """
    h, w = rgb.shape[:2]
    # Quantise to 6 bits a channel so the lookup is a 64^3 table per palette, not N x 256.
    q = (rgb.reshape(-1, 3) >> 2).astype(np.int32)
    codes = (q[:, 0] << 12) | (q[:, 1] << 6) | q[:, 2]
    uniq, inv = np.unique(codes, return_inverse=True)
    ucol = np.stack([(uniq >> 12) & 63, (uniq >> 6) & 63, uniq & 63], -1) * 4.0 + 2.0
    best = (np.inf, None, "")
    for name in names:
        tab = palette(name).astype(np.float64)
        d2 = ((ucol[:, None, :] - tab[None]) ** 2).sum(-1)
        idx = d2.argmin(1)
        resid = np.sqrt(d2[np.arange(len(uniq)), idx])[inv].mean()
        if resid < best[0]:
            best = (resid, idx, name)
    if best[0] > max_residual:
        lum = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0
        return lum, "luminance"
    scalar = (best[1][inv] / 255.0).astype(np.float32).reshape(h, w)
    return scalar, best[2]


def read_frame(path: str | Path) -> np.ndarray:
    """Read one thermal frame from disk as a single channel.

    Returns:
        ``(H, W)`` array: uint16 counts for 16-bit PNG/TIFF, uint8 for 8-bit grey images,
        float32 for ``.npy`` (as stored, e.g. degrees C) and float32 [0, 1] for
        palette-coloured exports.

    Raises:
        ValueError: missing, zero-byte, truncated or undecodable file, unsupported suffix,
            wrong shape, or no finite value (the message names the path).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"frame file not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise ValueError(f"unsupported frame file type {suffix!r} for {path}; "
                         f"expected one of {IMAGE_SUFFIXES}")
    if path.stat().st_size == 0:
        raise ValueError(f"frame file is empty (0 bytes): {path}")
    if suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise ValueError(f"could not read {path} as .npy: {exc}") from None
        if arr.dtype.kind not in "uif":
            raise ValueError(f"{path}: .npy frame must be numeric, got dtype {arr.dtype}")
        arr = arr.astype(np.float32) if arr.dtype.kind == "f" else arr
    else:
        data = np.fromfile(path, dtype=np.uint8)
        arr = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise ValueError(f"could not decode {path} as an image (corrupt or truncated?)")
        if arr.ndim == 3 and arr.shape[2] == 4:
            arr = arr[..., :3]
        if arr.ndim == 3:
            arr = arr[..., ::-1]  # BGR -> RGB: never BGR past this point
    try:
        frame = as_numpy_frame(arr, name=f"frame {path}")
    except (TypeError, ValueError) as exc:
        raise ValueError(str(exc)) from None
    return to_scalar(frame) if frame.ndim == 3 else frame


def to_scalar(frame: Any, name: str = "frame") -> np.ndarray:
    """One scalar channel from any accepted frame: grey passes through, RGB that is really
    grey (R == G == B) takes one channel, palette RGB is inverted (:func:`invert_palette`).
    """
    frame = as_numpy_frame(frame, name)
    if frame.ndim == 2:
        return frame
    if frame.dtype != np.uint8:
        raise TypeError(f"{name}: colour frames must be uint8 RGB, got {describe(frame)}")
    r, g, b = frame[..., 0], frame[..., 1], frame[..., 2]
    if np.array_equal(r, g) and np.array_equal(g, b):
        return frame[..., 0].copy()
    return invert_palette(frame)[0]


def percentiles(values: np.ndarray, pcts: tuple[float, ...]) -> np.ndarray:
    """``np.percentile(values, pcts)`` (method "linear"), the same numbers, by one selection.

    Only the order statistics either side of each percentile are needed: one
    ``np.partition`` puts them in place (every one at once), and they are interpolated
    exactly as NumPy does (its ``_lerp``, which takes the upper neighbour for fractions >=
    0.5). The 1st and 99th percentiles of 145k float32 values took 2.2 ms, NumPy's own 2.4
    ms and the full sort used before 5.5 ms on this project's CPU
    (``docs/experiments/s29/percentile_cost.py``). ``values`` is flattened; it must not be
    empty; with a NaN among them the answer is NumPy's (NaN).
    """
    a = np.asarray(values).ravel()
    if a.size == 0:
        raise ValueError("percentiles of an empty array")
    a = a if a.dtype.kind == "f" else a.astype(np.float64)
    if np.isnan(a).any():  # NumPy's answer is NaN; a partition would put NaN last instead
        return np.percentile(a, pcts)
    q = np.asarray(pcts, np.float64) / 100.0
    idx = q * (a.size - 1)
    lo = np.floor(idx).astype(np.intp)
    hi = np.minimum(lo + 1, a.size - 1)
    a = np.partition(a, np.unique(np.concatenate([lo, hi])))
    t = idx - lo
    va, vb = a[lo], a[hi]
    diff = vb - va  # in the input's precision, as NumPy's _lerp
    return np.where(t >= 0.5, vb - diff * (1 - t), va + diff * t)


def robust_normalize(frame: np.ndarray, lo_pct: float = 1.0, hi_pct: float = 99.0,
                     mask: np.ndarray | None = None) -> np.ndarray:
    """Scalar frame -> float32 in [0, 1] by the ``lo_pct``/``hi_pct`` percentiles.

    Non-finite pixels become 0 after scaling. A flat frame maps to all zeros. Percentiles
    are taken over ``mask`` when given (e.g. a crop of interest).
    """
    x = np.asarray(frame, np.float32)
    finite = np.isfinite(x)
    sel = finite if mask is None else (finite & mask)
    vals = x[sel] if sel.any() else x[finite]
    if vals.size == 0:
        raise ValueError(f"frame has no finite values, shape {x.shape}")
    lo, hi = percentiles(vals, (lo_pct, hi_pct))
    if hi - lo < 1e-6:
        lo, hi = float(vals.min()), float(vals.max())
    if hi - lo < 1e-6:
        return np.zeros_like(x)
    out = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    out[~finite] = 0.0
    return out.astype(np.float32)
