"""How well a candidate strip explains a *tight* box around the ledge.

A detector's (or an annotator's) box is tight around the visible ledge top: the bounding box
of the ledge strip inside the frame. So for the true pair of edges, the bounding box of
``strip ∩ box`` is the box itself, while a parallel strip beside the ledge (a roof band, a
pipe, the gap between the ledge and a pipe) covers only part of it, and a strip at another
angle (a crossing structure) misses corners. Growing the box by a margin ``delta`` to ``B'``
also tests the other direction: where the strip does not leave ``B'`` through a side, the
strip's extent on that side must equal the box's (a strip wider than the ledge -- top plus
its wall -- sticks out of a box that is thin across the ledge). Where the strip crosses a
side of ``B'`` that side carries no information (the strip runs on past the box).

All of this is done in the box's own pixel frame (raw, distorted pixels), with the strip
defined in the working frame of the lines (e.g. the undistorted crop): a
:class:`BoxFrame` carries the samples of the grown box's outline in both frames and the
map from the working frame to the box frame.

Per candidate, the deviation is the sum over the four sides of ``|bbox_k - box_k|`` for the
sides the strip does not cross, and the factor is ``exp(-0.5 (dev / sigma)^2)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["BoxFrame", "make_box_frame", "box_fit_deviation"]


@dataclass(frozen=True)
class BoxFrame:
    """A tight box and the samples needed to test strips against it.

    Attributes:
        box: ``(x1, y1, x2, y2)`` in the box frame (raw frame pixels).
        grown: ``(x1, y1, x2, y2)`` the grown box ``B'`` (clipped to the frame).
        ring_box: ``(M, 2)`` samples of the outline of ``B'``, box frame.
        ring_work: ``(M, 2)`` the same points in the working frame of the lines.
        ring_side: ``(M,)`` side of each sample: 0 left, 1 top, 2 right, 3 bottom.
        at_frame: per side, whether the grown box was clipped there by the frame (a strip
            may leave the box through such a side).
        to_box: maps working-frame points ``(N, 2)`` to the box frame.
    """

    box: tuple[float, float, float, float]
    grown: tuple[float, float, float, float]
    ring_box: np.ndarray
    ring_work: np.ndarray
    ring_side: np.ndarray
    at_frame: tuple[bool, bool, bool, bool]
    to_box: Callable[[np.ndarray], np.ndarray]


def make_box_frame(box: tuple[float, ...], to_box: Callable[[np.ndarray], np.ndarray],
                   to_work: Callable[[np.ndarray], np.ndarray], delta_px: float = 4.0,
                   n_side: int = 24, clip: tuple[float, float, float, float] | None = None
                   ) -> BoxFrame:
    """Sample the outline of ``box`` grown by ``delta_px`` and map it to the working frame.

    Args:
        box: ``(x1, y1, x2, y2)`` box-frame pixels.
        to_box / to_work: point maps ``(N, 2) -> (N, 2)`` working -> box frame and back.
        delta_px: margin of the grown box.
        n_side: samples per side.
        clip: ``(x1, y1, x2, y2)`` the frame (e.g. ``(-0.5, -0.5, W - 0.5, H - 0.5)``): the
            grown box is clipped to it, since a box is clipped to the frame and the ledge's
            edges meet the frame border exactly at the box (a strongly informative place).

    Returns:
        :class:`BoxFrame`.
    """
    x1, y1, x2, y2 = (float(v) for v in box)
    a, b, c, d = x1 - delta_px, y1 - delta_px, x2 + delta_px, y2 + delta_px
    if clip is not None:
        a, b = max(a, float(clip[0])), max(b, float(clip[1]))
        c, d = min(c, float(clip[2])), min(d, float(clip[3]))
    t = np.linspace(0.0, 1.0, n_side)
    sides = [np.stack([np.full(n_side, a), b + (d - b) * t], 1),
             np.stack([a + (c - a) * t, np.full(n_side, b)], 1),
             np.stack([np.full(n_side, c), b + (d - b) * t], 1),
             np.stack([a + (c - a) * t, np.full(n_side, d)], 1)]
    at_frame = (False, False, False, False)
    if clip is not None:
        at_frame = (a <= float(clip[0]) + 1e-6, b <= float(clip[1]) + 1e-6,
                    c >= float(clip[2]) - 1e-6, d >= float(clip[3]) - 1e-6)
    ring = np.concatenate(sides)
    side = np.repeat(np.arange(4), n_side)
    return BoxFrame((x1, y1, x2, y2), (a, b, c, d), ring, np.asarray(to_work(ring)), side,
                    at_frame, to_box)


def box_fit_deviation(bf: BoxFrame, t: np.ndarray, rho_a: np.ndarray, slope_a: np.ndarray,
                      rho_b: np.ndarray, slope_b: np.ndarray, s_mid: np.ndarray) -> np.ndarray:
    """Deviation (box-frame px) of each candidate strip from the tight box.

    ``strip ∩ B'`` is a convex region whose bounding box is spanned by the outline samples
    of ``B'`` inside the strip and the points where the outline crosses the two edge lines
    (interpolated linearly between outline samples, in both frames), so no line sampling is
    needed and nothing is missed between samples.

    Args:
        bf: the box.
        t: ``(C, 2)`` unit directions of the candidates (working frame).
        rho_a, rho_b: ``(C,)`` offsets of the two edges along ``n = (-t_y, t_x)`` at ``s_mid``.
        slope_a, slope_b: ``(C,)`` ``d rho / d s`` of the two edges.
        s_mid: ``(C,)`` the position along ``t`` where the offsets are given.

    Returns:
        ``(C,)`` deviation; ``inf`` for a strip that does not meet the grown box at all.
    """
    nrm = np.stack([-t[:, 1], t[:, 0]], 1)
    rw, rb = bf.ring_work, bf.ring_box
    s_r = t @ rw.T                                                     # (C, M)
    q_r = nrm @ rw.T
    fa = q_r - (rho_a[:, None] + slope_a[:, None] * (s_r - s_mid[:, None]))
    fb = q_r - (rho_b[:, None] + slope_b[:, None] * (s_r - s_mid[:, None]))
    inside = (fa * fb) <= 0                                            # between the lines
    nxt = np.roll(np.arange(len(rb)), -1)
    xs, ys = [np.broadcast_to(rb[:, 0], inside.shape)], [np.broadcast_to(rb[:, 1], inside.shape)]
    hit = [inside]
    for f in (fa, fb):
        f1 = f[:, nxt]
        cross = (f * f1) < 0
        lam = np.where(cross, f / np.where(cross, f - f1, 1.0), 0.0)
        xs.append(rb[None, :, 0] + lam * (rb[nxt, 0] - rb[:, 0])[None])
        ys.append(rb[None, :, 1] + lam * (rb[nxt, 1] - rb[:, 1])[None])
        hit.append(cross)
    x, y, hits = np.concatenate(xs, 1), np.concatenate(ys, 1), np.concatenate(hit, 1)
    side = np.tile(bf.ring_side, len(hit))
    any_pt = hits.any(1)
    # min / max over the points that exist (+-inf elsewhere; cheaper than nanmin)
    bx1, bx2 = np.where(hits, x, np.inf).min(1), np.where(hits, x, -np.inf).max(1)
    by1, by2 = np.where(hits, y, np.inf).min(1), np.where(hits, y, -np.inf).max(1)
    crossed = np.stack([(hits & (side[None] == k)).any(1) for k in range(4)], 1)
    x1, y1, x2, y2 = bf.box
    dev = np.stack([np.abs(bx1 - x1), np.abs(by1 - y1), np.abs(bx2 - x2), np.abs(by2 - y2)], 1)
    dev = np.where(crossed & np.array(bf.at_frame)[None], 0.0, dev).sum(1)
    return np.where(any_pt, dev, np.inf)
