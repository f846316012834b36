"""The ledge box refiner: crop geometry, the untrained network keeps boxes, sample cutting,
a short training that tightens boxes, shipping into a manifest and loading it back, and the
pipeline running it between the detector and the geometry stage."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from ledgepose.models.ledge_refiner import (
    LedgeRefiner,
    LedgeRefinerConfig,
    crop_box,
    crop_region,
    from_crop,
    to_crop,
)

from ledgepose.data import write_yolo_labels
from ledgepose.train.ledge_refiner import (
    box_iou,
    build_samples,
    cli,
    jitter_boxes,
    random_boxes,
    ship_ledge_refiner,
)

CFG = LedgeRefinerConfig()


def test_crop_fractions_round_trip_and_region_covers_box():
    boxes = np.array([[10.2, 5.5, 200.7, 30.1], [-0.5, -0.5, 381.5, 40.0]])
    reg = crop_region(boxes, CFG)
    f = to_crop(boxes, reg)
    assert np.allclose(from_crop(f, reg), boxes)
    # the box sits inside its crop with the context on every side
    assert (f[:, :2] > 0).all() and (f[:, 2:] < 1).all()
    assert np.allclose(f[:, 0], 1 - f[:, 2], atol=0.02) and np.allclose(f[:, 1], 1 - f[:, 3],
                                                                       atol=0.05)


def test_crop_box_places_content_and_mask():
    frame = np.zeros((120, 160), np.float32)
    frame[50:70, 60:100] = 1.0  # a bright strip, pixels 60..99 x 50..69
    box = np.array([59.5, 49.5, 99.5, 69.5])
    reg = crop_region(box, CFG)[0]
    x = crop_box(frame, reg, CFG)
    assert x.shape == (2, 64, 64) and x.dtype == np.float32
    f = to_crop(box, reg)[0]
    cols = np.nonzero(x[0].max(0) > 0.5)[0] / 64
    rows = np.nonzero(x[0].max(1) > 0.5)[0] / 64
    assert abs(cols.min() - f[0]) < 2 / 64 and abs(cols.max() + 1 / 64 - f[2]) < 2 / 64
    assert abs(rows.min() - f[1]) < 2 / 64 and abs(rows.max() + 1 / 64 - f[3]) < 2 / 64
    assert x[1].min() == 1.0  # the whole crop lies inside the frame
    edge = crop_box(frame, crop_region(np.array([-0.5, 39.5, 60, 59.5]), CFG)[0], CFG)
    assert edge[1, :, 0].max() == 0.0 and edge[1, :, -1].min() == 1.0  # left of the frame


def test_untrained_refiner_keeps_boxes():
    net = LedgeRefiner()
    frame = np.random.default_rng(0).normal(size=(100, 140)).astype(np.float32)
    boxes = np.array([[10.0, 20.0, 90.0, 40.0], [-0.5, 0.0, 139.5, 99.5]])
    out, prob = net.refine(frame, boxes)
    assert np.allclose(out, boxes) and np.allclose(prob, 0.5)
    assert net.refine(frame, np.zeros((0, 4)))[0].shape == (0, 4)


def test_jitter_and_random_boxes_respect_the_frame():
    rng = np.random.default_rng(1)
    true = np.array([20.0, 30.0, 150.0, 50.0])
    j = jitter_boxes(true, 200, rng, 160, 120)
    assert (j[:, 0] >= -0.5).all() and (j[:, 2] <= 159.5).all() and (j[:, 3] <= 119.5).all()
    assert (j[:, 2] - j[:, 0] >= 4 - 1e-9).all()
    iou = box_iou(j, np.repeat(true[None], 200, 0))
    assert 0.3 < np.median(iou) < 0.95  # detector-like errors, not exact and not random
    r = random_boxes(20, rng, 160, 120, true[None])
    assert len(r) == 20 and box_iou(r, true[None]).max() < 0.2


def _write_folder(root: Path, n: int = 24) -> Path:
    """Frames with one bright horizontal strip each (rows and width vary), YOLO labels."""
    rng = np.random.default_rng(0)
    (root / "images").mkdir(parents=True)
    (root / "labels").mkdir()
    for i in range(n):
        img = rng.normal(2500, 15, (96, 128)).astype(np.uint16)
        y0, hgt = int(rng.integers(10, 60)), int(rng.integers(8, 24))
        img[y0:y0 + hgt, :] = 2900
        box = [(-0.5, y0 - 0.5, 127.5, y0 + hgt - 0.5)]
        cv2.imwrite(str(root / "images" / f"{i:03d}.png"), img)
        write_yolo_labels(root / "labels" / f"{i:03d}.txt", box, [0], 128, 96)
    return root


def test_build_samples_labels(tmp_path):
    s = build_samples(_write_folder(tmp_path / "d", 6), CFG, per_ledge=3, negatives=2,
                      progress=False)
    assert s["x"].dtype == np.uint8 and s["x"].shape[1:] == (2, 64, 64)
    assert int(s["is_ledge"].sum()) == 18 and len(s["x"]) >= 18 + 6
    pos = s["is_ledge"] > 0
    reg = crop_region(s["in_box"][pos], CFG)
    assert np.allclose(from_crop(s["true_frac"][pos], reg)[:, 1], s["true_box"][pos][:, 1])


def test_build_samples_takes_detector_boxes(tmp_path):
    """A detector box on the one labelled ledge learns that ledge; one elsewhere, 'no ledge'."""
    from ledgepose.types import Detection

    root = _write_folder(tmp_path / "d", 3)

    def detector(frame):
        rows = np.nonzero(frame.mean(1) > 2700)[0]
        hit = (4.0, rows.min() - 3.0, 120.0, rows.max() + 2.0)
        # the strips end above row 83: the second box misses every ledge
        return [Detection(box=hit, score=0.9, label="ledge"),
                Detection(box=(0.0, 88.0, 12.0, 95.0), score=0.5, label="ledge")]

    s = build_samples(root, CFG, per_ledge=2, negatives=0, progress=False, detector=detector)
    det = s["source"] == 2
    assert det.sum() == 6
    assert s["is_ledge"][det].tolist() == [1.0, 0.0] * 3
    hit = det & (s["is_ledge"] > 0)
    assert np.allclose(s["true_box"][hit], s["true_box"][(s["source"] == 0)][::2])


def test_training_tightens_boxes_and_ships(tmp_path):
    torch.manual_seed(0)
    data = _write_folder(tmp_path / "d", 48)
    out = tmp_path / "run"
    assert cli(["--data", str(data), "--val-data", str(data), "--out", str(out),
                "--epochs", "25", "--batch", "64", "--lr", "3e-3", "--threads", "1"]) == 0
    hist = json.loads((out / "history.json").read_text())
    best = max(h["iou_refined"] for h in hist)
    assert best > hist[0]["iou_in"] + 0.05, hist[-1]  # the refined boxes are tighter
    # ship into a copy of the weights folder and load it back through the manifest
    from ledgepose.detector import load_box_refiner
    from ledgepose.weights import weights_dir

    wdir = tmp_path / "weights"
    shutil.copytree(weights_dir(), wdir, ignore=shutil.ignore_patterns("*.pt", "*.onnx"))
    dst = ship_ledge_refiner(out / "best.pt", {"iou_refined": best}, {"command": "test"},
                             out_dir=wdir)
    man = json.loads((wdir / "manifest.json").read_text())
    sub = man["models"][man["default"]]["box_refiner"]
    assert sub["file"] == dst.name and sub["metrics"]["iou_refined"] == best
    net = load_box_refiner(manifest=wdir / "manifest.json")
    assert isinstance(net, LedgeRefiner)
    dst.write_bytes(dst.read_bytes()[:-10])  # a damaged file fails the sha256 check
    with pytest.raises(ValueError, match="sha256"):
        load_box_refiner(manifest=wdir / "manifest.json")


def test_cli_reports_a_missing_folder(tmp_path, capsys):
    assert cli(["--data", str(tmp_path / "nope"), "--val-data", str(tmp_path / "nope")]) == 1
    assert "not found" in capsys.readouterr().out


def test_pipeline_runs_the_refiner_between_detector_and_geometry():
    from ledgepose.pipeline import LedgePoseEstimator
    from ledgepose.synth.thermal import render_scene
    from ledgepose.types import Detection

    s = render_scene(7000, preset="optris-pi450-o53")
    box = tuple(float(v) for v in s.ledge.box)

    def det(frame):
        return [Detection(box, 0.9, "ledge", float(s.ledge.orientation_deg))]

    est = LedgePoseEstimator(det, box_refiner=LedgeRefiner())  # untrained: keeps the box
    pose, dbg = est(s.frame, camera=s.camera, altitude_m=s.altitude_m, return_debug=True)
    assert np.allclose(dbg.refined[0].box, box) and dbg.box_probability == [0.5]
    assert est.last_timings["box_refiner"] > 0.0
    plain = LedgePoseEstimator(det)(s.frame, camera=s.camera, altitude_m=s.altitude_m)
    assert (pose is None) == (plain is None)
    if pose is not None:
        assert pose.width_m == pytest.approx(plain.width_m)
    with pytest.raises(TypeError, match="box_refiner"):
        LedgePoseEstimator(det, box_refiner=object())
