"""Ledge search: the best pair of near-parallel lines (the paper's Algorithm 1, plus an image
score that rejects parallel pipes, seams, roof edges and shadows).

Algorithm 1 as printed is garbled (its line 5 repeats the angle test and the branches are
swapped). Reconstructed, it reads: for every two lines, compute their angle difference
``delta`` in [0, 90] deg; if ``delta < delta_max`` compute their distance ``d`` in the image;
if ``d`` lies inside the expected width range the pair is a candidate, otherwise not;
choose the longest candidate; its orientation is the ledge orientation. We add the test the
paper leaves implicit -- the two lines must overlap along their common axis (two collinear
pieces of a far edge are not a ledge) -- and define "distance" as the perpendicular offset
of the midpoints along the pair's common normal.

The paper admits this "is not able to reject strong outliers" with "similar shapes".
Pipes, seams and roof or shadow edges run parallel to a ledge at similar separations, so
the candidates here are ranked by what the image says between and beside the two lines.
The score is a product of factors in [0, 1]:

``contrast``
    Profiles across the pair are sampled at ``n_along`` stations along the overlap:
    inside the strip, and in a band beyond each edge. Each side keeps one sign of
    ``inside - side`` along the whole ledge, and at every station the strip must differ
    from *both* sides by more than ``station_min_contrast``; two seams on a plain roof (the
    "strip" equals its sides) or a single step with a shadow beside it fail this. The
    factor is ``support * c / (c + contrast_scale)`` with ``support`` the fraction of
    stations that pass and ``c`` the median of ``min(|contrast_a|, |contrast_b|)``, times
    ``step_factor`` when the two contrasts have opposite signs. Edge polarity is measured
    (``polarity``: +1/-1 when the strip is warmer/cooler than both sides, i.e. opposite
    edge polarity; 0 for a step). It is not required by default (``step_factor = 1``):
    on the rendered scenes 57 % of true ledges lie *between* roof and ground temperature
    (a sunlit roof, a cooler coping, cold ground), i.e. both edges have the same polarity,
    and preferring opposite polarity lowered the success rate.
``homogeneity``
    ``c / (c + k * spread)`` where ``spread`` is the mean standard deviation of the samples
    across the strip at each station plus half the standard deviation of the station means
    along it: a ledge top is one surface; the span from a ledge edge over the roof to a
    pipe, or the gap between two pipes, is not.
``sides``
    ``0.5 + 0.5 * tanh(|side_a - side_b| / c)``: a ledge separates the roof from the far
    ground, so its sides usually differ; a pipe lies on one roof (weak factor, >= 0.5).
``centrality``
    With a ``box`` (the detector's, same pixel frame): the centre line of a ledge passes
    through the centre of its box, so ``exp(-0.5 (d / s)^2)`` with ``d`` the distance from
    the box centre to the pair's centre line and ``s = centrality_frac`` x the box's
    half-extent across the pair (plus half the width).
``coverage``
    ``sqrt(min(1, overlap / diagonal))``: a ledge crosses its box (the diagonal rather than
    the box's chord in the pair's direction, which rewards short pairs across thin boxes).
``fit``
    With a ``box_frame`` (the box taken as *tight* around the ledge top, in raw frame
    pixels; see :mod:`ledgepose.geometry.boxfit`): ``f + (1 - f) exp(-0.5 (dev / s)^2)``
    (``f = fit_floor``) with ``dev``
    the deviation of ``bbox(strip ∩ grown box ∩ frame)`` from the box on the sides the
    strip does not leave through the frame, ``s = fit_sigma_px + fit_sigma_frac`` x the box
    diagonal. The strip beside the ledge, a narrower strip inside it, a crossing structure
    or (for a box thin across the ledge, or a ledge cut by the frame) the top plus its wall
    do not explain the box. Measured with :func:`ledgepose.geometry.estimate` on rendered
    scenes with their true boxes (``ledgepose bench geometry`` seed 0), all box-fit steps
    together (this factor, the gated and weak wall splits, ``box_guided``) against
    ``GeometryConfig(box_fit=False)`` (the previous behaviour): scenes 0..149 66 -> 76 %,
    150..299 59 -> 75 %, 300..449 63 -> 78 %. It relies on a tight box: a detector's looser
    box gains less; turn it off (``GeometryConfig.box_fit``) or widen ``fit_sigma_*``.
``width``
    A weak log-normal prior around the centre of the width range.
``prior``
    With ``prior_deg`` (e.g. a detector's angle head): ``exp(-0.5 (dtheta / prior_sigma)^2)``.
    Without it (but with a box), the direction of the candidate with the longest overlap
    -- what the literal Algorithm 1 would pick -- is used the same way
    when ``dominant_sigma_deg > 0`` (off by default: it removed some crossing-structure
    picks -- corners, perpendicular pipes -- but added others; measured on rendered scenes).

Walls. A parapet's inner wall, or the facade, is seen in a nadir view only on the side of
the ledge that faces the image centre, as a strip beside the top, often at the top's own
temperature (a sunlit wall and its coping): the pair "far edge + wall foot" then looks like
one homogeneous, wider strip with the faint top/wall corner inside it. So when the chosen
pair holds an interior line parallel to it, the camera is not straight above the strip,
and the line lies on the nadir side at a separation inside the width range, the
nadir-side edge is replaced by that line (``nadir_px``: where the plane normal through the
camera meets the image; the principal point for a nadir camera). With a ``box_frame`` a
split that explains the tight box worse (fit below ``wall_fit_keep`` x the pair's) is not
made, and when the pair explains the box poorly (fit <= ``wall_fit_weak_max``) the weak
profile edges (above ``wall_weak_snr`` noise sigmas) on the nadir side are tried as the
corner and the one that explains the box best is taken if it raises the fit by
``wall_fit_gain`` times to at least 0.5 (the corner must still be an edge in the image).

Missing edges. When LSD missed an edge (a faint top/wall corner, a ledge edge broken by
shadows), no candidate explains the tight box; with ``box_guided`` the chosen pair then has
one of its edges moved to a weak edge of the along-averaged profile (from either kept edge,
over the whole width range) if that raises the box fit by ``wall_fit_gain`` times to at
least 0.5. The box only chooses among edges the image shows. Measured alone: 76 -> 76 %
(bench scenes 0..149), 72.7 -> 74 % (150..299), width error p95 0.83 -> 0.62 (0..149).

Without an image only the geometric factors are used, and with neither box nor image the
score is the literal "longest pair" (sum of the overlap-clipped lengths).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ledgepose.geometry.boxfit import BoxFrame, box_fit_deviation
from ledgepose.geometry.lines import (
    angle_diff_deg,
    as_segments,
    close_angle_pairs,
    segment_angles_deg,
)
from ledgepose.geometry.ranker import default_ranker, pair_features, pair_patches

from ledgepose.checks import as_numpy_frame, describe

__all__ = ["SearchConfig", "LedgePair", "find_ledge", "find_ledges", "find_ledge_longest",
           "pixel_width_range", "pair_geometry"]


@dataclass(frozen=True)
class SearchConfig:
    """Settings of :func:`find_ledge`.

    Attributes:
        delta_max_deg: largest angle difference of the two edges (paper: delta_max).
        min_overlap_frac: overlap along the axis / the shorter line, at least.
        width_range_px: separation range when no range is passed in (no camera/altitude).
        ledge_width_range_m: metric width range, turned into pixels with a camera + altitude.
        max_candidates: candidates scored on the image (best geometric pre-score first).
        n_along: profile stations along the overlap.
        n_across: samples across the strip at each station.
        edge_margin_px: samples keep this far from each edge (blur).
        side_band_px: (min, max) depth of the bands beyond each edge; ``0.6 * width`` inside it.
        contrast_scale: contrast (normalised image units) at which the contrast factor is 1/2.
        step_factor: contrast factor multiplier when the strip's value lies between those of
            its sides (a step, same edge polarity) instead of above or below both.
        station_min_contrast: a station passes when ``min(contrast_a, contrast_b)`` exceeds it.
        homogeneity_k: weight of the in-strip spread against the contrast.
        centrality_frac: width of the centrality factor as a fraction of the box half-extent.
        width_sigma_log: sigma of the log-width prior (natural log units).
        prior_sigma_deg: sigma of the angle prior.
        dominant_sigma_deg: without ``prior_deg`` (and with a box), the direction of the
            pair with the longest overlap is a prior of this sigma (0: off).
        use_image: score with the image when one is given.
        wall_split: split off a wall strip on the nadir side (needs ``nadir_px``).
        wall_min_frac: the splitting line keeps this fraction of the width from both edges.
        wall_min_overlap: ... and overlaps at least this fraction of the pair's overlap.
        profile_stations: stations of the along-averaged profile that looks for a corner LSD
            missed (when no interior line is found).
        profile_snr, profile_rel: a profile edge counts above this many noise sigmas and
            this fraction of the nadir-side edge's gradient.
        fit_sigma_px, fit_sigma_frac: sigma of the tight-box factor: pixels plus a fraction
            of the box diagonal.
        fit_floor: the factor's floor (a box that no candidate explains, e.g. a loose one,
            leaves the ranking to the other factors instead of rejecting every pair).
        wall_fit_keep: a wall split is kept only if its box fit is at least this fraction
            of the pair's.
        wall_fit_weak_max, wall_weak_snr, wall_fit_gain: the box-guided split on weak
            profile edges (see the module doc on walls).
        box_guided: when the chosen pair still explains the tight box poorly, move one of
            its edges to the weak profile edge (either side, whole width range) that
            explains it best (see the module doc).
        use_ranker: rank the image-scored candidates with the shipped learned ranker
            (:mod:`ledgepose.geometry.ranker`) when it is shipped: the pair with the highest
            ranking logit wins (it keeps its hand-made score; the ranker's confidence is
            in its terms). Off: the product of the factors ranks.
        keep_patches: also put the candidates' strip patches
            (:func:`ledgepose.geometry.ranker.pair_patches`) in ``LedgePair.candidates``
            (``"patches"``), e.g. to train a patch ranker on them.
        alternative_max_gap: :func:`find_ledges` returns a further pair only when the
            learned ranker's logit for it is within this of the best pair's (without the
            ranker every further pair counts). Where the ranker is sure of its first pair
            the second is rarely right, and measuring it costs a refinement and a
            back-projection. Chosen on 300 + 300 tuning frames (seed 800000; with the
            pipeline's two pairs, ``docs/experiments/s19/gate.py``): right poses at the
            verifier's threshold 135 with one pair, 142 with a gap of 1.0 (the second pair
            measured on 54 % of the frames with a pose), 144 with 2.0 (79 %) or none (100
            %), 10 false poses of 300 each; held out (seed 950000) 129, 147, 149, 148.
    """

    delta_max_deg: float = 4.0
    min_overlap_frac: float = 0.5
    width_range_px: tuple[float, float] = (3.0, 120.0)
    ledge_width_range_m: tuple[float, float] = (0.08, 0.6)
    max_candidates: int = 48
    n_along: int = 12
    n_across: int = 5
    edge_margin_px: float = 1.5
    side_band_px: tuple[float, float] = (2.0, 8.0)
    contrast_scale: float = 0.05
    step_factor: float = 1.0
    station_min_contrast: float = 0.02
    homogeneity_k: float = 2.0
    centrality_frac: float = 0.1
    width_sigma_log: float = 1.0
    prior_sigma_deg: float = 10.0
    dominant_sigma_deg: float = 0.0
    use_image: bool = True
    wall_split: bool = True
    wall_min_frac: float = 0.15
    wall_min_overlap: float = 0.3
    profile_stations: int = 48
    profile_snr: float = 25.0
    profile_rel: float = 0.03
    fit_sigma_px: float = 1.0
    fit_sigma_frac: float = 0.005
    fit_floor: float = 1e-4
    wall_fit_keep: float = 0.8
    wall_fit_weak_max: float = 0.6
    wall_weak_snr: float = 4.0
    wall_fit_gain: float = 2.0
    box_guided: bool = True
    use_ranker: bool = True
    keep_patches: bool = False
    alternative_max_gap: float = 1.0


@dataclass(frozen=True)
class LedgePair:
    """The chosen pair of edges.

    Attributes:
        edges: ``(2, 4)`` float64, the two lines clipped to their common overlap, same
            direction (angle in [0, 180)), ordered along the pair normal ``n = (-t_y, t_x)``.
        index: indices of the two lines in the input array.
        score: combined score in [0, 1] (or the summed length for the literal search).
        width_px: perpendicular separation at the middle of the overlap, pixels.
        orientation_deg: mean direction, ``atan2(dv, du) mod 180``.
        polarity: +1 strip brighter than both sides, -1 darker, 0 not measured.
        terms: the score factors of the chosen pair.
        n_candidates: pairs that passed Algorithm 1.
        candidates: the image-scored candidates (empty without an image): ``features``
            ``(C, F)`` (:func:`ledgepose.geometry.ranker.pair_features`), ``orientation_deg``,
            ``width_px``, ``score`` (``(C,)`` each: the ranker's logits, ``-inf`` where
            the hand-made score is 0, or the hand-made scores without a ranker), ``chosen``
            (index of the pair before a wall split or edge move).
    """

    edges: np.ndarray
    index: tuple[int, int]
    score: float
    width_px: float
    orientation_deg: float
    polarity: int = 0
    terms: dict[str, float] = field(default_factory=dict)
    n_candidates: int = 0
    candidates: dict[str, Any] = field(default_factory=dict)


def pixel_width_range(camera: Any, altitude_m: float,
                      width_range_m: tuple[float, float] = (0.08, 0.6),
                      slack: float = 0.2) -> tuple[float, float]:
    """Expected ledge width in pixels for a nadir camera at ``altitude_m``.

    ``w_px = f * w_m / altitude``, with ``f`` the smaller / larger focal length for the lower
    / upper bound and ``slack`` (fraction) for tilt, distortion and the altitude reading.
    """
    f_lo, f_hi = min(camera.fx, camera.fy), max(camera.fx, camera.fy)
    lo = f_lo * width_range_m[0] / altitude_m * (1.0 - slack)
    hi = f_hi * width_range_m[1] / altitude_m * (1.0 + slack)
    return float(lo), float(hi)


@dataclass(frozen=True)
class _Pairs:
    """Geometry of candidate pairs (all arrays ``(C,)`` unless noted)."""

    i: np.ndarray
    j: np.ndarray
    t: np.ndarray        # (C, 2) common unit direction
    rho_i: np.ndarray    # offset of line i along n at the overlap middle
    rho_j: np.ndarray
    slope_i: np.ndarray  # d rho / d s of line i
    slope_j: np.ndarray
    s0: np.ndarray       # overlap interval along t
    s1: np.ndarray
    width: np.ndarray
    overlap: np.ndarray


def _reachable_pairs(lines: np.ndarray, length: np.ndarray, delta_max_deg: float,
                     max_width_px: float) -> tuple[np.ndarray, np.ndarray]:
    """The angle pairs (difference ``< delta_max_deg``) whose midpoints are close enough
    for the two lines to overlap along the axis at most ``max_width_px`` apart: a necessary
    condition, cheap on the many pairs of a textured crop (along the axis the midpoints
    lie within half the summed lengths; across it the offset at the overlap plus what the
    tilt of up to ``delta_max_deg`` adds over that distance; the common axis is tilted from
    either line by at most the angle difference)."""
    a = np.radians(min(delta_max_deg, 60.0))
    grow, c = 1.0 + np.tan(a), 1.0 - np.sin(a)
    mx, my = 0.5 * (lines[:, 0] + lines[:, 2]), 0.5 * (lines[:, 1] + lines[:, 3])

    def near(i: np.ndarray, j: np.ndarray) -> np.ndarray:
        reach = (0.5 * (length[i] + length[j]) * grow + max_width_px + 1.0) / c + 1e-6
        dx, dy = mx[i] - mx[j], my[i] - my[j]
        return dx * dx + dy * dy <= reach * reach

    return close_angle_pairs(segment_angles_deg(lines), delta_max_deg, strict=True, where=near)


def pair_geometry(lines: np.ndarray, delta_max_deg: float,
                  width_range_px: tuple[float, float], min_overlap_frac: float) -> _Pairs:
    """All pairs passing Algorithm 1 (angle, separation, overlap), vectorised."""
    d = lines[:, 2:] - lines[:, :2]
    length = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    i, j = _reachable_pairs(lines, length, delta_max_deg, float(width_range_px[1]))
    u = d / length[:, None]
    sgn = np.where((u[i] * u[j]).sum(1) < 0, -1.0, 1.0)
    t = u[i] + sgn[:, None] * u[j]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    # canonical direction (angle in [0, 180)) so a pair's frame does not depend on its order
    t *= np.where((t[:, 1] < 0) | ((t[:, 1] == 0) & (t[:, 0] < 0)), -1.0, 1.0)[:, None]
    nrm = np.stack([-t[:, 1], t[:, 0]], 1)

    def interval(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = (lines[k, :2] * t).sum(1), (lines[k, 2:] * t).sum(1)
        return np.minimum(a, b), np.maximum(a, b)

    lo_i, hi_i = interval(i)
    lo_j, hi_j = interval(j)
    s0, s1 = np.maximum(lo_i, lo_j), np.minimum(hi_i, hi_j)
    overlap = s1 - s0
    sm = 0.5 * (s0 + s1)

    def offset(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        slope = (u[k] * nrm).sum(1) / np.where(np.abs((u[k] * t).sum(1)) < 1e-9, 1e-9,
                                               (u[k] * t).sum(1))
        mid = 0.5 * (lines[k, :2] + lines[k, 2:])
        rho_mid, s_mid = (mid * nrm).sum(1), (mid * t).sum(1)
        return rho_mid + slope * (sm - s_mid), slope

    rho_i, slope_i = offset(i)
    rho_j, slope_j = offset(j)
    width = np.abs(rho_j - rho_i)
    short = np.minimum(length[i], length[j])
    ok = (width >= width_range_px[0]) & (width <= width_range_px[1])
    ok &= overlap >= min_overlap_frac * short
    sel = np.nonzero(ok)[0]
    return _Pairs(i[sel], j[sel], t[sel], rho_i[sel], rho_j[sel], slope_i[sel], slope_j[sel],
                  s0[sel], s1[sel], width[sel], overlap[sel])


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear samples of ``img`` at float coords; second output marks samples inside."""
    h, w = img.shape
    inside = (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
    xc, yc = np.clip(x, 0, w - 1.001), np.clip(y, 0, h - 1.001)
    x0, y0 = xc.astype(np.intp), yc.astype(np.intp)
    fx, fy = xc - x0, yc - y0
    flat = img.ravel()
    k = y0 * w + x0
    v = (flat[k] * (1 - fx) * (1 - fy) + flat[k + 1] * fx * (1 - fy)
         + flat[k + w] * (1 - fx) * fy + flat[k + w + 1] * fx * fy)
    return v, inside


def _masked_median(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Lower median over the last axis of the entries where ``m``; NaN where none."""
    srt = np.sort(np.where(m, v, np.inf), axis=-1)
    cnt = m.sum(-1)
    med = np.take_along_axis(srt, np.maximum((cnt - 1) // 2, 0)[..., None], -1)[..., 0]
    return np.where(cnt > 0, med, np.nan)


def _image_terms(img: np.ndarray, p: _Pairs, cfg: SearchConfig) -> dict[str, np.ndarray]:
    """Profile statistics of every candidate: contrast/support, homogeneity, sides."""
    k = cfg.n_along
    frac = (np.arange(k) + 0.5) / k
    s = p.s0[:, None] + (p.s1 - p.s0)[:, None] * (0.05 + 0.9 * frac)[None]          # (C, K)
    sm = 0.5 * (p.s0 + p.s1)[:, None]
    ri = p.rho_i[:, None] + p.slope_i[:, None] * (s - sm)
    rj = p.rho_j[:, None] + p.slope_j[:, None] * (s - sm)
    ra, rb = np.minimum(ri, rj), np.maximum(ri, rj)
    w = rb - ra
    e = np.minimum(cfg.edge_margin_px, 0.25 * w)
    band = np.clip(0.6 * w, *cfg.side_band_px)
    q = np.array([0.0, 0.5, 1.0])
    qi = np.linspace(0.0, 1.0, cfg.n_across)
    inner = ra[..., None] + e[..., None] + (w - 2 * e)[..., None] * (0.1 + 0.8 * qi)
    side_a = ra[..., None] - cfg.edge_margin_px - band[..., None] * (0.25 + 0.75 * q)
    side_b = rb[..., None] + cfg.edge_margin_px + band[..., None] * (0.25 + 0.75 * q)
    rho = np.concatenate([inner, side_a, side_b], axis=-1)                          # (C, K, S)
    t, nrm = p.t, np.stack([-p.t[:, 1], p.t[:, 0]], 1)
    x = s[..., None] * t[:, 0, None, None] + rho * nrm[:, 0, None, None]
    y = s[..., None] * t[:, 1, None, None] + rho * nrm[:, 1, None, None]
    v, m = _bilinear(img, x, y)
    ni = cfg.n_across
    vin, va, vb = v[..., :ni], v[..., ni:ni + 3], v[..., ni + 3:]
    station = m.all(axis=-1)                                                        # (C, K)
    ca = vin.mean(-1) - va.mean(-1)
    cb = vin.mean(-1) - vb.mean(-1)
    # each side keeps one sign along the ledge; both signs equal = a bump (opposite edge
    # polarity), unequal = a step (the strip's value lies between its sides)
    sa = np.sign(np.nan_to_num(_masked_median(ca, station), nan=1.0))
    sb = np.sign(np.nan_to_num(_masked_median(cb, station), nan=1.0))
    sa, sb = np.where(sa == 0, 1.0, sa), np.where(sb == 0, 1.0, sb)
    cmin = np.minimum(sa[:, None] * ca, sb[:, None] * cb)
    n_ok = np.maximum(station.sum(1), 1)
    support = ((cmin > cfg.station_min_contrast) & station).sum(1) / n_ok
    c = np.nan_to_num(_masked_median(cmin, station), nan=0.0).clip(min=0.0)
    bump = sa == sb
    pol = np.where(bump, sa, 0.0)
    # spread across the strip at each station (a ledge top is one surface), then along it
    spread_st = np.where(station, vin.std(-1), 0.0).sum(1) / n_ok
    mean_in = np.where(station, vin.mean(-1), 0.0)
    mu = mean_in.sum(1) / n_ok
    spread_al = np.sqrt(np.where(station, (mean_in - mu[:, None]) ** 2, 0.0).sum(1) / n_ok)
    spread = spread_st + 0.5 * spread_al
    side_diff = np.abs(np.nan_to_num(_masked_median(va.mean(-1) - vb.mean(-1), station)))
    contrast = support * c / (c + cfg.contrast_scale) * np.where(bump, 1.0, cfg.step_factor)
    homog = c / (c + cfg.homogeneity_k * spread + 1e-9)
    sides = 0.5 + 0.5 * np.tanh(side_diff / (c + 1e-3))
    return {"contrast": contrast, "homogeneity": homog, "sides": sides, "polarity": pol,
            "support": support, "c": c}


def _box_terms(box: tuple[float, ...], p: _Pairs) -> dict[str, np.ndarray]:
    """Centrality and coverage of each pair relative to the box (same pixel frame)."""
    cx, cy = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
    bw, bh = box[2] - box[0], box[3] - box[1]
    nrm = np.stack([-p.t[:, 1], p.t[:, 0]], 1)
    rho_c = 0.5 * (p.rho_i + p.rho_j)
    d = np.abs(cx * nrm[:, 0] + cy * nrm[:, 1] - rho_c)
    half_ext = 0.5 * (np.abs(nrm[:, 0]) * bw + np.abs(nrm[:, 1]) * bh)
    # the box diagonal, not the chord in the pair's direction: a short pair across a thin box
    # has a short chord and would look like it spans the box
    coverage = np.sqrt(np.clip(p.overlap / max(np.hypot(bw, bh), 1e-9), 0, 1))
    return {"d_center": d, "half_ext": half_ext, "coverage": coverage}


def _clip_edges(lines: np.ndarray, p: _Pairs, k: int) -> np.ndarray:
    """The two lines of pair ``k`` as segments over the common overlap, ordered along n."""
    t = p.t[k]
    nrm = np.array([-t[1], t[0]])
    sm = 0.5 * (p.s0[k] + p.s1[k])
    out = []
    for rho, slope in sorted([(p.rho_i[k], p.slope_i[k]), (p.rho_j[k], p.slope_j[k])]):
        a = p.s0[k] * t + (rho + slope * (p.s0[k] - sm)) * nrm
        b = p.s1[k] * t + (rho + slope * (p.s1[k] - sm)) * nrm
        out.append(np.concatenate([a, b]))
    return np.array(out)


def _check_range(width_range_px: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in width_range_px)
    except (TypeError, ValueError):
        raise TypeError(f"width_range_px must be two numbers (lo, hi), got "
                        f"{describe(width_range_px)}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise ValueError(f"width_range_px must satisfy 0 <= lo < hi, got ({lo}, {hi})")
    return lo, hi


def _wall_split(lines: np.ndarray, p: _Pairs, k: int, nadir: np.ndarray, cfg: SearchConfig,
                rng: tuple[float, float]) -> tuple[int, float] | None:
    """An interior line that splits pair ``k`` into ledge top + the wall below its
    nadir-side edge: returns (line index, its offset) or None."""
    t = p.t[k]
    nrm = np.array([-t[1], t[0]])
    ra, rb = sorted((p.rho_i[k], p.rho_j[k]))
    rho_n = float(nadir @ nrm)
    if ra <= rho_n <= rb:
        return None  # straight above the ledge: no wall in view
    ang = segment_angles_deg(lines)
    pa = float(np.degrees(np.arctan2(t[1], t[0])) % 180.0)
    mid = 0.5 * (lines[:, :2] + lines[:, 2:])
    rho = mid @ nrm
    a1, a2 = lines[:, :2] @ t, lines[:, 2:] @ t
    ov = np.minimum(np.maximum(a1, a2), p.s1[k]) - np.maximum(np.minimum(a1, a2), p.s0[k])
    w = rb - ra
    gap = max(2.0, cfg.wall_min_frac * w)
    ok = (angle_diff_deg(ang, pa) < cfg.delta_max_deg) & (ov >= cfg.wall_min_overlap * p.overlap[k])
    ok &= (rho > ra + gap) & (rho < rb - gap)
    far = ra if rho_n > rb else rb  # the edge away from the nadir stays
    ok &= (np.abs(rho - far) >= rng[0]) & (np.abs(rho - far) <= rng[1])
    idx = np.nonzero(ok)[0]
    if len(idx) == 0:
        return None
    best = int(idx[np.argmax(ov[idx])])
    return best, float(rho[best])


def find_ledge(lines: Any, config: SearchConfig | None = None,
               width_range_px: tuple[float, float] | None = None, prior_deg: float | None = None,
               *, image: Any = None, box: Any = None, nadir_px: Any = None,
               box_frame: BoxFrame | None = None, ranker: Any = None) -> LedgePair | None:
    """Find the ledge as the best-scoring pair of near-parallel lines.

    The arguments are :func:`find_ledges`'; this is its first pair, or ``None`` when it
    finds none.
    """
    found = find_ledges(lines, config, width_range_px, prior_deg, image=image, box=box,
                        nadir_px=nadir_px, box_frame=box_frame, ranker=ranker, k=1)
    return found[0] if found else None


def find_ledges(lines: Any, config: SearchConfig | None = None,
                width_range_px: tuple[float, float] | None = None,
                prior_deg: float | None = None, *, image: Any = None, box: Any = None,
                nadir_px: Any = None, box_frame: BoxFrame | None = None, ranker: Any = None,
                k: int = 1, reorder: Any = None, reorder_k: int = 8) -> list[LedgePair]:
    """The ``k`` best-scoring pairs of near-parallel lines, best first.

    Args:
        lines: ``(N, 4)`` lines ``(x1, y1, x2, y2)`` (e.g. from :func:`merge_segments`).
        config: :class:`SearchConfig`.
        width_range_px: allowed separation (pixels); default ``config.width_range_px``.
        prior_deg: expected orientation (deg, [0, 180)) or ``None``.
        image: optional ``(H, W)`` image in the same pixel frame as ``lines``, float in
            [0, 1] (e.g. the normalised crop); enables the image factors.
        box: optional ``(x1, y1, x2, y2)`` region that holds the ledge (same frame); enables
            centrality and coverage.
        nadir_px: optional ``(u, v)`` where the plane normal through the camera meets the
            image (the principal point for a nadir camera), same frame; enables the wall
            split (see module doc).
        box_frame: optional :class:`ledgepose.geometry.boxfit.BoxFrame`, the box as tight
            around the ledge top (raw frame) with the maps from this frame; enables the
            ``fit`` factor.
        ranker: a :class:`ledgepose.geometry.ranker.PairRanker` to rank the image-scored
            candidates with (default: the shipped one when ``config.use_ranker``).
        k: how many pairs at most: the best candidates in turn, each with the corrections
            the best gets (wall split, edge move); they are alternatives for a verifier
            that can tell a right pose from a wrong one better than the ranking can. With
            the learned ranker only those within ``config.alternative_max_gap`` of the best
            pair's logit.
        reorder: optional ``f(edges, factors) -> order``: given the best ``max(k,
            reorder_k)`` candidates' ``(2, 4)`` edges (best first, before the wall split and
            edge move) and their factors (a dict of ``(K,)`` arrays: the score's terms,
            ``ranker_logit`` among them, ``hand`` the hand-made score, ``width_px``,
            ``orientation_deg``), the order to take them in (indices into that list); the
            ``k`` first of it are
            then finished (the gap rule applies against the new first). The geometry stage
            passes the cross-section re-ranking
            (:func:`ledgepose.geometry.cross_section.rerank_order`) here, so that only the
            pairs it keeps pay for the corrections.

    Returns:
        list of :class:`LedgePair`, best first: ``k`` or fewer (only candidates that score
        above 0), empty when no pair passes Algorithm 1 or every candidate scores 0
        (nothing found is not an error).
    """
    cfg = config or SearchConfig()
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be an integer >= 1, got {k!r}")
    lines = as_segments(lines, "lines")
    rng = _check_range(cfg.width_range_px if width_range_px is None else width_range_px)
    if len(lines) < 2:
        return []
    p = pair_geometry(lines, cfg.delta_max_deg, rng, cfg.min_overlap_frac)
    if len(p.i) == 0:
        return []
    n_cand = len(p.i)
    score = np.ones(n_cand)
    cands: dict[str, Any] = {}
    hand: np.ndarray | None = None
    terms: dict[str, np.ndarray] = {}
    if box is not None:
        from ledgepose.geometry.segments import normalize_roi

        bt = _box_terms(normalize_roi(box, "box"), p)
        sig = cfg.centrality_frac * bt["half_ext"] + 0.25 * p.width + 1.0
        terms["centrality"] = np.exp(-0.5 * (bt["d_center"] / sig) ** 2)
        terms["coverage"] = bt["coverage"]
    if prior_deg is not None:
        dth = angle_diff_deg(np.degrees(np.arctan2(p.t[:, 1], p.t[:, 0])), float(prior_deg))
        terms["prior"] = np.exp(-0.5 * (dth / cfg.prior_sigma_deg) ** 2)
    elif cfg.dominant_sigma_deg > 0 and box is not None:
        # no detector angle: the direction of the longest candidate pair (the paper's own
        # choice) is a soft prior, so a short crossing structure cannot win on contrast alone
        dom = np.degrees(np.arctan2(p.t[np.argmax(p.overlap), 1], p.t[np.argmax(p.overlap), 0]))
        dth = angle_diff_deg(np.degrees(np.arctan2(p.t[:, 1], p.t[:, 0])), dom)
        terms["dominant"] = np.exp(-0.5 * (dth / cfg.dominant_sigma_deg) ** 2)
    w0 = np.sqrt(max(rng[0], 1.0) * rng[1])
    terms["width"] = np.exp(-0.5 * (np.log(p.width / w0) / cfg.width_sigma_log) ** 2)
    for v in terms.values():
        score = score * v
    if box_frame is not None:
        # the box test on the best few times max_candidates only (it is the costly factor)
        keep = np.argsort(-score * p.overlap, kind="stable")[: 4 * cfg.max_candidates]
        keep.sort()
        p, score = _subset(p, keep), score[keep]
        terms = {k: v[keep] for k, v in terms.items()}
        terms["fit"] = _fit_term(box_frame, p, cfg)
        score = score * terms["fit"]
    if image is not None and cfg.use_image:
        img = _as_unit_image(image)
        keep = np.argsort(-score * p.overlap, kind="stable")[: cfg.max_candidates]
        p = _subset(p, keep)
        score = score[keep]
        terms = {k: v[keep] for k, v in terms.items()}
        it = _image_terms(img, p, cfg)
        score = score * it["contrast"] * it["homogeneity"] * it["sides"]
        terms.update(it)
        feats = pair_features(lines, p.i, p.j, p.width, p.overlap, terms, rng,
                              None if box is None else tuple(box))
        rk = ranker if ranker is not None else (default_ranker() if cfg.use_ranker else None)
        needs = rk is not None and getattr(rk, "needs_patches", False)
        patches = pair_patches(img, p.t, p.s0, p.s1, p.rho_i, p.rho_j, nadir_px) \
            if needs or cfg.keep_patches else None
        if rk is not None:
            hand = score
            logit = rk.logits(feats, patches) if needs else rk.logits(feats)
            terms["ranker_logit"] = logit
            terms["ranker_confidence"] = np.full(len(logit), rk.confidence(logit))
            # ranks the candidates the hand-made score does not rule out (no contrast at
            # all scores 0); the chosen pair keeps its hand-made score
            score = np.where(hand > 0, logit, -np.inf)
        cands = {"features": feats, "width_px": p.width.copy(), "score": score.copy(),
                 "orientation_deg": np.degrees(np.arctan2(p.t[:, 1], p.t[:, 0])) % 180.0}
        if cfg.keep_patches:
            cands["patches"] = patches
    elif box is None:  # nothing but geometry: the literal "longest pair" (times the prior)
        score = 2.0 * p.overlap * terms.get("prior", 1.0)
    img_u = img if image is not None and cfg.use_image else None
    out = []
    picks = _best_k(score, hand, k if reorder is None else max(k, reorder_k))
    if reorder is not None and len(picks) > 1:
        sel = np.array(picks)
        facts = {n: np.asarray(v)[sel] for n, v in terms.items()}
        facts["hand"] = (score if hand is None else hand)[sel]
        facts["width_px"] = p.width[sel]
        facts["orientation_deg"] = np.degrees(np.arctan2(p.t[sel, 1], p.t[sel, 0])) % 180.0
        picks = [picks[i] for i in reorder([_clip_edges(lines, p, i) for i in picks], facts)]
    picks = picks[:k]
    if hand is not None and len(picks) > 1:  # the ranker's logits: close ones only
        picks = picks[:1] + [i for i in picks[1:]
                             if score[picks[0]] - score[i] < cfg.alternative_max_gap]
    for best in picks:
        best_score = float(score[best] if hand is None else hand[best])
        chosen = dict(cands, chosen=best) if cands else {}
        out.append(_finish(lines, p, best, best_score, terms, n_cand, chosen, cfg, rng,
                           nadir_px, img_u, box_frame))
    return out


def _best_k(score: np.ndarray, hand: np.ndarray | None, k: int) -> list[int]:
    """Indices of the ``k`` best candidates (ties in candidate order) among those whose
    (hand-made, where a ranker ranks) score is above 0."""
    ok = np.nonzero((score if hand is None else hand) > 0)[0]
    if k == 1:  # the common case: one argmax (the first of ties, as the sort gives)
        return [int(ok[np.argmax(score[ok])])] if len(ok) else []
    return [int(i) for i in ok[np.argsort(-score[ok], kind="stable")[:k]]]


def _finish(lines: np.ndarray, p: _Pairs, best: int, best_score: float,
            terms: dict[str, np.ndarray], n_cand: int, cands: dict[str, Any],
            cfg: SearchConfig, rng: tuple[float, float], nadir_px: Any,
            img: np.ndarray | None, box_frame: BoxFrame | None) -> LedgePair:
    """Candidate ``best`` as a :class:`LedgePair`, after the wall split or the edge move
    (``img``: the unit image when the image factors are on, else None)."""
    if nadir_px is not None and cfg.wall_split:
        split = _split_wall(lines, p, best, np.asarray(nadir_px, np.float64), cfg, rng, img,
                            box_frame, terms)
        if split is not None:
            p1, kind = split
            t1 = {n: v[best:best + 1] for n, v in terms.items()}
            t1["wall_split"] = np.array([kind])
            if box_frame is not None:
                t1["fit"] = _fit_term(box_frame, p1, cfg)
            return _result(lines, p1, 0, best_score, t1, n_cand, cands)
    if box_frame is not None and img is not None and cfg.box_guided:
        moved = _box_guided(img, p, best, cfg, rng, box_frame, float(terms["fit"][best]))
        if moved is not None:
            t1 = {n: v[best:best + 1] for n, v in terms.items()}
            t1["fit"] = _fit_term(box_frame, moved, cfg)
            t1["box_guided"] = np.array([1.0])
            return _result(lines, moved, 0, best_score, t1, n_cand, cands)
    return _result(lines, p, best, best_score, terms, n_cand, cands)


def _split_wall(lines: np.ndarray, p: _Pairs, best: int, nadir: np.ndarray, cfg: SearchConfig,
                rng: tuple[float, float], img: np.ndarray | None, box_frame: BoxFrame | None,
                terms: dict[str, np.ndarray]) -> tuple[_Pairs, float] | None:
    """The chosen pair with its nadir-side edge moved to the top/wall corner, or None.

    Kinds: 1 an interior LSD line, 2 a strong profile edge, 3 a weak profile edge chosen
    because the strip it leaves explains the tight box much better (``box_frame``)."""
    new = None
    kind = 0.0
    split = _wall_split(lines, p, best, nadir, cfg, rng)
    if split is not None:
        new, kind = (split[0], *_line_at(lines, split[0], p, best)), 1.0
    elif img is not None:
        prof = _profile_split(img, p, best, nadir, cfg, rng)
        if prof is not None:
            new, kind = (-1, *prof), 2.0
    fit0 = float(terms["fit"][best]) if box_frame is not None else 1.0
    if new is not None:
        p1 = _replace_edge(p, best, nadir, *new)
        if box_frame is None or _fit_term(box_frame, p1, cfg)[0] >= cfg.wall_fit_keep * fit0:
            return p1, kind
    if box_frame is None or img is None or fit0 > cfg.wall_fit_weak_max:
        return None
    peaks = _profile_peaks(img, p, best, nadir, cfg, rng, cfg.wall_weak_snr, 0.0)
    if not peaks:
        return None
    cands = [_replace_edge(p, best, nadir, -1, r, sl) for r, sl in peaks]
    fits = np.array([_fit_term(box_frame, c, cfg)[0] for c in cands])
    j = int(np.argmax(fits))
    if fits[j] >= cfg.wall_fit_gain * max(fit0, 1e-3) and fits[j] >= 0.5:
        return cands[j], 3.0
    return None


def _with_edge(p: _Pairs, k: int, first: bool, rho_at: float, slope: float) -> _Pairs:
    """Pair ``k`` (as a one-pair set) with edge i (``first``) or j moved (no line index)."""
    f = {name: getattr(p, name)[k:k + 1].copy() for name in p.__dataclass_fields__}
    key = "i" if first else "j"
    f[key][0], f["rho_" + key][0], f["slope_" + key][0] = -1, rho_at, slope
    f["width"][0] = abs(f["rho_j"][0] - f["rho_i"][0])
    return _Pairs(**f)


def _box_guided(img: np.ndarray, p: _Pairs, k: int, cfg: SearchConfig,
                rng: tuple[float, float], box_frame: BoxFrame, fit0: float) -> _Pairs | None:
    """When the chosen pair explains the tight box poorly, move one of its edges to an edge
    of the image: keeping either edge, the profile across the pair (averaged along it) is
    searched from the kept edge over the whole width range for gradient peaks above
    ``wall_weak_snr`` noise sigmas; the peak whose strip explains the box best wins if it
    raises the fit by ``wall_fit_gain`` times to at least 0.5. (The box chooses among
    image edges; it never places an edge by itself.)"""
    if fit0 > cfg.wall_fit_weak_max:
        return None
    t = p.t[k]
    nrm = np.array([-t[1], t[0]])
    kk = cfg.profile_stations
    s = p.s0[k] + (p.s1[k] - p.s0[k]) * (0.05 + 0.9 * (np.arange(kk) + 0.5) / kk)
    sm = 0.5 * (p.s0[k] + p.s1[k])
    step = 0.5
    best, best_fit = None, max(cfg.wall_fit_gain * max(fit0, 1e-3), 0.5)
    for keep_i in (True, False):
        rk = p.rho_i[k] if keep_i else p.rho_j[k]
        sl = float(p.slope_i[k] if keep_i else p.slope_j[k])
        other = p.rho_j[k] if keep_i else p.rho_i[k]
        sgn = 1.0 if other > rk else -1.0
        r = np.arange(-2.0, rng[1] + 2.0 + 1e-9, step)
        rho = rk + sl * (s[:, None] - sm) + sgn * r[None, :]
        v, m = _bilinear(img, s[:, None] * t[0] + rho * nrm[0], s[:, None] * t[1] + rho * nrm[1])
        good = m.all(axis=1)
        if good.sum() < 4:
            continue
        g_st = np.gradient(v[good], step, axis=1)
        g = np.median(g_st, axis=0)
        noise = 1.4826 * np.median(np.abs(g_st - g), axis=0) / np.sqrt(good.sum())
        ag = np.abs(g)
        peak = (ag > cfg.wall_weak_snr * noise) & (ag >= np.roll(ag, 1)) \
            & (ag >= np.roll(ag, -1)) & (r >= rng[0]) & (r <= rng[1])
        for q in np.nonzero(peak)[0]:
            cand = _with_edge(p, k, not keep_i, rk + sgn * r[q], sl)
            f = float(_fit_term(box_frame, cand, cfg)[0])
            if f > best_fit:
                best, best_fit = cand, f
    return best


def _fit_term(bf: BoxFrame, p: _Pairs, cfg: SearchConfig) -> np.ndarray:
    """``exp(-0.5 (dev / sigma)^2)`` of the tight-box deviation (:mod:`.boxfit`)."""
    sm = 0.5 * (p.s0 + p.s1)
    dev = box_fit_deviation(bf, p.t, p.rho_i, p.slope_i, p.rho_j, p.slope_j, sm)
    x1, y1, x2, y2 = bf.box
    sig = cfg.fit_sigma_px + cfg.fit_sigma_frac * float(np.hypot(x2 - x1, y2 - y1))
    g = np.exp(-0.5 * (np.minimum(dev, 1e6) / sig) ** 2)
    return cfg.fit_floor + (1.0 - cfg.fit_floor) * g  # a loose box only levels the field


def _replace_edge(p: _Pairs, k: int, nadir: np.ndarray, index: int, rho_at: float,
                  slope: float) -> _Pairs:
    """Pair ``k`` (as a one-pair set) with its nadir-side edge moved to offset ``rho_at``
    (at the overlap middle) with ``slope``; ``index`` is the new line's index (-1: none)."""
    t = p.t[k]
    rho_n = float(nadir @ np.array([-t[1], t[0]]))
    near_i = abs(p.rho_i[k] - rho_n) < abs(p.rho_j[k] - rho_n)
    f = {name: getattr(p, name)[k:k + 1].copy() for name in p.__dataclass_fields__}
    if near_i:
        f["i"][0], f["rho_i"][0], f["slope_i"][0] = index, rho_at, slope
    else:
        f["j"][0], f["rho_j"][0], f["slope_j"][0] = index, rho_at, slope
    f["width"][0] = abs(f["rho_j"][0] - f["rho_i"][0])
    return _Pairs(**f)


def _line_at(lines: np.ndarray, c: int, p: _Pairs, k: int) -> tuple[float, float]:
    """Offset at the overlap middle and slope of line ``c`` in pair ``k``'s frame."""
    t = p.t[k]
    nrm = np.array([-t[1], t[0]])
    d = lines[c, 2:] - lines[c, :2]
    u = d / max(float(np.hypot(*d)), 1e-12)
    slope = float(u @ nrm) / (float(u @ t) if abs(u @ t) > 1e-9 else 1e-9)
    mid = 0.5 * (lines[c, :2] + lines[c, 2:])
    sm = 0.5 * (p.s0[k] + p.s1[k])
    return float(mid @ nrm) + slope * (sm - float(mid @ t)), slope


def _profile_split(img: np.ndarray, p: _Pairs, k: int, nadir: np.ndarray, cfg: SearchConfig,
                   rng: tuple[float, float]) -> tuple[float, float] | None:
    """The faint top/wall corner inside pair ``k``, from the profile across the pair
    averaged along it (median over stations, far more sensitive than LSD).

    Returns ``(rho at the overlap middle, slope)`` of the new nadir-side edge, or None."""
    peaks = _profile_peaks(img, p, k, nadir, cfg, rng, cfg.profile_snr, cfg.profile_rel)
    return peaks[0] if peaks else None


def _profile_peaks(img: np.ndarray, p: _Pairs, k: int, nadir: np.ndarray, cfg: SearchConfig,
                   rng: tuple[float, float], snr: float, rel: float
                   ) -> list[tuple[float, float]]:
    """Every edge of the along-averaged profile inside pair ``k`` on its nadir side (above
    ``snr`` noise sigmas and ``rel`` x the nadir-side edge's gradient), ordered from the
    far edge on: ``[(rho at the overlap middle, slope), ...]`` (empty when none)."""
    t = p.t[k]
    nrm = np.array([-t[1], t[0]])
    rho_n = float(nadir @ nrm)
    ri, rj = p.rho_i[k], p.rho_j[k]
    lo, hi = min(ri, rj), max(ri, rj)
    if lo <= rho_n <= hi:
        return []
    far_is_i = abs(ri - rho_n) > abs(rj - rho_n)
    far, near = (ri, rj) if far_is_i else (rj, ri)
    slope = float(p.slope_i[k] if far_is_i else p.slope_j[k])
    sgn = 1.0 if near > far else -1.0
    step = 0.5
    r = np.arange(0.0, abs(near - far) + 3.0 + 1e-9, step)          # from the far edge on
    kk = cfg.profile_stations
    s = p.s0[k] + (p.s1[k] - p.s0[k]) * (0.05 + 0.9 * (np.arange(kk) + 0.5) / kk)
    sm = 0.5 * (p.s0[k] + p.s1[k])
    rho = far + slope * (s[:, None] - sm) + sgn * r[None, :]
    x = s[:, None] * t[0] + rho * nrm[0]
    y = s[:, None] * t[1] + rho * nrm[1]
    v, m = _bilinear(img, x, y)
    good = m.all(axis=1)
    if good.sum() < 4:
        return []
    prof = v[good]
    g_st = np.gradient(prof, step, axis=1)
    g = np.median(g_st, axis=0)
    noise = 1.4826 * np.median(np.abs(g_st - g), axis=0) / np.sqrt(good.sum())
    g_near = np.abs(g[r >= abs(near - far) - 1.5]).max()
    thr = np.maximum(snr * noise, rel * g_near)
    ag = np.abs(g)
    peak = (ag > thr) & (ag >= np.roll(ag, 1)) & (ag >= np.roll(ag, -1))
    gap = max(2.0, cfg.wall_min_frac * abs(near - far))
    peak &= (r >= max(rng[0], gap)) & (r <= abs(near - far) - gap) & (r <= rng[1])
    out = []
    for q in np.nonzero(peak)[0]:  # from the far side: the top ends where the wall begins
        off = 0.0
        if 0 < q < len(r) - 1:  # parabolic sub-sample peak
            a_, b_, c_ = ag[q - 1], ag[q], ag[q + 1]
            den = a_ - 2 * b_ + c_
            off = 0.5 * (a_ - c_) / den if den != 0 else 0.0
        out.append((far + sgn * (r[q] + off * step), slope))
    return out


def _subset(p: _Pairs, keep: np.ndarray) -> _Pairs:
    return _Pairs(*(getattr(p, f)[keep] for f in p.__dataclass_fields__))


def _as_unit_image(image: Any) -> np.ndarray:
    img = as_numpy_frame(image, "image")
    if img.ndim != 2:
        raise ValueError(f"image must be a single-channel (H, W) array, got shape {img.shape}")
    img = img.astype(np.float32)
    if img.min() < 0.0 or img.max() > 1.0:
        from ledgepose.io import robust_normalize

        img = robust_normalize(img)
    return np.nan_to_num(img, nan=0.0)


def _result(lines: np.ndarray, p: _Pairs, k: int, score: float,
            terms: dict[str, np.ndarray], n_cand: int,
            candidates: dict[str, Any] | None = None) -> LedgePair:
    edges = _clip_edges(lines, p, k)
    pol = int(terms["polarity"][k]) if "polarity" in terms else 0
    return LedgePair(
        edges=edges, index=(int(p.i[k]), int(p.j[k])), score=score,
        width_px=float(p.width[k]),
        orientation_deg=float(np.degrees(np.arctan2(p.t[k, 1], p.t[k, 0])) % 180.0),
        polarity=pol, terms={n: float(v[k]) for n, v in terms.items()}, n_candidates=n_cand,
        candidates=candidates or {})


def find_ledge_longest(lines: Any, width_range_px: tuple[float, float],
                       delta_max_deg: float = 4.0, min_overlap_frac: float = 0.0
                       ) -> LedgePair | None:
    """Algorithm 1 read literally: among the pairs with ``delta < delta_max`` and the
    distance inside the range, the longest (sum of the two line lengths) wins.

    The literal reading has no overlap test (``min_overlap_frac=0`` still requires the
    two lines to overlap at least partly, or no width can be measured between them).
    """
    lines = as_segments(lines, "lines")
    rng = _check_range(width_range_px)
    if len(lines) < 2:
        return None
    p = pair_geometry(lines, delta_max_deg, rng, min_overlap_frac)
    p = _subset(p, np.nonzero(p.overlap > 0)[0])
    if len(p.i) == 0:
        return None
    length = np.hypot(lines[:, 2] - lines[:, 0], lines[:, 3] - lines[:, 1])
    total = length[p.i] + length[p.j]
    best = int(np.argmax(total))
    return _result(lines, p, best, float(total[best]), {}, len(p.i))
