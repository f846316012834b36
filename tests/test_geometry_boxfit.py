"""Tight-box fit: the true strip explains its box, parallel neighbours and wider strips do not."""

from __future__ import annotations

import numpy as np
from ledgepose.geometry import SearchConfig, find_ledge
from ledgepose.geometry.boxfit import box_fit_deviation, make_box_frame


def _identity(p: np.ndarray) -> np.ndarray:
    return np.asarray(p, np.float64)


def _strip_box(angle_deg: float, rho_a: float, rho_b: float, frame: tuple[float, ...]
               ) -> tuple[float, ...]:
    """Exact bbox of an infinite strip (offsets along n from the origin) inside ``frame``."""
    a = np.radians(angle_deg)
    t, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    s = np.linspace(-2000, 2000, 400001)
    pts = np.concatenate([s[:, None] * t + rho_a * n, s[:, None] * t + rho_b * n])
    x1, y1, x2, y2 = frame
    m = (pts[:, 0] >= x1) & (pts[:, 0] <= x2) & (pts[:, 1] >= y1) & (pts[:, 1] <= y2)
    q = pts[m]
    return (*q.min(0), *q.max(0))


def _dev(bf, angle_deg: float, rho_a: float, rho_b: float) -> float:
    a = np.radians(angle_deg)
    t = np.array([[np.cos(a), np.sin(a)]])
    z = np.zeros(1)
    return float(box_fit_deviation(bf, t, np.array([rho_a]), z, np.array([rho_b]), z, z)[0])


def test_true_strip_fits_and_neighbours_do_not() -> None:
    frame = (-0.5, -0.5, 399.5, 299.5)  # the strips leave through two sides of the frame
    for angle in (10.0, 30.0, 60.0, 100.0, 170.0):
        c = np.array([200.0, 150.0])
        a = np.radians(angle)
        n = np.array([-np.sin(a), np.cos(a)])
        r0 = float(c @ n)
        box = _strip_box(angle, r0 - 6, r0 + 6, frame)
        bf = make_box_frame(box, _identity, _identity, 6.0, clip=frame)
        assert _dev(bf, angle, r0 - 6, r0 + 6) < 0.05
        assert _dev(bf, angle, r0 + 6, r0 + 18) > 3.0       # the strip beside it
        assert _dev(bf, angle, r0 - 6, r0 + 10) > 1.0       # top plus a 4 px wall
        assert _dev(bf, angle + 25, r0 - 6, r0 + 6) > 3.0  # a crossing structure
        far = _dev(bf, angle, r0 + 400, r0 + 412)
        assert far == np.inf


def test_distorted_frames_map_both_ways() -> None:
    """The deviation is measured in the box frame through the given maps (here a shift)."""
    frame = (-0.5, -0.5, 199.5, 149.5)
    box = _strip_box(20.0, 40.0, 52.0, frame)
    off = np.array([7.0, -3.0])
    bf = make_box_frame(box, lambda p: np.asarray(p) + off, lambda p: np.asarray(p) - off, 6.0,
                        clip=frame)
    n = np.array([-np.sin(np.radians(20.0)), np.cos(np.radians(20.0))])
    shift = float(off @ n)
    assert _dev(bf, 20.0, 40.0 - shift, 52.0 - shift) < 0.05
    assert _dev(bf, 20.0, 40.0, 52.0) > 1.0


def test_find_ledge_uses_the_box_against_a_parallel_band() -> None:
    """Two equally good strips in the image; only the one that explains the box is chosen."""
    h, w = 120, 160
    img = np.full((h, w), 0.2, np.float32)
    img[50:62] = 0.8      # the ledge, rows 50..61
    img[62:74] = 0.5      # a band beside it, as homogeneous
    lines = np.array([[0, 49.5, 159, 49.5], [0, 61.5, 159, 61.5], [0, 73.5, 159, 73.5]],
                     np.float64)
    frame = (-0.5, -0.5, w - 0.5, h - 0.5)
    box = (-0.5, 49.5, w - 0.5, 61.5)
    bf = make_box_frame(box, _identity, _identity, 6.0, clip=frame)
    cfg = SearchConfig()
    pair = find_ledge(lines, cfg, (5.0, 30.0), image=img, box=box, box_frame=bf)
    assert pair is not None and sorted(pair.index) == [0, 1]
    wrong_box = (-0.5, 61.5, w - 0.5, 73.5)
    bf2 = make_box_frame(wrong_box, _identity, _identity, 6.0, clip=frame)
    pair2 = find_ledge(lines, cfg, (5.0, 30.0), image=img, box=wrong_box, box_frame=bf2)
    assert pair2 is not None and sorted(pair2.index) == [1, 2]
    assert pair.terms["fit"] > 0.99


def test_box_guides_a_missing_edge_to_the_image_edge() -> None:
    """LSD missed the ledge's second edge; the tight box picks the image edge that
    explains it among the profile's edges (and only an image edge: a box with no edge of
    the image at its side leaves the pair as it was)."""
    h, w = 120, 160
    rng = np.random.default_rng(0)
    img = np.full((h, w), 0.2, np.float32)
    img[50:62] = 0.8
    img[62:74] = 0.5
    img += rng.normal(0, 0.01, img.shape).astype(np.float32)
    lines = np.array([[0, 49.5, 159, 49.5], [0, 73.5, 159, 73.5]], np.float64)
    frame = (-0.5, -0.5, w - 0.5, h - 0.5)
    cfg = SearchConfig()
    box = (-0.5, 49.5, w - 0.5, 61.5)
    bf = make_box_frame(box, _identity, _identity, 6.0, clip=frame)
    pair = find_ledge(lines, cfg, (5.0, 30.0), image=img, box=box, box_frame=bf)
    assert pair is not None and pair.terms.get("box_guided") == 1.0
    assert abs(pair.width_px - 12.0) < 0.6 and pair.terms["fit"] > 0.5
    off = find_ledge(lines, SearchConfig(box_guided=False), (5.0, 30.0), image=img, box=box,
                     box_frame=bf)
    assert off is not None and abs(off.width_px - 24.0) < 1e-6
    nowhere = (-0.5, 49.5, w - 0.5, 66.5)  # no image edge at row 66.5
    bf3 = make_box_frame(nowhere, _identity, _identity, 6.0, clip=frame)
    pair3 = find_ledge(lines, cfg, (5.0, 30.0), image=img, box=nowhere, box_frame=bf3)
    assert pair3 is not None and "box_guided" not in pair3.terms
