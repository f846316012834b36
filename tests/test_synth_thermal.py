"""Thermal scene renderer: truth by construction, determinism, label files, CLI, bad input."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from ledgepose.camera import Camera
from ledgepose.data import read_yolo_labels
from ledgepose.io import counts_to_celsius
from ledgepose.synth._thermal_optics import (
    distort_normalized,
    pixel_rays,
    sample_camera,
    undistort_pixels,
)
from ledgepose.synth.thermal import (
    FAMILIES,
    Scene,
    SceneConfig,
    cli,
    render_dataset,
    render_grid,
    render_scene,
    scene_seed,
)

# No noise, texture, distractors or edge wander: only the geometry shows.
CLEAN = dict(netd_k_range=(0.0, 0.0), fpn_column_k_range=(0.0, 0.0),
             vignetting_k_range=(0.0, 0.0), edge_roughness_m_range=(0.0, 0.0), chip_rate=0.0,
             gradient_k_std=0.0, dead_pixel_rate=0.0,
             occluder_rate=0.0, pipe_rate=0.0, roof_strip_rate=0.0, texture_gain=0.0,
             shadow_prob=0.0, gutter_prob=0.0, window_prob=0.0, road_prob=0.0,
             roof_drop_range_m=(0.05, 0.06),
             adc_range_c=(-20.0, 150.0))


def _edge_offsets(scene: Scene, edge: tuple[float, ...], n: int = 30) -> np.ndarray:
    """Signed distance (raw px) from the truth edge to the gradient peak, along the normal.

    The truth edge (undistorted px) is sampled, pushed through the true lens distortion, and
    the image gradient is searched along the local normal in the raw frame.
    """
    cam = scene.camera
    img = counts_to_celsius(scene.frame).astype(np.float32)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    t = np.linspace(0.15, 0.85, n)[:, None]
    und = np.array(edge[:2]) * (1 - t) + np.array(edge[2:]) * t
    eps = np.array(edge[2:]) - np.array(edge[:2])
    eps = 0.5 * eps / np.linalg.norm(eps)

    def raw(p: np.ndarray) -> np.ndarray:
        xy = (p - [cam.cx, cam.cy]) / [cam.fx, cam.fy]
        return distort_normalized(xy, cam.dist) * [cam.fx, cam.fy] + [cam.cx, cam.cy]

    p, d = raw(und), raw(und + eps) - raw(und - eps)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    nrm = np.stack([-d[:, 1], d[:, 0]], 1)
    offs = np.arange(-2.5, 2.5001, 0.02)
    out = []
    for pi, ni in zip(p, nrm, strict=True):
        pts = (pi + offs[:, None] * ni).astype(np.float32)
        g = [cv2.remap(c, pts[None, :, 0], pts[None, :, 1], cv2.INTER_CUBIC)[0] for c in (gx, gy)]
        out.append(offs[np.argmax(np.abs(g[0] * ni[0] + g[1] * ni[1]))])
    return np.array(out)


@pytest.mark.parametrize("distortion", [False, True])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_edges_match_rendered_gradient(seed: int, distortion: bool) -> None:
    cfg = SceneConfig(distortion=distortion, **CLEAN)
    scene = render_scene(seed, cfg, negative=False, preset="optris-pi450-o53",
                         width_m=0.3, altitude_m=4.0, camera_offset_m=0.0)
    assert scene.ledge is not None
    for edge in scene.ledge.edges:
        off = _edge_offsets(scene, edge)
        assert np.median(np.abs(off)) < 0.06, off


@pytest.mark.parametrize("offset_m", [2.0, -2.0])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_edges_match_rendered_gradient_with_wall_in_view(seed: int, offset_m: float) -> None:
    """Camera over the roof (the parapet's inner wall shows beside the top, ~20 px wide
    here) or outside the building (the facade shows): the truth edges stay at the top's
    own edges, not at the wall's foot (regression test for a suspected truth offset)."""
    clean = dict(CLEAN, roof_drop_range_m=(0.5, 0.6))
    cfg = SceneConfig(distortion=True, **clean)
    scene = render_scene(seed, cfg, negative=False, preset="optris-pi450-o53",
                         width_m=0.3, altitude_m=4.0, camera_offset_m=offset_m)
    assert scene.ledge is not None
    for edge in scene.ledge.edges:
        off = _edge_offsets(scene, edge)
        assert np.median(np.abs(off)) < 0.25, off


