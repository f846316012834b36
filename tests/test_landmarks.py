from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from ledgepose.models.landmark_net import LandmarkNet, LandmarkNetConfig, box_iou

import ledgepose as lp
from ledgepose.cli import main
from ledgepose.landmarks import LandmarkDetector, is_right, read_manifest, sha256_file
from ledgepose.synth.landmarks import LandmarkSceneConfig, render_scene


@pytest.fixture(scope="module")
def det():
    return LandmarkDetector.from_pretrained()


def test_manifest_sha256_matches_shipped_file():
    from ledgepose.landmarks import weights_dir

    data = read_manifest()
    entry = data["models"][data["default"]]
    path = weights_dir() / entry["file"]
    assert sha256_file(path) == entry["sha256"]
    assert entry["classes"] == list(lp.LANDMARK_CLASSES)
    assert path.stat().st_size < 8_000_000  # a few MB


def test_accuracy_rule_is_label_and_iou():
    box = (10.0, 10.0, 20.0, 20.0)
    # IoU of (10, 10, 20, 20) with (10, 10, 20, x2): 10 / (x2 - 10) for x2 >= 20
    assert is_right("h_shape", box, "h_shape", (10, 10, 20, 30))  # IoU 0.5 exactly
    assert not is_right("h_shape", box, "h_shape", (10, 10, 20, 30.5))
    assert is_right(1, box, "h_shape", box) and is_right("h_shape", box, 1, box)
    assert not is_right("t_shape", box, "h_shape", box) and not is_right(0, box, 1, box)
    for none in (None, -1, -2, "fake", "none", 5):
        assert not is_right(none, box, "h_shape", box) and not is_right("h_shape", box, none, box)
    assert not is_right("h_shape", None, "h_shape", box)


def test_public_api_name(det):
    assert lp.LandmarkDetector is LandmarkDetector
    assert isinstance(det.model, LandmarkNet)


@pytest.mark.parametrize("kind", lp.LANDMARK_CLASSES)
def test_detects_each_design_on_a_clear_scene(det, kind):
    cfg = LandmarkSceneConfig(brightness=50.0, distance_range_m=(1.5, 3.0), tilt_max_deg=5.0)
    hits = 0
    for seed in range(3):
        rgb, truth = render_scene(900 + seed, cfg, kind=kind)
        lm = det(rgb)
        if lm is None:
            continue
        iou = float(box_iou(torch.tensor(lm.box), torch.tensor(truth.box)))
        hits += lm.label == kind and iou >= 0.5
        assert lm.center_px == pytest.approx(((lm.box[0] + lm.box[2]) / 2,
                                              (lm.box[1] + lm.box[3]) / 2))
        assert set(lm.class_scores) == set(lp.LANDMARK_CLASSES)
        assert lm.score == pytest.approx(max(lm.class_scores.values()))
    assert hits >= 2


def test_box_is_in_input_pixels_at_any_size(det):
    rgb, truth = render_scene(11, LandmarkSceneConfig(brightness=50.0, tilt_max_deg=0.0,
                                                      distance_range_m=(1.5, 2.0)),
                              kind="h_shape")
    lm = det(rgb)
    assert lm is not None
    import cv2

    big = cv2.resize(rgb, (rgb.shape[1] * 2, rgb.shape[0] * 2), interpolation=cv2.INTER_LINEAR)
    lm2 = det(big)
    assert lm2 is not None and lm2.label == lm.label
    assert np.allclose(np.array(lm2.box) / 2, lm.box, atol=0.02 * rgb.shape[1])


def test_blank_frames_give_none(det):
    assert det(np.zeros((480, 640, 3), np.uint8)) is None
    assert det(np.full((240, 320, 3), 128, np.uint8)) is None


