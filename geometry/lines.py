"""Small numpy helpers for line segments ``(x1, y1, x2, y2)``: checks, angles, lengths, and a
canonical endpoint order. Used by merge, search and the baselines.

Angles follow the project convention ``atan2(dv, du) mod 180`` in ``[0, 180)`` (u right,
v down).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ledgepose.checks import describe

__all__ = ["as_segments", "segment_angles_deg", "segment_lengths", "canonicalize",
           "angle_diff_deg", "close_angle_pairs"]


def as_segments(segments: Any, name: str = "segments") -> np.ndarray:
    """``segments`` as a float64 ``(N, 4)`` array; rows with a non-finite value are dropped.

    Raises:
        TypeError: not array-like / not numeric.
        ValueError: wrong shape.
    """
    if hasattr(segments, "detach"):  # torch tensor
        segments = segments.detach().cpu().numpy()
    try:
        arr = np.asarray(segments, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a numeric (N, 4) array, got "
                        f"{describe(segments)}") from None
    if arr.size == 0:
        return np.zeros((0, 4), np.float64)
    if arr.ndim == 1 and arr.shape[0] == 4:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{name} must have shape (N, 4) (x1, y1, x2, y2), got shape {arr.shape}")
    return arr[np.isfinite(arr).all(axis=1)]


def segment_lengths(seg: np.ndarray) -> np.ndarray:
    """Euclidean lengths, shape ``(N,)``."""
    return np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])


def segment_angles_deg(seg: np.ndarray) -> np.ndarray:
    """Undirected angles ``atan2(dv, du) mod 180`` in ``[0, 180)``, shape ``(N,)``."""
    ang = np.degrees(np.arctan2(seg[:, 3] - seg[:, 1], seg[:, 2] - seg[:, 0])) % 180.0
    return np.where(ang >= 180.0, 0.0, ang)


def angle_diff_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest difference between undirected angles (degrees), in ``[0, 90]``; broadcasts."""
    d = np.abs(np.asarray(a) - np.asarray(b)) % 180.0
    return np.minimum(d, 180.0 - d)


def canonicalize(seg: np.ndarray) -> np.ndarray:
    """Swap endpoints so every direction ``p2 - p1`` has its angle in ``[0, 180)``.

    That is ``dv > 0``, or ``dv == 0`` and ``du >= 0``. Returns a new array.
    """
    dx, dy = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
    flip = (dy < 0) | ((dy == 0) & (dx < 0))
    out = seg.copy()
    out[flip] = seg[flip][:, [2, 3, 0, 1]]
    return out


PAIR_CHUNK = 1 << 16
"""Candidate pairs :func:`close_angle_pairs` forms at once (a bound on its memory)."""


def close_angle_pairs(ang: np.ndarray, tol_deg: float, strict: bool = False,
                      where: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``i < j`` with undirected angle difference ``<= tol_deg`` (``<`` when
    ``strict``), found by sorting (``O(N log N + pairs)``, not an ``N x N`` matrix).

    ``where``: optional elementwise ``(i, j) -> bool mask`` over candidate pairs (``i <= j``
    index arrays), a further condition applied before the final sort; the result is then
    the pairs above that pass it, in the same order. On the textured crops where most of the
    cost lies, the angle pairs are many (~300 k of 2,000 segments) and a cheap spatial test
    keeps a few percent of them: filtering first spares sorting the rest. The candidates
    are formed and tested :data:`PAIR_CHUNK` at a time, so that memory stays bounded when
    they are millions (4,838 segments of a textured 640 x 512 crop).

    Returns ``(i, j)`` sorted lexicographically.
    """
    n = len(ang)
    if n < 2:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    order = np.argsort(ang, kind="stable")
    a = ang[order]
    ext = np.concatenate([a, a + 180.0])  # the wrap at 180
    side = "left" if strict else "right"
    hi = np.searchsorted(ext, a + tol_deg, side=side)
    hi = np.minimum(hi, np.arange(n) + n)  # never pair with itself
    cnt = np.maximum(hi - np.arange(n) - 1, 0)  # the partners of sorted piece s: s+1 .. s+cnt
    first = np.concatenate([[0], np.cumsum(cnt)])  # pairs of the pieces before s
    keys, s0 = [], 0
    while first[s0] < first[-1]:  # sources s0 .. s1 - 1: about PAIR_CHUNK pairs
        s1 = max(int(np.searchsorted(first, first[s0] + PAIR_CHUNK, side="right")) - 1, s0 + 1)
        c = cnt[s0:s1]
        src = np.repeat(np.arange(s0, s1), c)
        dst = (src + 1 + np.arange(len(src)) - np.repeat(first[s0:s1] - first[s0], c)) % n
        i, j = order[src], order[dst]
        i, j = np.minimum(i, j), np.maximum(i, j)
        keep = i != j
        if where is not None:
            keep &= where(i, j)
        keys.append(i[keep] * n + j[keep])
        s0 = s1
    if not keys:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    key = np.sort(np.concatenate(keys))
    if tol_deg >= 90.0 and len(key):  # only a window of half the circle or more meets a pair twice
        key = key[np.concatenate([[True], key[1:] != key[:-1]])]
    return key // n, key % n  # (np.unique's hashing costs ~10x this sort)
