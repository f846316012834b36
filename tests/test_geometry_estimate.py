"""estimate(): end to end on drawn frames with a known camera (ground truth by construction),
invariances (rotation, flips, altitude), debug record, None on nothing, bad inputs, and the
baselines; one smoke run on a rendered scene."""

from __future__ import annotations

import numpy as np
import pytest
from ledgepose.geometry import (
    GeometryConfig,
    SearchConfig,
    estimate,
    hough_baseline,
    paper_baseline,
)
from ledgepose.geometry._synthetic import draw_ledge

import ledgepose as lp
from ledgepose.camera import Camera

SHAPE = (120, 160)
CAM = Camera(fx=300.0, fy=300.0, cx=79.5, cy=59.5, width=160, height=120)
BOX = (20.0, 10.0, 139.0, 109.0)


def _frame(angle: float, width_px: float, seed: int = 0, **kw) -> np.ndarray:
    img = draw_ledge(SHAPE, angle_deg=angle, width_px=width_px, noise=0.01, seed=seed, **kw)
    return (1000 + 300 * img).astype(np.uint16)  # Optris-like counts


# the hand-made pair score: the learned ranker (trained on rendered scenes) takes this drawn
# pipe, brighter than the ledge, for the ledge (see ledgepose.geometry.ranker)
HAND = GeometryConfig(search=SearchConfig(use_ranker=False))


@pytest.mark.parametrize("angle", [0.0, 30.0, 75.0, 90.0, 120.0, 165.0])
def test_recovers_orientation_width_and_centre(angle: float) -> None:
    w_px, h = 14.0, 3.0
    pose = estimate(_frame(angle, w_px, pipes=((26.0, 12.0, 0.95),)), BOX, CAM, h, config=HAND)
    assert isinstance(pose, lp.LedgePose)
    assert abs((pose.orientation_deg - angle + 90) % 180 - 90) < 0.2
    assert pose.width_px == pytest.approx(w_px, rel=0.02)
    assert pose.width_m == pytest.approx(w_px * h / CAM.fx, rel=0.02)
    # the centre line passes through the principal point: centre = (0, 0, h)
    np.testing.assert_allclose(pose.center_m, (0.0, 0.0, h), atol=0.005)
    assert abs((pose.yaw_deg - angle + 90) % 180 - 90) < 0.2
    assert 0.0 < pose.score <= 1.0
    assert 0.0 < pose.sigma_width_m < 0.01 and 0.0 < pose.sigma_orientation_deg < 1.0
    assert pose.to_dict()["width_m"] == pose.width_m


def test_rotating_the_scene_rotates_orientation() -> None:
    base = estimate(_frame(20.0, 12.0), BOX, CAM, 3.0)
    for t in (25.0, 60.0, 110.0):
        pose = estimate(_frame(20.0 + t, 12.0), BOX, CAM, 3.0)
        d = (pose.orientation_deg - base.orientation_deg - t + 90) % 180 - 90
        assert abs(d) < 0.2
        assert pose.width_m == pytest.approx(base.width_m, rel=0.02)


@pytest.mark.parametrize("flip", ["lr", "ud", "transpose"])
def test_flips_move_the_answer(flip: str) -> None:
    frame = _frame(25.0, 12.0, seed=4)
    pose = estimate(frame, BOX, CAM, 3.0)
    if flip == "lr":
        f, expect = frame[:, ::-1], (180.0 - pose.orientation_deg) % 180
        box = (SHAPE[1] - 1 - BOX[2], BOX[1], SHAPE[1] - 1 - BOX[0], BOX[3])
    elif flip == "ud":
        f, expect = frame[::-1], (180.0 - pose.orientation_deg) % 180
        box = (BOX[0], SHAPE[0] - 1 - BOX[3], BOX[2], SHAPE[0] - 1 - BOX[1])
    else:
        f, expect = frame.T, (90.0 - pose.orientation_deg) % 180
        box = (BOX[1], BOX[0], BOX[3], BOX[2])
    cam = CAM if flip != "transpose" else Camera(300.0, 300.0, 59.5, 79.5, 120, 160)
    flipped = estimate(np.ascontiguousarray(f), box, cam, 3.0)
    assert abs((flipped.orientation_deg - expect + 90) % 180 - 90) < 0.2
    assert flipped.width_m == pytest.approx(pose.width_m, rel=0.02)


