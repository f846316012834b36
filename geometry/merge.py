"""Collinear merging of line segments (the paper's "merge of lines", section III-B).

The paper: "We apply the Hough transformation to correct the discontinuities by merging the
lines with their neighbors with the same orientation. The lines with the gap less than
d_gap will be merged together, and those lines with the length less than d_length will be
removed." It gives no tolerances and no procedure. Read as a Hough transform would group
them: two segments belong to one line when their directions agree (``angle_tol_deg``), they
lie on the same offset (every endpoint of the shorter within ``offset_tol_px`` of the
longer's line, i.e. the same ``rho`` bin) and the gap between them along the common
direction is below ``d_gap_px`` (overlapping pieces have a negative gap). Directions are
undirected, so LSD's two reports of one edge (one per gradient polarity, opposite
directions, a pixel apart) fall into one line.

The groups are the connected components of that pairwise relation, so the result does not
depend on the input order (unlike a greedy pass; :func:`merge_segments_greedy` is the
literal-paper baseline). A component becomes one segment: the length-weighted mean
direction (doubled-angle average) and offset, spanning the extreme endpoint projections.
Merging repeats until no pair qualifies, so ``merge(merge(x)) == merge(x)``. Only then are
lines shorter than ``d_length_px`` dropped (short pieces still help to bridge gaps).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from ledgepose.geometry.lines import (
    as_segments,
    canonicalize,
    close_angle_pairs,
    segment_angles_deg,
    segment_lengths,
)
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["MergeConfig", "merge_segments", "merge_segments_greedy"]


@dataclass(frozen=True)
class MergeConfig:
    """Settings of :func:`merge_segments`.

    Attributes:
        angle_tol_deg: largest direction difference of two pieces of one line.
        offset_tol_px: largest distance of the shorter piece's endpoints from the longer
            piece's line (keep below the narrowest ledge in pixels, or its edges merge).
        d_gap_px: pieces whose gap along the line is below this are joined (paper: d_gap).
        d_length_px: merged lines shorter than this are dropped (paper: d_length).
        max_rounds: bound on the merge-until-stable loop.
    """

    angle_tol_deg: float = 3.0
    offset_tol_px: float = 1.2
    d_gap_px: float = 12.0
    d_length_px: float = 10.0
    max_rounds: int = 8


def _related_pairs(seg: np.ndarray, cfg: MergeConfig, fresh: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``i < j`` of pieces that belong to one line (only pairs with a ``fresh``
    piece when that ``(N,)`` mask is given)."""
    ang = segment_angles_deg(seg)
    near = _near(seg, cfg)
    if fresh is None:
        i, j = close_angle_pairs(ang, cfg.angle_tol_deg, where=near)
    else:
        i, j = _fresh_angle_pairs(ang, np.flatnonzero(fresh), cfg.angle_tol_deg, where=near)
    return _qualifying(seg, i, j, cfg)


def _near(seg: np.ndarray, cfg: MergeConfig) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """A test of index pairs ``(i, j)`` that can qualify: a necessary condition, cheap on
    the many angle pairs of a textured crop. Related pieces have midpoints within (La + Lb)
    / 2 + d_gap + offset_tol, up to the small tilt between the pair's common direction and
    either piece's (at most the angle tolerance)."""
    length = segment_lengths(seg)
    mx, my = 0.5 * (seg[:, 0] + seg[:, 2]), 0.5 * (seg[:, 1] + seg[:, 3])
    c = 1.0 - np.sin(np.radians(min(cfg.angle_tol_deg, 60.0)))

    def near(i: np.ndarray, j: np.ndarray) -> np.ndarray:
        reach = (0.5 * (length[i] + length[j]) + cfg.d_gap_px + cfg.offset_tol_px) / c + 1e-6
        dx, dy = mx[i] - mx[j], my[i] - my[j]
        return dx * dx + dy * dy <= reach * reach

    return near


