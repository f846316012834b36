from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import torch

import ledgepose as lp

DIST = (-0.25, 0.08, 0.001, -0.0015, -0.01)


@pytest.mark.parametrize("name", lp.Camera.presets())
def test_presets_match_lens_fov(name):
    from ledgepose.camera import PRESETS

    cam = lp.Camera.preset(name)
    w, h, hfov, vfov = PRESETS[name]
    assert (cam.width, cam.height) == (w, h)
    assert math.degrees(2 * math.atan((w / 2) / cam.fx)) == pytest.approx(hfov, abs=1e-9)
    assert math.degrees(2 * math.atan((h / 2) / cam.fy)) == pytest.approx(vfov, abs=1e-9)
    assert cam.cx == (w - 1) / 2 and not cam.has_distortion


def test_preset_names_from_design():
    assert set(lp.Camera.presets()) == {"optris-pi450-o29", "optris-pi450-o53",
                                        "optris-pi450-o80", "flir-lepton-3.5", "flir-boson-640"}
    with pytest.raises(ValueError, match="unknown camera preset 'nope'"):
        lp.Camera.preset("nope")


def test_undistort_matches_opencv():
    cam = lp.Camera(300.0, 302.0, 190.0, 141.0, 382, 288, dist=DIST)
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [381, 287], size=(200, 2))
    ours = cam.undistort_points(uv)
    # OpenCV's default stops after 5 iterations; compare with a converged run.
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, np.array(DIST), None, None, cam.K,
                              crit).reshape(-1, 2)
    assert np.abs(ours - ref).max() < 1e-3
    # distort is the inverse of undistort
    assert np.abs(cam.distort_points(ours) - uv).max() < 1e-3


def test_project_unproject_round_trip_and_opencv():
    cam = lp.Camera(300.0, 302.0, 190.0, 141.0, 382, 288, dist=DIST)
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(-1, 1, (50, 2)), rng.uniform(2, 6, 50)]
    uv = cam.project(pts)
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, np.array(DIST))
    assert np.abs(uv - ref.reshape(-1, 2)).max() < 1e-6
    back = cam.unproject(uv, pts[:, 2])
    assert np.abs(back - pts).max() < 1e-3


def test_torch_points_stay_tensors_and_differentiable():
    cam = lp.Camera(300.0, 300.0, 190.0, 141.0, 382, 288, dist=DIST)
    uv = torch.tensor([[20.0, 30.0], [200.0, 100.0]], dtype=torch.float64, requires_grad=True)
    out = cam.undistort_points(uv)
    assert isinstance(out, torch.Tensor)
    out.sum().backward()
    assert torch.isfinite(uv.grad).all() and (uv.grad.abs() > 0).any()


def test_scaled_keeps_fov():
    cam = lp.Camera.preset("optris-pi450-o53")
    half = cam.scaled(191, 144)
    assert half.fx == pytest.approx(cam.fx / 2)
    assert half.cx == pytest.approx(95.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"fx": -1.0}, "fx"), ({"fy": float("nan")}, "fy"), ({"width": 0}, "width"),
    ({"dist": (0.1, 0.2)}, "dist"),
])
def test_bad_camera_values(kwargs, match):
    base = {"fx": 300.0, "fy": 300.0, "cx": 190.0, "cy": 140.0, "width": 382, "height": 288}
    with pytest.raises(ValueError, match=match):
        lp.Camera(**{**base, **kwargs})


def test_bad_points_shape():
    cam = lp.Camera.preset("flir-lepton-3.5")
    with pytest.raises(ValueError, match=r"shape \(N, 2\)"):
        cam.undistort_points(np.zeros((3, 3)))


def _write_yaml(path, K, dist, w, h):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", w)
    fs.write("image_height", h)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", np.array(dist).reshape(1, -1))
    fs.release()


def test_from_file_yaml_and_json(tmp_path):
    K = np.array([[310.0, 0, 188.0], [0, 311.0, 145.0], [0, 0, 1]])
    _write_yaml(tmp_path / "calib.yaml", K, DIST, 382, 288)
    cam = lp.Camera.from_file(tmp_path / "calib.yaml")
    assert np.allclose(cam.K, K) and np.allclose(cam.dist, DIST)
    assert (cam.width, cam.height) == (382, 288)
    (tmp_path / "calib.json").write_text(json.dumps({
        "camera_matrix": {"rows": 3, "cols": 3, "data": K.ravel().tolist()},
        "distortion_coefficients": list(DIST), "image_width": 382, "image_height": 288}))
    assert lp.Camera.from_file(tmp_path / "calib.json") == cam


@pytest.mark.parametrize("content, match", [
    ("{not json", "not valid JSON"),
    (json.dumps({"image_width": 10, "image_height": 10}), "no camera_matrix"),
    (json.dumps({"camera_matrix": [[1, 0], [0, 1]], "image_width": 10, "image_height": 10}),
     "3x3"),
    (json.dumps({"camera_matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}), "no image_width"),
])
def test_bad_calibration_files(tmp_path, content, match):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=match):
        lp.Camera.from_file(path)


def test_missing_and_garbage_calibration(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        lp.Camera.from_file(tmp_path / "nope.yaml")
    (tmp_path / "junk.yaml").write_bytes(b"\x00\x01garbage: [")
    with pytest.raises(ValueError, match="junk.yaml"):
        lp.Camera.from_file(tmp_path / "junk.yaml")
