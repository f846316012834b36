"""merge_segments: joins collinear pieces, keeps parallel lines apart, order independence
and idempotence (hypothesis), LSD's double report of one edge, bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ledgepose.geometry import MergeConfig, merge_segments, merge_segments_greedy
from ledgepose.geometry.lines import segment_lengths


def _pieces(angle_deg: float, offset: float, starts: list[float], length: float) -> np.ndarray:
    a = np.radians(angle_deg)
    t, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    c = np.array([100.0, 100.0]) + offset * n
    return np.array([np.r_[c + s * t, c + (s + length) * t] for s in starts])


@pytest.mark.parametrize("angle", [0.0, 17.0, 90.0, 135.0, 179.5])
def test_broken_line_is_joined_and_spans_all_pieces(angle: float) -> None:
    seg = _pieces(angle, 0.0, [-60, -35, -10, 15, 40], 20.0)  # gaps of 5 px
    out = merge_segments(seg, MergeConfig(d_gap_px=8.0))
    assert out.shape == (1, 4)
    assert abs(segment_lengths(out.astype(np.float64))[0] - 120.0) < 1e-3


def test_gap_above_d_gap_stays_split_and_short_lines_drop() -> None:
    seg = _pieces(30.0, 0.0, [-60, 0], 30.0)  # gap 30
    assert merge_segments(seg, MergeConfig(d_gap_px=10.0)).shape == (2, 4)
    assert merge_segments(seg, MergeConfig(d_gap_px=31.0)).shape == (1, 4)
    short = _pieces(30.0, 20.0, [0], 5.0)
    out = merge_segments(np.vstack([seg, short]), MergeConfig(d_gap_px=10.0, d_length_px=10.0))
    assert out.shape == (2, 4)


def test_parallel_edges_of_a_narrow_strip_stay_apart() -> None:
    seg = np.vstack([_pieces(40.0, 0.0, [-50, 0], 45.0), _pieces(40.0, 3.0, [-50, 0], 45.0)])
    out = merge_segments(seg, MergeConfig(offset_tol_px=1.2))
    assert out.shape == (2, 4)


def test_one_edge_reported_twice_with_opposite_directions_merges() -> None:
    a = _pieces(60.0, 0.0, [-40], 80.0)
    b = _pieces(60.0, 0.6, [-38], 78.0)[:, [2, 3, 0, 1]]  # reversed: the other polarity
    out = merge_segments(np.vstack([a, b]))
    assert out.shape == (1, 4)
    dv = out[0, 3] - out[0, 1]
    assert dv > 0  # canonical direction: angle in [0, 180)


def test_empty_and_nan_rows() -> None:
    assert merge_segments(np.zeros((0, 4))).shape == (0, 4)
    seg = np.vstack([_pieces(0.0, 0.0, [0], 50.0), [[np.nan, 1, 2, 3]]])
    assert merge_segments(seg).shape == (1, 4)


@pytest.mark.parametrize("bad, exc", [(np.zeros((3, 3)), ValueError), ("xx", TypeError),
                                      (np.zeros((2, 4, 1)), ValueError)])
def test_bad_input_names_segments(bad: object, exc: type) -> None:
    with pytest.raises(exc, match="segments"):
        merge_segments(bad)


def test_greedy_baseline_is_one_pass() -> None:
    mid = _pieces(10.0, 0.0, [-20], 40.0)
    sides = _pieces(10.0, 0.0, [-45, 25], 20.0)
    seg = np.vstack([sides, mid])
    assert merge_segments_greedy(seg, MergeConfig(d_gap_px=8.0)).shape == (1, 4)
    # equal lengths: the piece taken first need not touch the next, and one pass leaves two
    chain = _pieces(10.0, 0.0, [-10, -60, -35], 20.0)
    assert merge_segments_greedy(chain, MergeConfig(d_gap_px=8.0)).shape == (2, 4)
    assert merge_segments(chain, MergeConfig(d_gap_px=8.0)).shape == (1, 4)


_coord = st.floats(0.0, 200.0, allow_nan=False, width=32)
_segs = st.lists(st.tuples(_coord, _coord, _coord, _coord), min_size=0, max_size=30)


def _mixed(draw_segs: list[tuple[float, ...]], lines: int, seed: int) -> np.ndarray:
    """Random segments plus broken collinear lines, so merges really happen."""
    rng = np.random.default_rng(seed)
    parts = [np.asarray(draw_segs, np.float64).reshape(-1, 4)]
    for _ in range(lines):
        starts = list(np.cumsum(rng.uniform(15, 30, 4)) - 60)
        parts.append(_pieces(rng.uniform(0, 180), rng.uniform(-50, 50), starts, 12.0)
                     + rng.normal(0, 0.2, (4, 4)))
    return np.vstack(parts)


@settings(max_examples=60, deadline=None)
@given(_segs, st.integers(0, 3), st.integers(0, 10_000), st.randoms(use_true_random=False))
def test_merge_is_order_and_direction_independent(segs, lines, seed, rnd) -> None:
    seg = _mixed(segs, lines, seed)
    ref = merge_segments(seg)
    perm = list(range(len(seg)))
    rnd.shuffle(perm)
    shuffled = seg[perm]
    flip = np.array([rnd.random() < 0.5 for _ in perm], bool)
    shuffled[flip] = shuffled[flip][:, [2, 3, 0, 1]]
    out = merge_segments(shuffled)
    assert out.shape == ref.shape
    key = np.lexsort(ref.T[::-1])
    key2 = np.lexsort(out.T[::-1])
    np.testing.assert_allclose(out[key2], ref[key], atol=1e-3)


@settings(max_examples=60, deadline=None)
@given(_segs, st.integers(0, 3), st.integers(0, 10_000))
def test_merge_is_idempotent(segs, lines, seed) -> None:
    once = merge_segments(_mixed(segs, lines, seed))
    twice = merge_segments(once)
    np.testing.assert_array_equal(twice, once)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 80), st.sampled_from([0.5, 3.0, 10.0, 100.0]), st.integers(0, 10_000))
def test_fresh_angle_pairs_are_the_close_pairs_with_a_fresh_piece(n, tol, seed) -> None:
    """Rounds after the first only form the pairs with a newly merged line."""
    from ledgepose.geometry.lines import close_angle_pairs
    from ledgepose.geometry.merge import _fresh_angle_pairs

    rng = np.random.default_rng(seed)
    ang = rng.uniform(0.0, 180.0, n)
    ang[rng.random(n) < 0.2] = rng.choice([0.0, 179.9, 90.0])  # the wrap and ties
    fresh = np.flatnonzero(rng.random(n) < 0.3)
    i, j = close_angle_pairs(ang, tol)
    keep = np.isin(i, fresh) | np.isin(j, fresh)
    a, b = _fresh_angle_pairs(ang, fresh, tol)
    np.testing.assert_array_equal(a, i[keep])
    np.testing.assert_array_equal(b, j[keep])
    odd = (i + 2 * j) % 3 == 0  # a further condition, as the midpoint test is one
    a, b = _fresh_angle_pairs(ang, fresh, tol, where=lambda p, q: (p + 2 * q) % 3 == 0)
    np.testing.assert_array_equal(a, i[keep & odd])
    np.testing.assert_array_equal(b, j[keep & odd])


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 80), st.sampled_from([0.5, 3.0, 10.0, 100.0]), st.booleans(),
       st.integers(0, 10_000))
def test_close_angle_pairs_where_keeps_the_passing_pairs_in_order(n, tol, strict, seed) -> None:
    """A further condition filters before the sort: the same pairs, in the same order, as
    filtering the full result."""
    from ledgepose.geometry.lines import close_angle_pairs

    rng = np.random.default_rng(seed)
    ang = rng.uniform(0.0, 180.0, n)
    ang[rng.random(n) < 0.2] = rng.choice([0.0, 179.9, 90.0])  # the wrap and ties
    i, j = close_angle_pairs(ang, tol, strict)
    d = np.abs(ang[i] - ang[j])
    d = np.minimum(d, 180.0 - d)
    assert (d < tol).all() if strict else (d <= tol + 1e-9).all()
    assert len(i) == 0 or ((i < j).all() and (np.diff(i * n + j) > 0).all())
    odd = (i + 2 * j) % 3 == 0
    a, b = close_angle_pairs(ang, tol, strict, where=lambda p, q: (p + 2 * q) % 3 == 0)
    np.testing.assert_array_equal(a, i[odd])
    np.testing.assert_array_equal(b, j[odd])


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 60), st.sampled_from([0.5, 4.0, 30.0, 100.0]), st.booleans(),
       st.sampled_from([1, 3, 50]), st.integers(0, 10_000))
def test_close_angle_pairs_in_chunks_are_every_close_pair(n, tol, strict, chunk, seed) -> None:
    """Formed a few candidates at a time (``PAIR_CHUNK``), the pairs are still every pair
    of an all-pairs comparison, in lexicographic order, with ``where`` applied."""
    from ledgepose.geometry import lines

    rng = np.random.default_rng(seed)
    ang = rng.uniform(0.0, 180.0, n)
    ang[rng.random(n) < 0.2] = ang[0]  # equal angles
    a, b = np.triu_indices(n, 1)
    d = np.abs(ang[a] - ang[b])
    d = np.minimum(d, 180.0 - d)
    close = d < tol if strict else d <= tol
    odd = (a + 2 * b) % 3 == 0
    was = lines.PAIR_CHUNK
    try:
        lines.PAIR_CHUNK = chunk
        i, j = lines.close_angle_pairs(ang, tol, strict)
        p, q = lines.close_angle_pairs(ang, tol, strict, where=lambda x, y: (x + 2 * y) % 3 == 0)
    finally:
        lines.PAIR_CHUNK = was
    np.testing.assert_array_equal(i, a[close])
    np.testing.assert_array_equal(j, b[close])
    np.testing.assert_array_equal(p, a[close & odd])
    np.testing.assert_array_equal(q, b[close & odd])


@settings(max_examples=40, deadline=None)
@given(_segs, st.integers(0, 3), st.integers(0, 10_000),
       st.sampled_from([MergeConfig(), MergeConfig(angle_tol_deg=10.0, offset_tol_px=4.0,
                                                   d_gap_px=30.0)]))
def test_shortcuts_change_no_result(segs, lines, seed, cfg) -> None:
    """The midpoint test drops no qualifying pair, and skipping the pairs of two unchanged
    pieces in later rounds merges exactly what recomputing every pair does."""
    from ledgepose.geometry import merge as m
    from ledgepose.geometry.lines import close_angle_pairs, segment_angles_deg

    seg = m._sorted(_mixed(segs, lines, seed).astype(np.float32).astype(np.float64))
    seg = seg[segment_lengths(seg) > 1e-6]
    i, j = close_angle_pairs(segment_angles_deg(seg), cfg.angle_tol_deg)
    full = m._qualifying(seg, i, j, cfg)
    short = m._qualifying(seg, *close_angle_pairs(segment_angles_deg(seg), cfg.angle_tol_deg,
                                                  where=m._near(seg, cfg)), cfg)
    np.testing.assert_array_equal(short[0], full[0])
    np.testing.assert_array_equal(short[1], full[1])
    every_pair = pytest.MonkeyPatch()
    try:  # the plain loop: every round forms every pair
        every_pair.setattr(m, "_fresh_angle_pairs",
                           lambda ang, fresh, tol, where=None: close_angle_pairs(ang, tol))
        plain = m.merge_segments(seg, cfg)
    finally:
        every_pair.undo()
    np.testing.assert_array_equal(m.merge_segments(seg, cfg), plain)