def test_batch_equals_single(det):
    frames = [render_scene(s, kind="t_shape")[0] for s in (21, 22)]
    for a, b in zip(det.batch(frames), [det(f) for f in frames], strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            # batch-size dependent kernels differ in the last bits only; the refiner's second
            # pass crops around the first pass's box, which carries such a difference on to
            # a few hundredths of a pixel (0.035 px of a 195 px box measured)
            assert a.label == b.label and np.allclose(a.box, b.box, atol=0.1)
            assert a.score == pytest.approx(b.score, abs=1e-3)
    assert det.batch([]) == []


def test_onnx_parity(det):
    onnx = LandmarkDetector.from_pretrained(runtime="onnx")
    frames = [render_scene(s)[0] for s in range(30, 34)]
    x = np.stack([det.preprocess(f) for f in frames])
    ref = det.raw(x).numpy()
    got = onnx.raw(x).numpy()
    np.testing.assert_allclose(got, ref, rtol=1e-3, atol=1e-4)
    for a, b in zip(det.batch(frames), onnx.batch(frames), strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            assert a.label == b.label and np.allclose(a.box, b.box, atol=0.05)


def test_cli_export(tmp_path):
    out = tmp_path / "lm.onnx"
    assert main(["export", "landmarks", "--onnx", str(out)]) == 0
    from ledgepose.export import read_metadata

    meta = read_metadata(out)
    assert meta["classes"] == list(lp.LANDMARK_CLASSES)
    assert meta["weights_sha256"] == read_manifest()["models"][read_manifest()["default"]][
        "sha256"]


@pytest.mark.parametrize("frame, exc, match", [
    (np.zeros((10, 10), np.uint8), ValueError, r"\(H, W, 3\)"),
    (np.zeros((10, 10, 4), np.uint8), ValueError, "shape"),
    (np.zeros((10, 10, 3), np.float32), TypeError, "uint8"),
    ("frame.png", TypeError, "str"),
    (np.zeros((0, 10, 3), np.uint8), ValueError, "empty"),
])
def test_bad_inputs(det, frame, exc, match):
    with pytest.raises(exc, match=match):
        det(frame)


def test_bad_runtime_and_threshold():
    net = LandmarkNet(LandmarkNetConfig(fc_features=16))
    with pytest.raises(ValueError, match="runtime"):
        LandmarkDetector(net, runtime="tflite")
    with pytest.raises(ValueError, match="score_threshold"):
        LandmarkDetector(net, score_threshold=2.0)


def _copy_manifest(tmp_path):
    from ledgepose.landmarks import weights_dir

    data = read_manifest()
    entry = data["models"][data["default"]]
    shutil.copy(weights_dir() / entry["file"], tmp_path / entry["file"])
    man = tmp_path / "landmarks_manifest.json"
    man.write_text(json.dumps(data))
    return man, tmp_path / entry["file"]


def test_corrupt_or_missing_weights_are_named(tmp_path):
    man, weights = _copy_manifest(tmp_path)
    assert LandmarkDetector.from_pretrained(manifest=man) is not None
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="corrupt"):
        LandmarkDetector.from_pretrained(manifest=man)
    weights.unlink()
    with pytest.raises(ValueError, match=str(weights.name)):
        LandmarkDetector.from_pretrained(manifest=man)
    with pytest.raises(ValueError, match="unknown landmark model"):
        LandmarkDetector.from_pretrained("nope", manifest=man)
    with pytest.raises(ValueError, match="manifest not found"):
        LandmarkDetector.from_pretrained(manifest=tmp_path / "missing.json")


@pytest.mark.parametrize("hw", [(480, 640), (416, 416), (720, 1280), (240, 320), (100, 150),
                                (449, 673)])
def test_resize_square_is_close_to_area_resampling(hw):
    import cv2

    from ledgepose.landmarks import resize_square

    rgb = render_scene(5, LandmarkSceneConfig(image_sizes_px=((hw[1], hw[0]),)))[0]
    out = resize_square(rgb, 224)
    assert out.shape == (224, 224, 3) and out.dtype == np.uint8
    interp = cv2.INTER_AREA if min(hw) > 224 else cv2.INTER_LINEAR
    ref = cv2.resize(rgb, (224, 224), interpolation=interp)
    diff = np.abs(out.astype(np.int16) - ref)
    assert diff.mean() < 3.0  # the same picture; exact where no shrinking happens
    if min(hw) <= 224:
        assert diff.max() == 0
    # an integer factor is exactly OpenCV's block mean
    big = cv2.resize(rgb, (448, 448), interpolation=cv2.INTER_LINEAR)
    np.testing.assert_array_equal(resize_square(big, 224),
                                  cv2.resize(big, (224, 224), interpolation=cv2.INTER_AREA))
