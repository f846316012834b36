"""find_ledge: Algorithm 1 (angle, separation, overlap), the image score against parallel
distractors, order independence (hypothesis), bad inputs; find_ledges' alternatives."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ledgepose.geometry import (
    SearchConfig,
    detect_segments,
    find_ledge,
    find_ledge_longest,
    find_ledges,
    merge_segments,
    pixel_width_range,
)
from ledgepose.geometry._synthetic import draw_ledge


def _line(angle_deg: float, offset: float, s0: float, s1: float,
          c: tuple[float, float] = (80.0, 60.0)) -> np.ndarray:
    a = np.radians(angle_deg)
    t, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    p = np.asarray(c) + offset * n
    return np.r_[p + s0 * t, p + s1 * t]


def test_algorithm1_angle_separation_and_overlap() -> None:
    a = _line(30, 0, -50, 50)
    b = _line(30, 12, -40, 45)
    far = _line(30, 80, -50, 50)           # separation outside the range
    skew = _line(40, 6, -50, 50)           # angle difference 10 deg
    apart = _line(30, 10, 80, 120)         # parallel but no overlap
    cfg = SearchConfig(delta_max_deg=4.0)
    pair = find_ledge(np.array([a, far, skew, apart, b]), cfg, (5.0, 40.0))
    assert pair is not None and set(pair.index) == {0, 4}
    assert abs(pair.width_px - 12.0) < 1e-6
    assert abs(pair.orientation_deg - 30.0) < 1e-6
    assert find_ledge(np.array([a, far, skew, apart]), cfg, (5.0, 40.0)) is None


def test_too_few_lines_gives_none() -> None:
    assert find_ledge(np.zeros((0, 4)), None, (2.0, 10.0)) is None
    assert find_ledge(_line(0, 0, 0, 10)[None], None, (2.0, 10.0)) is None


def test_literal_search_takes_the_longest_pair() -> None:
    a, b = _line(0, 0, -60, 60), _line(0, 10, -60, 60)      # long pair
    c, d = _line(0, 30, -20, 20), _line(0, 40, -20, 20)     # short pair
    pair = find_ledge_longest(np.array([c, d, a, b]), (5.0, 15.0))
    assert set(pair.index) == {2, 3}


@pytest.mark.parametrize("angle", [0.0, 25.0, 90.0, 150.0])
def test_image_score_prefers_ledge_over_parallel_pipe(angle: float) -> None:
    # the pipe is as wide as the ledge and brighter; the roof between them is a strip too;
    # the box (centred on the ledge, as a detector's) and the image decide
    shape = (140, 180)
    img = draw_ledge(shape, angle_deg=angle, width_px=10.0,
                     pipes=((24.0, 10.0, 0.95),), noise=0.01, seed=1)
    lines = merge_segments(detect_segments(img))
    box = (20.0, 10.0, 159.0, 129.0)
    # the hand-made image score (the learned ranker is tested in test_geometry_ranker.py)
    pair = find_ledge(lines, SearchConfig(use_ranker=False), (6.0, 30.0), image=img, box=box)
    assert pair is not None
    centre = np.array([(shape[1] - 1) / 2, (shape[0] - 1) / 2])
    n = np.array([-np.sin(np.radians(angle)), np.cos(np.radians(angle))])
    mid = 0.5 * (pair.edges[:, :2] + pair.edges[:, 2:])
    offs = np.sort((mid - centre) @ n)
    np.testing.assert_allclose(offs, [-5.0, 5.0], atol=1.5)
    assert abs(pair.width_px - 10.0) < 1.5
    assert pair.polarity == 1  # the strip is brighter than both its sides


def test_image_score_rejects_two_seams_on_plain_roof() -> None:
    # two thin dark seams 10 px apart on the roof: the strip between equals its sides
    shape = (120, 160)
    img = draw_ledge(shape, angle_deg=10.0, width_px=10.0, ledge=0.45, roof=0.45,
                     ground=0.45, pipes=((5.0, 1.5, 0.2), (-5.0, 1.5, 0.2)), noise=0.01)
    lines = merge_segments(detect_segments(img))
    pair = find_ledge(lines, SearchConfig(), (8.0, 12.0), image=img)
    assert pair is None or pair.terms["contrast"] < 0.2


def test_prior_breaks_a_tie() -> None:
    a, b = _line(0, 0, -50, 50), _line(0, 10, -50, 50)
    c, d = _line(60, 30, -50, 50), _line(60, 40, -50, 50)
    lines = np.array([a, b, c, d])
    assert set(find_ledge(lines, None, (5.0, 15.0), prior_deg=58.0).index) == {2, 3}
    assert set(find_ledge(lines, None, (5.0, 15.0), prior_deg=2.0).index) == {0, 1}


def test_find_ledges_gives_the_best_pairs_in_turn() -> None:
    a, b = _line(0, 0, -50, 50), _line(0, 10, -50, 50)
    c, d = _line(60, 30, -50, 50), _line(60, 40, -50, 50)
    lines = np.array([a, b, c, d])
    two = find_ledges(lines, None, (5.0, 15.0), prior_deg=58.0, k=2)
    assert [set(p.index) for p in two] == [{2, 3}, {0, 1}]  # the prior ranks the pairs
    assert two[0].score > two[1].score > 0
    best = find_ledge(lines, None, (5.0, 15.0), prior_deg=58.0)
    assert best.index == two[0].index and best.score == two[0].score
    np.testing.assert_array_equal(best.edges, two[0].edges)
    # no more than the candidates that score above 0; none at all: an empty list
    assert len(find_ledges(lines, None, (5.0, 15.0), prior_deg=58.0, k=5)) == 2
    assert find_ledges(lines[:1], None, (5.0, 15.0), k=2) == []
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="k must be"):
            find_ledges(lines, None, (5.0, 15.0), k=bad)


def test_find_ledges_alternatives_in_an_image() -> None:
    """On a rendered ledge beside a parallel pipe, the image-scored alternatives are
    distinct pairs, best first, the first the pair find_ledge gives, each with the
    candidate table and its own ``chosen`` index."""
    img = draw_ledge((140, 180), angle_deg=25.0, width_px=10.0,
                     pipes=((24.0, 10.0, 0.95),), noise=0.01, seed=1)
    lines = merge_segments(detect_segments(img))
    box = (20.0, 10.0, 159.0, 129.0)
    every = SearchConfig(alternative_max_gap=np.inf)
    pairs = find_ledges(lines, every, (6.0, 30.0), image=img, box=box, k=3)
    assert len(pairs) == 3 and len({p.index for p in pairs}) == 3
    one = find_ledge(lines, SearchConfig(), (6.0, 30.0), image=img, box=box)
    assert pairs[0].index == one.index and pairs[0].score == one.score
    chosen = [p.candidates["chosen"] for p in pairs]
    assert len(set(chosen)) == 3
    logits = pairs[0].candidates["score"]
    assert list(logits[chosen]) == sorted(logits[chosen], reverse=True)
    # by default only pairs whose ranker logit is close to the best pair's
    gap = SearchConfig().alternative_max_gap
    close = find_ledges(lines, SearchConfig(), (6.0, 30.0), image=img, box=box, k=3)
    want = [p.index for p in pairs if logits[chosen[0]] - logits[p.candidates["chosen"]] < gap]
    assert [p.index for p in close] == want and 1 <= len(want) < 3


def test_pixel_width_range_from_camera_and_altitude() -> None:
    from ledgepose.camera import Camera

    cam = Camera(400.0, 400.0, 100.0, 100.0, 200, 200)
    lo, hi = pixel_width_range(cam, 4.0, (0.1, 0.5), slack=0.0)
    assert lo == pytest.approx(10.0) and hi == pytest.approx(50.0)
    lo2, hi2 = pixel_width_range(cam, 8.0, (0.1, 0.5), slack=0.0)
    assert lo2 == pytest.approx(lo / 2) and hi2 == pytest.approx(hi / 2)


@pytest.mark.parametrize("rng_arg, exc", [((5.0,), TypeError), ((10.0, 5.0), ValueError),
                                          ("ab", TypeError)])
def test_bad_width_range(rng_arg: object, exc: type) -> None:
    with pytest.raises(exc, match="width_range_px"):
        find_ledge(np.zeros((2, 4)), None, rng_arg)


def test_bad_lines() -> None:
    with pytest.raises(ValueError, match="lines"):
        find_ledge(np.zeros((3, 5)), None, (1.0, 5.0))


_f = st.floats(-60.0, 60.0, allow_nan=False, width=32)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 179.0), _f, _f, st.floats(10.0, 80.0)),
                min_size=2, max_size=12, unique_by=lambda x: (round(x[0], 3), round(x[1], 3))),
       st.randoms(use_true_random=False), st.booleans())
def test_search_is_order_independent(specs, rnd, with_box) -> None:
    lines = np.array([_line(a, off, s, s + ln) for a, off, s, ln in specs])
    box = (10.0, 0.0, 150.0, 120.0) if with_box else None
    ref = find_ledge(lines, None, (3.0, 40.0), box=box)
    perm = list(range(len(lines)))
    rnd.shuffle(perm)
    out = find_ledge(lines[perm], None, (3.0, 40.0), box=box)
    assert (ref is None) == (out is None)
    if ref is not None:
        assert {perm[i] for i in out.index} == set(ref.index) or \
            abs(out.score - ref.score) < 1e-9 * max(1.0, abs(ref.score))
        if {perm[i] for i in out.index} == set(ref.index):
            np.testing.assert_allclose(out.edges, ref.edges, atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 120), st.sampled_from([2.0, 4.0, 10.0]),
       st.sampled_from([(3.0, 25.0), (1.0, 120.0)]), st.sampled_from([0.0, 0.3]))
def test_midpoint_shortcut_drops_no_pair(seed, n, delta, rng_px, min_overlap) -> None:
    """pair_geometry forms only the angle pairs whose midpoints are close enough: the pairs
    it returns are exactly those of every angle pair."""
    from ledgepose.geometry import search as s
    from ledgepose.geometry.lines import close_angle_pairs, segment_angles_deg

    rng = np.random.default_rng(seed)
    # short and long lines, many near-parallel (a textured crop), some nearly collinear
    ang = rng.choice([rng.uniform(0, 180), 0.0, 90.0, 179.5], n) + rng.normal(0, 1.5, n)
    c = rng.uniform(0, 300, (n, 2))
    half = rng.choice([3.0, 8.0, 40.0, 150.0], n)[:, None]
    t = np.stack([np.cos(np.radians(ang)), np.sin(np.radians(ang))], 1)
    lines = np.hstack([c - half * t, c + half * t])
    got = s.pair_geometry(lines, delta, rng_px, min_overlap)
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(s, "_reachable_pairs", lambda ln, length, d, w: close_angle_pairs(
            segment_angles_deg(ln), d, strict=True))
        every = s.pair_geometry(lines, delta, rng_px, min_overlap)
    finally:
        mp.undo()
    for f in every.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(got, f), getattr(every, f), err_msg=f)