@pytest.mark.parametrize("seed", [1, 4])
def test_box_matches_rendered_strip(seed: int) -> None:
    cfg = SceneConfig(ledge_end_prob=0.0, **CLEAN)
    scene = render_scene(seed, cfg, negative=False, preset="optris-pi450-o80",
                         camera_offset_m=0.0, width_m=0.4, altitude_m=3.0)
    cam, led, p = scene.camera, scene.ledge, scene.params
    assert cam.has_distortion
    t = counts_to_celsius(scene.frame)
    # Each pixel is on the ground side or the roof side of the ledge's centre line (found
    # through the true lens); it is ledge where it is past the 50 % level towards the ledge.
    vv, uu = np.mgrid[0:cam.height, 0:cam.width]
    und = undistort_pixels(np.stack([uu.ravel(), vv.ravel()], 1).astype(float), cam)
    und = und * [cam.fx, cam.fy] + [cam.cx, cam.cy]
    (g1, g2), (r1, _) = np.reshape(led.edges[0], (2, 2)), np.reshape(led.edges[1], (2, 2))
    mid, d = (g1 + r1) / 2, (g2 - g1) / np.linalg.norm(g2 - g1)
    side = np.sign((und - mid) @ [-d[1], d[0]]) == np.sign((r1 - mid) @ [-d[1], d[0]])
    other = np.where(side, p["t_roof_c"], p["t_ground_c"]).reshape(t.shape)
    ledge = np.abs(t - p["t_ledge_c"]) < 0.5 * np.abs(other - p["t_ledge_c"])
    ys, xs = np.nonzero(ledge)
    x1, y1, x2, y2 = led.box
    # The box runs to the frame side (-0.5), the mask to the first pixel centre (0).
    assert abs(xs.min() - x1) < 1.0 and abs(xs.max() - x2) < 1.0
    assert abs(ys.min() - y1) < 1.0 and abs(ys.max() - y2) < 1.0


def test_truth_geometry_by_construction() -> None:
    scene = render_scene(5, negative=False, yaw_deg=30.0, width_m=0.25, altitude_m=5.0)
    cam, led = scene.camera, scene.ledge
    assert led is not None
    assert led.yaw_deg == pytest.approx(30.0)
    expect = math.degrees(math.atan2(cam.fy * math.sin(math.radians(30)),
                                     cam.fx * math.cos(math.radians(30)))) % 180
    assert led.orientation_deg == pytest.approx(expect, abs=1e-9)
    for u1, v1, u2, v2 in led.edges:
        assert math.degrees(math.atan2(v2 - v1, u2 - u1)) % 180 == pytest.approx(expect, abs=1e-6)
    # The two edges lie +-w/2 from the centre line on the plane Z = altitude.
    x, y, z = led.center_m
    assert z == pytest.approx(5.0)
    centre_px = np.array([cam.fx * x / z + cam.cx, cam.fy * y / z + cam.cy])
    e = np.array([cam.fx * math.cos(math.radians(30)), cam.fy * math.sin(math.radians(30))])
    e /= np.linalg.norm(e)
    rel = [centre_px - np.array(edge[:2]) for edge in led.edges]
    dist = [abs(e[0] * r[1] - e[1] * r[0]) for r in rel]
    assert dist == pytest.approx([led.width_px / 2] * 2, rel=1e-9)
    # The centre-line point is the one nearest the optical axis: perpendicular to the axis.
    assert abs(x * math.cos(math.radians(30)) + y * math.sin(math.radians(30))) < 1e-9