def _qualifying(seg: np.ndarray, i: np.ndarray, j: np.ndarray, cfg: MergeConfig
                ) -> tuple[np.ndarray, np.ndarray]:
    """The pairs ``(i, j)`` (angles already close) whose pieces lie on one line with a gap
    below ``d_gap_px``."""
    if len(i) == 0:
        return i, j
    length = segment_lengths(seg)
    # measure from the longer piece ("a") to the shorter ("b")
    swap = length[j] > length[i]
    a, b = np.where(swap, j, i), np.where(swap, i, j)
    ax, ay = seg[a, 0], seg[a, 1]
    tx, ty = (seg[a, 2] - ax) / length[a], (seg[a, 3] - ay) / length[a]
    lat = np.maximum(np.abs((seg[b, 0] - ax) * ty - (seg[b, 1] - ay) * tx),
                     np.abs((seg[b, 2] - ax) * ty - (seg[b, 3] - ay) * tx))
    # common direction of the pair (sign-aligned sum), then the gap between the intervals
    ux, uy = (seg[b, 2] - seg[b, 0]) / length[b], (seg[b, 3] - seg[b, 1]) / length[b]
    sgn = np.where(tx * ux + ty * uy < 0, -1.0, 1.0)
    cx, cy = tx + sgn * ux, ty + sgn * uy
    cn = np.maximum(np.hypot(cx, cy), 1e-12)
    cx, cy = cx / cn, cy / cn
    pa1, pa2 = seg[a, 0] * cx + seg[a, 1] * cy, seg[a, 2] * cx + seg[a, 3] * cy
    pb1, pb2 = seg[b, 0] * cx + seg[b, 1] * cy, seg[b, 2] * cx + seg[b, 3] * cy
    gap = np.maximum(np.minimum(pb1, pb2) - np.maximum(pa1, pa2),
                     np.minimum(pa1, pa2) - np.maximum(pb1, pb2))
    ok = (lat <= cfg.offset_tol_px) & (gap < cfg.d_gap_px)
    return i[ok], j[ok]