def test_doubling_altitude_doubles_width_for_same_pixels() -> None:
    frame = _frame(40.0, 16.0)
    a = estimate(frame, BOX, CAM, 3.0)
    b = estimate(frame, BOX, CAM, 6.0)
    assert b.width_m == pytest.approx(2 * a.width_m, rel=1e-6)
    assert b.width_px == pytest.approx(a.width_px, rel=1e-6)
    assert b.sigma_width_m == pytest.approx(2 * a.sigma_width_m, rel=1e-3)


def test_without_camera_or_altitude_metric_fields_are_none() -> None:
    frame = _frame(10.0, 12.0)
    for kwargs in ({}, {"camera": CAM}, {"altitude_m": 3.0}):
        pose = estimate(frame, BOX, **kwargs)
        assert pose is not None
        assert pose.width_m is None and pose.center_m is None and pose.yaw_deg is None
        assert pose.width_px == pytest.approx(12.0, rel=0.03)


def test_debug_record_and_rgb_input() -> None:
    frame = _frame(60.0, 12.0)
    pose, dbg = estimate(frame, BOX, CAM, 3.0, return_debug=True)
    assert pose is not None
    for key in ("segments", "merged", "pair", "edges_raw", "crop_box", "width_range_px",
                "timings_ms"):
        assert key in dbg
    assert dbg["segments"].shape[1] == 4 and len(dbg["merged"]) >= 2
    assert set(dbg["timings_ms"]) == {"segments", "merge", "search", "refine", "projection"}
    x0, y0, x1, y1 = dbg["crop_box"]
    assert x0 <= BOX[0] and y0 <= BOX[1] and x1 >= BOX[2] and y1 >= BOX[3]
    rgb = np.repeat(((frame - frame.min()) // 2).astype(np.uint8)[..., None], 3, axis=2)
    assert estimate(rgb, BOX, CAM, 3.0).width_px == pytest.approx(pose.width_px, rel=0.02)


def test_nothing_found_is_none() -> None:
    blank = np.full(SHAPE, 1200, np.uint16)
    assert estimate(blank, BOX, CAM, 3.0) is None
    pose, dbg = estimate(blank, BOX, CAM, 3.0, return_debug=True)
    assert pose is None and dbg["segments"].shape == (0, 4)
    # a ledge much wider than the metric range allows at this altitude: not a ledge
    assert estimate(_frame(0.0, 14.0), BOX, CAM, 40.0) is None


def test_angle_prior_is_used() -> None:
    # two equally good strips crossing the box; the prior picks one
    img = np.maximum(draw_ledge(SHAPE, angle_deg=0.0, width_px=10.0, noise=0.0),
                     draw_ledge(SHAPE, angle_deg=90.0, width_px=10.0, noise=0.0))
    frame = (1000 + 300 * img).astype(np.uint16)
    a = estimate(frame, BOX, CAM, 3.0, prior_deg=88.0)
    b = estimate(frame, BOX, CAM, 3.0, prior_deg=2.0)
    assert abs((a.orientation_deg - 90 + 90) % 180 - 90) < 1.0
    assert abs((b.orientation_deg + 90) % 180 - 90) < 1.0


@pytest.mark.parametrize("kwargs, exc, word", [
    ({"frame": "x"}, TypeError, "frame"),
    ({"frame": np.zeros((5, 5, 2), np.uint8)}, ValueError, "frame"),
    ({"frame": np.zeros((0, 5), np.uint16)}, ValueError, "frame"),
    ({"frame": np.full(SHAPE, np.nan, np.float32)}, ValueError, "frame"),
    ({"frame": np.zeros(SHAPE, bool)}, TypeError, "frame"),
    ({"box": (1, 2, 3)}, ValueError, "box"),
    ({"box": (50, 50, 10, 10)}, ValueError, "box"),
    ({"box": "abcd"}, TypeError, "box"),
    ({"camera": "cam"}, TypeError, "camera"),
    ({"camera": Camera(300.0, 300.0, 10.0, 10.0, 20, 20)}, ValueError, "camera"),
    ({"altitude_m": -2.0}, ValueError, "altitude_m"),
    ({"altitude_m": "up"}, TypeError, "altitude_m"),
    ({"attitude_deg": (1.0, 2.0, 3.0)}, TypeError, "attitude_deg"),
    ({"prior_deg": "north"}, TypeError, "prior_deg"),
    ({"prior_deg": float("nan")}, ValueError, "prior_deg"),
    ({"config": {"d_gap_px": 3}}, TypeError, "config"),
])
def test_bad_inputs_name_the_argument(kwargs: dict, exc: type, word: str) -> None:
    args = {"frame": _frame(0.0, 12.0), "box": BOX, "camera": CAM, "altitude_m": 3.0}
    args.update(kwargs)
    with pytest.raises(exc, match=word):
        estimate(**args)


@pytest.mark.parametrize("fn", [paper_baseline, hough_baseline])
def test_baselines_on_a_clean_strip(fn) -> None:
    pose = fn(_frame(35.0, 14.0), BOX, CAM, 3.0)
    assert pose is not None
    assert abs((pose.orientation_deg - 35.0 + 90) % 180 - 90) < 1.0
    assert pose.width_m == pytest.approx(14.0 * 3.0 / 300.0, rel=0.15)
    assert fn(np.full(SHAPE, 1200, np.uint16), BOX, CAM, 3.0) is None


def test_public_names() -> None:
    for name in ("estimate", "detect_segments", "merge_segments", "find_ledge", "refine_edges",
                 "back_project", "GeometryConfig", "SegmentConfig", "MergeConfig",
                 "SearchConfig", "RefineConfig"):
        assert hasattr(lp.geometry, name) and name in lp.geometry.__all__
    assert isinstance(GeometryConfig().merge.d_gap_px, float)


def test_rendered_scene_smoke() -> None:
    thermal = pytest.importorskip("ledgepose.synth.thermal")
    sc = thermal.render_scene(7, negative=False)
    pose = estimate(sc.frame, sc.ledge.box, sc.camera, sc.altitude_m)
    assert pose is None or (0.0 <= pose.orientation_deg < 180.0 and pose.width_m > 0)


def test_a_refinement_that_collapses_an_edge_is_not_used(monkeypatch) -> None:
    """An edge fitted to nothing can shrink to a point (seen on a rendered frame without a
    ledge: NaN orientation and width); the unrefined pair is kept instead."""
    import sys

    import torch

    est_mod = sys.modules["ledgepose.geometry.estimate"]  # the name is also the function

    frame = _frame(30.0, 14.0)
    good = estimate(frame, BOX, CAM, 3.0, config=HAND)
    real = est_mod.refine_edges

    def collapsing(image, edges, cfg=None, return_details=False):
        ref, det = real(image, edges, cfg, return_details=True)
        ref = ref.clone()
        ref[1, 2:] = ref[1, :2]  # the second edge becomes a point
        return (ref, det) if return_details else ref

    monkeypatch.setattr(est_mod, "refine_edges", collapsing)
    pose, dbg = estimate(frame, BOX, CAM, 3.0, config=HAND, return_debug=True)
    assert np.isfinite([pose.orientation_deg, pose.width_px, pose.width_m]).all()
    assert abs((pose.orientation_deg - 30.0 + 90) % 180 - 90) < 1.0
    assert pose.width_px == pytest.approx(good.width_px, rel=0.1)
    e = torch.as_tensor(dbg["edges_raw"])
    assert bool((torch.hypot(e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]) > 10).all())


def test_a_refinement_that_turns_an_edge_is_not_used(monkeypatch) -> None:
    """A refined edge that turned by more than GeometryConfig.refine_max_turn_deg from its
    merged line (pulled by an occluder or a neighbouring band) leaves the pair unrefined;
    with the guard off (math.inf) the turned edge is used."""
    import math
    import sys
    from dataclasses import replace

    import torch

    est_mod = sys.modules["ledgepose.geometry.estimate"]  # the name is also the function
    frame = _frame(30.0, 14.0)
    real = est_mod.refine_edges

    def turning(image, edges, cfg=None, return_details=False):
        ref, det = real(image, edges, cfg, return_details=True)
        ref = ref.clone()
        mid = 0.5 * (ref[1, :2] + ref[1, 2:])
        c, s = math.cos(math.radians(3.0)), math.sin(math.radians(3.0))
        rot = torch.tensor([[c, -s], [s, c]], dtype=ref.dtype)
        ref[1] = torch.cat([(ref[1, :2] - mid) @ rot.T + mid, (ref[1, 2:] - mid) @ rot.T + mid])
        return (ref, det) if return_details else ref

    monkeypatch.setattr(est_mod, "refine_edges", turning)
    pose, dbg = estimate(frame, BOX, CAM, 3.0, config=HAND, return_debug=True)
    np.testing.assert_allclose(dbg["edges_crop"], dbg["pair"].edges)  # the search's edges
    assert abs((pose.orientation_deg - 30.0 + 90) % 180 - 90) < 1.0
    off = replace(HAND, refine_max_turn_deg=math.inf)
    pose2, dbg2 = estimate(frame, BOX, CAM, 3.0, config=off, return_debug=True)
    assert not np.allclose(dbg2["edges_crop"], dbg2["pair"].edges)
    assert abs((pose2.orientation_deg - 30.0 + 90) % 180 - 90) > 1.0  # half the 3 deg turn
    # a turn within the guard is kept: 3 deg passes a 5 deg guard
    pose3 = estimate(frame, BOX, CAM, 3.0, config=replace(HAND, refine_max_turn_deg=5.0))
    assert pose3.orientation_deg == pytest.approx(pose2.orientation_deg)


@pytest.mark.parametrize("bad", [0.0, -1.0, True, "1", None])
def test_refine_max_turn_deg_must_be_positive(bad) -> None:
    with pytest.raises(ValueError, match="refine_max_turn_deg"):
        GeometryConfig(refine_max_turn_deg=bad)


def test_undistorted_crop_stops_at_the_frame() -> None:
    """With a distorted camera the crop is resampled onto undistorted pixels; with
    ``crop_to_frame`` its margin stops at the undistorted frame's bounding box, so a box at
    the frame's edges is not searched in replicated border pixels. A box whose margin stays
    inside the frame gets the same crop either way, and the same pose."""
    from dataclasses import replace

    import cv2

    cam = Camera(fx=300.0, fy=300.0, cx=79.5, cy=59.5, width=160, height=120,
                 dist=(-0.08, 0.01, 0.0, 0.0, 0.0))
    frame = _frame(60.0, 12.0)
    cfg = GeometryConfig(crop_margin_frac=0.2, crop_margin_px=30.0, crop_to_frame=True)
    old = replace(cfg, crop_to_frame=False)  # the default
    whole = (-0.5, -0.5, 159.5, 119.5)
    _, dbg = estimate(frame, whole, cam, 3.0, config=cfg, return_debug=True)
    _, dbg_old = estimate(frame, whole, cam, 3.0, config=old, return_debug=True)
    h, w = dbg["crop_image"].shape
    h_old, w_old = dbg_old["crop_image"].shape
    assert w * h < 0.6 * w_old * h_old  # the old crop reached 36 px and more past the frame
    # the undistorted frame (barrel distortion: its corners pull out) fits in the crop
    corners = np.array([[-0.5, -0.5], [159.5, -0.5], [-0.5, 119.5], [159.5, 119.5]])
    und = cv2.undistortPoints(corners.reshape(-1, 1, 2), cam.K, np.asarray(cam.dist), None,
                              None, cam.K).reshape(-1, 2) - dbg["crop_origin"]
    assert (und >= -1.0).all() and (und[:, 0] <= w).all() and (und[:, 1] <= h).all()
    inner = (60.0, 45.0, 100.0, 75.0)  # margin 30 px: still inside the frame
    a, da = estimate(frame, inner, cam, 3.0, config=cfg, return_debug=True)
    b, db = estimate(frame, inner, cam, 3.0, config=old, return_debug=True)
    assert da["crop_image"].shape == db["crop_image"].shape
    assert (a is None) == (b is None) and (a is None or a == b)


def test_alternatives_are_measured_beside_the_pose() -> None:
    """``alternatives=3``: the pose is the one of ``alternatives=1`` (to rounding: the
    pairs are refined together); the search's next pairs are refined and back-projected
    into the debug dict, each a pose of its own pair (a parallel pipe beside the ledge
    gives other pairs to measure; every further pair counts with an infinite logit gap)."""
    frame = _frame(30.0, 12.0, pipes=((26.0, 10.0, 0.95),))
    one, d1 = estimate(frame, BOX, CAM, 3.0, return_debug=True)
    cfg = GeometryConfig(alternatives=3, search=SearchConfig(alternative_max_gap=np.inf))
    three, d3 = estimate(frame, BOX, CAM, 3.0, config=cfg, return_debug=True)
    assert one is not None and d1["alternatives"] == []
    np.testing.assert_allclose(three.edges, one.edges, atol=1e-9)
    assert three.width_m == pytest.approx(one.width_m, abs=1e-12)
    assert three.sigma_width_m == pytest.approx(one.sigma_width_m, rel=1e-9)
    np.testing.assert_allclose(d3["edges_raw"], d1["edges_raw"], atol=1e-9)
    alts = d3["alternatives"]
    assert len(alts) == 2
    indices = {d3["pair"].index, *(a["pair"].index for a in alts)}
    assert len(indices) == 3
    for a in alts:
        p = a["pose"]
        assert p.width_m > 0 and 0.0 <= p.orientation_deg < 180.0
        assert p.score == pytest.approx(a["pair"].score)
        assert a["edges_raw"].shape == (2, 4) and a["edges_crop"].shape == (2, 4)
        assert not np.allclose(a["edges_raw"], d3["edges_raw"])
    # the default gap keeps only pairs the ranker rates close to the best
    near, dn = estimate(frame, BOX, CAM, 3.0, config=GeometryConfig(alternatives=3),
                        return_debug=True)
    best = d3["pair"].candidates["score"][d3["pair"].candidates["chosen"]]
    close = [a["pair"].index for a in alts if best - a["pair"].candidates["score"][
        a["pair"].candidates["chosen"]] < SearchConfig().alternative_max_gap]
    assert [a["pair"].index for a in dn["alternatives"]] == close
    with pytest.raises(ValueError, match="alternatives"):
        GeometryConfig(alternatives=0)


def test_sigmas_are_the_fit_noise_scaled_plus_an_edge_offset() -> None:
    """The pose's sigmas: the edge fit's endpoint noise times ``sigma_endpoint_scale`` plus
    ``sigma_offset_px`` per edge; with 1 and 0 they are the fit's own (``fit_sigmas`` in the
    debug dict, which the pipeline's verifier reads), and the pose is the same."""
    frame = _frame(30.0, 12.0)
    pose, dbg = estimate(frame, BOX, CAM, 3.0, return_debug=True)
    raw_cfg = GeometryConfig(sigma_endpoint_scale=1.0, sigma_offset_px=0.0)
    raw, draw = estimate(frame, BOX, CAM, 3.0, config=raw_cfg, return_debug=True)
    assert raw.edges == pose.edges and raw.width_m == pose.width_m
    assert draw["fit_sigmas"] == pytest.approx((raw.sigma_orientation_deg, raw.sigma_width_m),
                                               rel=1e-12)
    assert dbg["fit_sigmas"] == pytest.approx(draw["fit_sigmas"], rel=1e-12)
    cfg = GeometryConfig()
    # orientation: a translated edge keeps its direction, so only the scale acts
    assert pose.sigma_orientation_deg == pytest.approx(
        cfg.sigma_endpoint_scale * raw.sigma_orientation_deg, rel=1e-6)
    # width: at nadir each edge's offset adds sqrt(2) * offset * h / f in quadrature
    mpp = 3.0 / CAM.fx
    expect = np.hypot(cfg.sigma_endpoint_scale * raw.sigma_width_m,
                      np.sqrt(2) * cfg.sigma_offset_px * mpp)
    assert pose.sigma_width_m == pytest.approx(expect, rel=0.02)
    assert dbg["endpoint_sigma_px"].shape == (2,)
    flat, dflat = estimate(frame, BOX, CAM, None, return_debug=True)
    assert flat.sigma_width_m is None and dflat["fit_sigmas"] is None


@pytest.mark.parametrize("name, bad", [
    ("sigma_endpoint_scale", 0.0), ("sigma_endpoint_scale", -1.0),
    ("sigma_endpoint_scale", float("nan")), ("sigma_offset_px", -0.1),
    ("sigma_offset_px", True), ("sigma_offset_px", "0.1")])
def test_sigma_settings_are_checked(name: str, bad) -> None:
    with pytest.raises(ValueError, match=name):
        GeometryConfig(**{name: bad})
    assert GeometryConfig(sigma_offset_px=0.0).sigma_offset_px == 0.0


def test_sigmas_cover_the_errors_of_right_poses_on_rendered_scenes() -> None:
    """Calibration, on rendered scenes of a seed the defaults were not fitted on (true box):
    the right poses' errors are about a sigma (median |error| / sigma 0.674 for a calibrated
    Gaussian). The edge fit's sigmas alone give 3.9 (width) and 1.89 (orientation) on
    these 80 scenes (3.4-3.7 and 1.55 on 500 of the bench's seeds 0 and 1); the calibrated
    ones 0.58 and 0.79."""
    from ledgepose.synth.thermal import render_scene, scene_seed

    zw, zo = [], []
    for i in range(80):
        sc = render_scene(scene_seed(8, i), negative=False)
        t = sc.ledge
        pose = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m)
        if pose is None:
            continue
        eo = (pose.orientation_deg - t.orientation_deg + 90.0) % 180.0 - 90.0
        ew = pose.width_m - t.width_m
        if abs(eo) < 2 and abs(ew) < 0.1 * t.width_m:
            zw.append(abs(ew) / pose.sigma_width_m)
            zo.append(abs(eo) / pose.sigma_orientation_deg)
    assert len(zw) >= 50
    assert 0.35 < np.median(zw) < 1.2
    assert 0.35 < np.median(zo) < 1.1