def test_box_contains_visible_strip() -> None:
    for seed in range(6):
        scene = render_scene(seed, negative=False)
        led, cam = scene.ledge, scene.camera
        x1, y1, x2, y2 = led.box
        assert -0.5 <= x1 < x2 <= cam.width - 0.5 and -0.5 <= y1 < y2 <= cam.height - 0.5
        pts = []
        for edge in led.edges:
            t = np.linspace(0, 1, 200)[:, None]
            und = np.array(edge[:2]) * (1 - t) + np.array(edge[2:]) * t
            xy = (und - [cam.cx, cam.cy]) / [cam.fx, cam.fy]
            pts.append(distort_normalized(xy, cam.dist) * [cam.fx, cam.fy] + [cam.cx, cam.cy])
        pts = np.concatenate(pts)
        lo, hi = pts.min(0), pts.max(0)
        assert (lo >= [x1 - 1e-3, y1 - 1e-3]).all() and (hi <= [x2 + 1e-3, y2 + 1e-3]).all()
        # Tight: the box reaches no farther than the edges plus the strip's own width.
        pad = led.width_px * 1.3 + 1.0
        assert (np.array([x1, y1]) >= lo - pad).all() and (np.array([x2, y2]) <= hi + pad).all()


def test_altitude_doubles_halves_width_px() -> None:
    a = render_scene(11, negative=False, altitude_m=3.0, width_m=0.3, yaw_deg=10.0)
    b = render_scene(11, negative=False, altitude_m=6.0, width_m=0.3, yaw_deg=10.0)
    assert a.camera == b.camera
    assert a.ledge.width_px / b.ledge.width_px == pytest.approx(2.0, rel=1e-9)
    assert a.ledge.width_m == b.ledge.width_m == pytest.approx(0.3)


def test_yaw_rotation_moves_orientation() -> None:
    a = render_scene(4, negative=False, yaw_deg=20.0)
    b = render_scene(4, negative=False, yaw_deg=80.0)
    assert a.ledge.yaw_deg == pytest.approx(20.0) and b.ledge.yaw_deg == pytest.approx(80.0)
    diff = (b.ledge.orientation_deg - a.ledge.orientation_deg) % 180
    assert 50 < diff < 70  # 60 deg on the plane, skewed a little by fx != fy


def test_deterministic_by_seed() -> None:
    a, b, c = render_scene(123), render_scene(123), render_scene(124)
    assert np.array_equal(a.frame, b.frame)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())
    assert not np.array_equal(a.frame, c.frame) or a.frame.shape != c.frame.shape


def test_negative_frames_have_no_ledge() -> None:
    for seed in range(4):
        scene = render_scene(seed, negative=True)
        assert scene.ledge is None and scene.to_dict()["ledge"] is None


@pytest.mark.parametrize("preset", Camera.presets())
def test_frame_format_per_preset(preset: str) -> None:
    scene = render_scene(7, preset=preset)
    cam = Camera.preset(preset)
    assert scene.frame.shape == (cam.height, cam.width) and scene.frame.dtype == np.uint16
    t = counts_to_celsius(scene.frame)
    assert -20 <= t.min() < t.max() <= 150  # dead pixels sit at the ends of the ADC span
    lo, hi = np.percentile(t, [1, 99])
    assert -10 < lo < hi < 90
    assert scene.camera.width == cam.width and scene.params["preset"] == preset


def test_to_dict_round_trip() -> None:
    scene = render_scene(9, negative=False)
    d = json.loads(json.dumps(scene.to_dict()))
    back = Scene.from_dict(d, frame=scene.frame)
    assert back.ledge == scene.ledge and back.camera == scene.camera
    assert json.dumps(back.to_dict()) == json.dumps(scene.to_dict())