def _fresh_angle_pairs(ang: np.ndarray, fresh: np.ndarray, tol_deg: float,
                       where: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """What :func:`close_angle_pairs` gives (``where`` as there), restricted to the pairs
    with a piece of ``fresh`` (indices), without forming the others: each fresh piece's
    window of the sorted angles (``O(N log N + F x window)``)."""
    n = len(ang)
    if n < 2 or len(fresh) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    order = np.argsort(ang, kind="stable")
    a = ang[order]
    ext = np.concatenate([a - 180.0, a, a + 180.0])  # the wrap at 180, both ways
    f_ang = ang[fresh]
    lo = np.searchsorted(ext, f_ang - tol_deg, side="left")
    hi = np.searchsorted(ext, f_ang + tol_deg, side="right")
    cnt = hi - lo
    src = np.repeat(fresh, cnt)
    start = np.repeat(lo - (np.cumsum(cnt) - cnt), cnt)
    dst = order[(start + np.arange(len(src))) % n]
    i, j = np.minimum(src, dst), np.maximum(src, dst)
    keep = i != j
    if where is not None:
        keep &= where(i, j)
    key = np.sort(i[keep] * n + j[keep])  # a fresh-fresh pair is met from both sides
    key = key[np.concatenate([[True], key[1:] != key[:-1]])] if len(key) else key
    return key // n, key % n


def _pair_relation(seg: np.ndarray, cfg: MergeConfig) -> np.ndarray:
    """Boolean ``(N, N)``: pieces ``i`` and ``j`` belong to one line (symmetric, no diagonal)."""
    n = len(seg)
    i, j = _related_pairs(seg, cfg)
    rel = np.zeros((n, n), bool)
    rel[i, j] = True
    rel[j, i] = True
    return rel


def _components(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Connected-component labels of ``n`` nodes joined by edges ``(i, j)``; each label is
    the smallest member index (scipy's sparse graph search, then the minimum per group)."""
    graph = coo_matrix((np.ones(len(i), bool), (i, j)), shape=(n, n))
    n_comp, comp = connected_components(graph, directed=False)
    first = np.full(n_comp, n)
    np.minimum.at(first, comp, np.arange(n))
    return first[comp]


def _fit_groups(seg: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One segment per label: length-weighted (theta, rho) and the extreme projections;
    and which of them are new (groups of two or more; a lone piece is copied as it is)."""
    # labels are member indices in [0, N) (the smallest of each group): a bincount gives
    # what np.unique would, for a fraction of its cost
    present = np.bincount(labels, minlength=len(labels)) > 0
    uniq = np.nonzero(present)[0]
    inv = (np.cumsum(present) - 1)[labels]
    out = np.empty((len(uniq), 4))
    length = segment_lengths(seg)
    ang2 = np.radians(2.0 * segment_angles_deg(seg))
    c = np.bincount(inv, length * np.cos(ang2), len(uniq))
    s = np.bincount(inv, length * np.sin(ang2), len(uniq))
    th = 0.5 * np.arctan2(s, c)
    t = np.stack([np.cos(th), np.sin(th)], 1)
    nrm = np.stack([-t[:, 1], t[:, 0]], 1)
    mid = 0.5 * (seg[:, :2] + seg[:, 2:])
    wsum = np.maximum(np.bincount(inv, length, len(uniq)), 1e-12)
    rho = np.bincount(inv, length * (mid * nrm[inv]).sum(1), len(uniq)) / wsum
    a1, a2 = (seg[:, :2] * t[inv]).sum(1), (seg[:, 2:] * t[inv]).sum(1)
    lo = np.full(len(uniq), np.inf)
    hi = np.full(len(uniq), -np.inf)
    np.minimum.at(lo, inv, np.minimum(a1, a2))
    np.maximum.at(hi, inv, np.maximum(a1, a2))
    out[:, :2] = lo[:, None] * t + rho[:, None] * nrm
    out[:, 2:] = hi[:, None] * t + rho[:, None] * nrm
    single = np.bincount(inv, minlength=len(uniq)) == 1
    out[single] = seg[uniq[single]]  # a group's label is its first member
    return out, ~single


def _sorted(seg: np.ndarray, *carry: np.ndarray) -> np.ndarray | tuple[np.ndarray, ...]:
    """Canonical endpoint order and row order, so the result is independent of input order
    (``carry``: per-row arrays put in the same row order)."""
    seg = canonicalize(seg)
    order = np.lexsort((seg[:, 3], seg[:, 2], seg[:, 1], seg[:, 0]))
    return (seg[order], *(c[order] for c in carry)) if carry else seg[order]


def merge_segments(segments: Any, config: MergeConfig | None = None) -> np.ndarray:
    """Merge collinear pieces into lines; drop lines shorter than ``d_length_px``.

    Args:
        segments: ``(N, 4)`` segments ``(x1, y1, x2, y2)``, pixels (rows with NaN are ignored).
        config: :class:`MergeConfig`.

    Returns:
        ``(M, 4)`` float32 lines, M <= N, endpoints in canonical order (direction angle in
        [0, 180)), rows sorted by descending length. Empty input gives ``(0, 4)``.

    Example:
        >>> merge_segments([[0, 0, 10, 0], [14, 0.3, 40, 0.3], [40, 20, 42, 20]]).round(1)
        array([[ 0. ,  0.2, 40. ,  0.2]], dtype=float32)
    """
    cfg = config or MergeConfig()
    seg = _sorted(as_segments(segments, "segments").astype(np.float32).astype(np.float64))
    seg = seg[segment_lengths(seg) > 1e-6]
    fresh = None  # after a round, only pairs with a newly merged line can newly qualify
    for _ in range(cfg.max_rounds):
        if len(seg) < 2:
            break
        i, j = _related_pairs(seg, cfg, fresh)
        if len(i) == 0:
            break
        # float32-representable values throughout, so the final "no pair merges" check holds
        # exactly for the float32 output (idempotence); a lone piece is copied unchanged,
        # so a pair of two of them that failed this round fails the next one too
        merged, fresh = _fit_groups(seg, _components(len(seg), i, j))
        seg, fresh = _sorted(merged.astype(np.float32).astype(np.float64), fresh)
    seg = seg[segment_lengths(seg) >= cfg.d_length_px]
    order = np.argsort(-segment_lengths(seg), kind="stable")
    return seg[order].astype(np.float32)


def merge_segments_greedy(segments: Any, config: MergeConfig | None = None) -> np.ndarray:
    """The paper read literally: one greedy pass, longest first.

    Each segment (longest first) joins the first already-formed line with the same
    orientation, offset and a gap below ``d_gap_px``, which is then extended to cover it;
    otherwise it starts a new line. Lines shorter than ``d_length_px`` are dropped. The
    result depends on the input order when lengths tie and is not idempotent.

    Returns:
        ``(M, 4)`` float32 lines.
    """
    cfg = config or MergeConfig()
    seg = canonicalize(as_segments(segments, "segments"))
    seg = seg[np.argsort(-segment_lengths(seg), kind="stable")]
    lines: list[np.ndarray] = []
    for s in seg:
        hit = np.zeros(0, bool)
        if lines:
            hit = _pair_relation(np.vstack([np.asarray(lines), s[None]]), cfg)[-1, :-1]
        if hit.any():
            k = int(np.argmax(hit))  # the first line formed that accepts it
            line = lines[k]
            t = (line[2:] - line[:2]) / max(np.hypot(*(line[2:] - line[:2])), 1e-12)
            proj = [float(np.dot(p - line[:2], t)) for p in (line[:2], line[2:], s[:2], s[2:])]
            lines[k] = np.concatenate([line[:2] + min(proj) * t, line[:2] + max(proj) * t])
        else:
            lines.append(s.copy())
    out = np.array(lines, np.float64).reshape(-1, 4)
    out = out[segment_lengths(out) >= cfg.d_length_px]
    return canonicalize(out).astype(np.float32)