def test_dataset_files_labels_and_rerender(tmp_path) -> None:
    cfg = SceneConfig(negative_fraction=0.4)
    out = render_dataset(tmp_path / "ds", 6, seed=3, config=cfg, progress=False)
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["n"] == 6 and meta["counts"]["positives"] + meta["counts"]["negatives"] == 6
    assert SceneConfig.from_dict(meta["config"]) == cfg
    for i in range(6):
        truth = json.loads((out / "truth" / f"{i:06d}.json").read_text())
        img = cv2.imread(str(out / "images" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert img.dtype == np.uint16
        boxes, classes = read_yolo_labels(out / "labels" / f"{i:06d}.txt", img.shape[1],
                                          img.shape[0])
        if truth["ledge"] is None:
            assert len(boxes) == 0
        else:
            assert classes.tolist() == [0]
            np.testing.assert_allclose(boxes[0], truth["ledge"]["box"], atol=2e-3 * img.shape[1])
    again = render_scene(scene_seed(3, 4), cfg)
    img = cv2.imread(str(out / "images" / "000004.png"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(again.frame, img)


def test_cli_writes_dataset(tmp_path) -> None:
    rc = cli(["--n", "3", "--out", str(tmp_path / "c"), "--seed", "2", "--quiet",
              "--preset", "flir-lepton-3.5", "--negatives", "0"])
    assert rc == 0
    meta = json.loads((tmp_path / "c" / "dataset.json").read_text())
    assert meta["counts"]["presets"] == {"flir-lepton-3.5": 3}
    assert meta["counts"]["negatives"] == 0
    assert cli(["--n", "1", "--out", str(tmp_path / "d"), "--negatives", "1.5"]) == 2


def test_family_hold_out() -> None:
    cfg = SceneConfig(families=("night",))
    assert {render_scene(s, cfg).family for s in range(4)} == {"night"}
    assert set(FAMILIES) >= {"concrete", "metal", "tiles", "gravel", "night"}


@pytest.mark.parametrize("kwargs, match", [
    ({"preset": "nope"}, "preset"), ({"family": "marble"}, "family"),
    ({"altitude_m": -1.0}, "altitude_m"), ({"width_m": 0.0}, "width_m"),
])
def test_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        render_scene(0, **kwargs)


@pytest.mark.parametrize("kwargs", [{"negative_fraction": 2.0}, {"presets": ("x",)},
                                    {"families": ()}, {"altitude_range_m": (0.0, 1.0)}])
def test_bad_config(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="SceneConfig"):
        SceneConfig(**kwargs)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ray_interpolation_is_exact_enough(seed: int) -> None:
    cam = sample_camera(np.random.default_rng(seed), "optris-pi450-o80", SceneConfig())
    assert cam.has_distortion
    rays = pixel_rays(cam)
    rng = np.random.default_rng(seed)
    uv = np.stack([rng.integers(0, cam.width, 500), rng.integers(0, cam.height, 500)], 1)
    direct = undistort_pixels(uv.astype(np.float64), cam)
    interp = np.stack([rays.x[uv[:, 1], uv[:, 0]], rays.y[uv[:, 1], uv[:, 0]]], 1)
    assert np.abs((interp - direct) * [cam.fx, cam.fy]).max() < 0.01


def test_distortion_matches_camera_model() -> None:
    cam = Camera(300.0, 310.0, 190.0, 143.0, 382, 288, (-0.2, 0.03, 1e-3, -5e-4, 0.0))
    uv = np.array([[10.0, 20.0], [191.0, 144.0], [370.0, 280.0]])
    xy = (uv - [cam.cx, cam.cy]) / [cam.fx, cam.fy]
    mine = distort_normalized(xy, cam.dist) * [cam.fx, cam.fy] + [cam.cx, cam.cy]
    np.testing.assert_allclose(mine, cam.distort_points(uv), atol=1e-6)


def test_render_grid_writes_png(tmp_path) -> None:
    path = render_grid(tmp_path / "g.png", n=2, cols=2)
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] >= 288 and img.shape[1] >= 4 * 382
