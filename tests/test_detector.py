"""LedgeDetector: weights + manifest (sha256), torch vs onnxruntime parity, export metadata,
frame kinds and bad input."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from ledgepose.models.yolov2 import DecodedYOLOv2, YOLOv2, YOLOv2Config

from ledgepose.detector import (
    DetectorConfig,
    LedgeDetector,
    cli_export,
    load_weights,
    read_manifest,
    shipped_detector_config,
    write_shipped_weights,
)
from ledgepose.export import OPSET, OnnxRunner, export_onnx, read_metadata
from ledgepose.types import Detection

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ledge_doubles import TINY_INPUT_HW, ship_tiny_detector  # noqa: E402

INPUT_HW = TINY_INPUT_HW


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """A tiny random-weights detector shipped into a temporary weights folder."""
    tmp = tmp_path_factory.mktemp("weights")
    path, model = ship_tiny_detector(tmp)
    return tmp, path, model


def _frame(h=48, w=80, seed=0):
    return (np.random.default_rng(seed).uniform(2000, 2600, (h, w))).astype(np.uint16)


def test_manifest_entry(shipped):
    tmp, path, _ = shipped
    man = read_manifest(tmp / "manifest.json")
    entry = man["models"]["tiny"]
    assert man["default"] == "tiny" and entry["file"] == path.name
    assert entry["input_hw"] == list(INPUT_HW) and entry["classes"] == ["ledge"]
    assert len(entry["sha256"]) == 64 and len(entry["anchors"]) == 2


def test_reshipping_keeps_the_near_axis_rule_it_is_given(shipped, tmp_path):
    tmp, _, _ = shipped
    best = tmp / "best.pt"
    man_path = tmp_path / "manifest.json"
    write_shipped_weights(best, "tiny", {"epochs": 0}, {"ap50": 0.5}, out_dir=tmp_path,
                          score_threshold=0.4, axis_score_threshold=0.2, axis_window_deg=8.0,
                          notes={"axis_threshold_choice": "a test"})
    entry = read_manifest(man_path)["models"]["tiny"]
    assert entry["axis_threshold_choice"] == "a test"
    cfg = shipped_detector_config(manifest=man_path)
    assert (cfg.score_threshold, cfg.axis_score_threshold, cfg.axis_window_deg) == (0.4, 0.2,
                                                                                     8.0)
    det = LedgeDetector.from_pretrained(runtime="torch", manifest=man_path)
    assert det.config.axis_score_threshold == 0.2 and det.config.axis_window_deg == 8.0
    # without the rule: none listed, every box from score_threshold
    write_shipped_weights(best, "tiny", {"epochs": 0}, {"ap50": 0.5}, out_dir=tmp_path,
                          score_threshold=0.4)
    assert "axis_score_threshold" not in read_manifest(man_path)["models"]["tiny"]
    assert shipped_detector_config(manifest=man_path).axis_score_threshold is None
    # bad values and clashing notes: a clear error, the manifest as it was
    before = man_path.read_bytes()
    with pytest.raises(ValueError, match="axis_window_deg"):
        write_shipped_weights(best, "tiny", {}, {}, out_dir=tmp_path, axis_score_threshold=0.2,
                              axis_window_deg=60.0)
    with pytest.raises(ValueError, match="notes may not replace.*sha256"):
        write_shipped_weights(best, "tiny", {}, {}, out_dir=tmp_path, notes={"sha256": "x"})
    assert man_path.read_bytes() == before


@pytest.mark.parametrize("runtime", ["torch", "onnx"])
def test_from_pretrained_runs(shipped, runtime, tmp_path, monkeypatch):
    monkeypatch.setenv("LEDGEPOSE_CACHE", str(tmp_path))
    tmp, _, _ = shipped
    det = LedgeDetector.from_pretrained(runtime=runtime, manifest=tmp / "manifest.json",
                                        score_threshold=0.3)
    dets = det(_frame())
    assert dets and all(isinstance(d, Detection) for d in dets)
    scores = [d.score for d in dets]
    assert scores == sorted(scores, reverse=True) and min(scores) > 0.3
    for d in dets:
        x1, y1, x2, y2 = d.box
        assert -0.5 <= x1 <= x2 <= 79.5 and -0.5 <= y1 <= y2 <= 47.5
        assert 0.0 <= d.angle_deg < 180.0 and d.label == "ledge"


def test_torch_and_onnx_agree_on_detections(shipped, tmp_path, monkeypatch):
    monkeypatch.setenv("LEDGEPOSE_CACHE", str(tmp_path))
    tmp, _, _ = shipped
    man = tmp / "manifest.json"
    a = LedgeDetector.from_pretrained(runtime="torch", manifest=man)
    b = LedgeDetector.from_pretrained(runtime="onnx", manifest=man)
    frames = [_frame(seed=1), _frame(120, 160, seed=2).astype(np.float32) / 100]
    for da, db in zip(a.batch(frames), b.batch(frames), strict=True):
        assert len(da) == len(db)
        for x, y in zip(da, db, strict=True):
            np.testing.assert_allclose(x.box, y.box, rtol=1e-3, atol=1e-3)
            assert abs(x.score - y.score) < 1e-4


@pytest.mark.parametrize("hw", [(64, 96), (96, 160)])
def test_onnx_parity_after_decode(shipped, hw, tmp_path):
    _, _, model = shipped
    dec = DecodedYOLOv2(model.eval())
    path = export_onnx(dec, tmp_path / "m.onnx", (1, 1, *hw),
                       output_names=("boxes", "scores", "labels", "angles"))
    x = torch.rand(3, 1, *hw)  # batch 3: the batch axis is dynamic
    with torch.no_grad():
        ref = [t.numpy() for t in dec(x)]
    got = OnnxRunner(path, threads=1)(x)
    np.testing.assert_allclose(got[0], ref[0], rtol=1e-3, atol=1e-5)
    np.testing.assert_allclose(got[1], ref[1], rtol=1e-3, atol=1e-5)
    np.testing.assert_array_equal(got[2], ref[2])
    # angles live on a circle mod 180: compare the doubled-angle unit vectors
    for f in (np.sin, np.cos):
        np.testing.assert_allclose(f(np.radians(2 * got[3])), f(np.radians(2 * ref[3])),
                                   rtol=1e-3, atol=1e-4)


def test_cli_export_writes_metadata(shipped, tmp_path):
    tmp, path, _ = shipped
    out = tmp_path / "ledge.onnx"
    assert cli_export(["--onnx", str(out), "--weights", str(tmp / "best.pt")]) == 0
    meta = read_metadata(out)
    assert meta["input_hw"] == list(INPUT_HW) and meta["classes"] == ["ledge"]
    assert len(meta["anchors"]) == 2
    import onnx

    proto = onnx.load(str(out))
    assert proto.opset_import[0].version == OPSET
    assert proto.graph.input[0].type.tensor_type.shape.dim[0].dim_param  # dynamic batch
    assert cli_export(["--onnx", str(out), "--weights", str(tmp_path / "nope.pt")]) == 1


def test_tampered_weights_fail_sha256(shipped, tmp_path):
    tmp, path, _ = shipped
    bad = tmp_path / "w"
    bad.mkdir()
    man = read_manifest(tmp / "manifest.json")
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    (bad / path.name).write_bytes(bytes(data))
    (bad / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(ValueError, match="sha256") as err:
        LedgeDetector.from_pretrained(runtime="torch", manifest=bad / "manifest.json")
    assert str(bad / path.name) in str(err.value)


def test_missing_weights_and_manifest_errors(shipped, tmp_path):
    tmp, path, _ = shipped
    man = read_manifest(tmp / "manifest.json")
    (tmp_path / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(ValueError, match="not found") as err:
        LedgeDetector.from_pretrained(runtime="torch", manifest=tmp_path / "manifest.json")
    assert str(tmp_path / path.name) in str(err.value)
    with pytest.raises(ValueError, match="manifest not found"):
        read_manifest(tmp_path / "nothing.json")
    with pytest.raises(ValueError, match="unknown ledge detector 'other'"):
        LedgeDetector.from_pretrained("other", runtime="torch", manifest=tmp / "manifest.json")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.pt"):
        load_weights(tmp_path / "junk.pt")


def test_bad_frames_raise_clear_errors(shipped):
    tmp, _, _ = shipped
    det = LedgeDetector.from_pretrained(runtime="torch", manifest=tmp / "manifest.json")
    with pytest.raises(TypeError, match="dtype"):
        det(np.zeros((48, 80), bool))
    with pytest.raises(ValueError, match="shape"):
        det(np.zeros((2, 48, 80, 3), np.uint8))
    with pytest.raises(ValueError, match="empty"):
        det(np.zeros((0, 80), np.uint16))
    with pytest.raises(ValueError, match="finite"):
        det(np.full((48, 80), np.nan, np.float32))
    with pytest.raises(TypeError, match="numpy array"):
        det("frame.png")
    with pytest.raises(ValueError, match="runtime"):
        LedgeDetector(YOLOv2(YOLOv2Config(width=0.125)), INPUT_HW, runtime="tensorrt")
    assert det.batch([]) == []


def test_accepts_frame_kinds(shipped):
    tmp, _, _ = shipped
    det = LedgeDetector.from_pretrained(runtime="torch", manifest=tmp / "manifest.json",
                                        config=DetectorConfig(score_threshold=0.0))
    u16 = _frame()
    from ledgepose.io import palette

    idx = ((u16 - u16.min()) / (u16.max() - u16.min()) * 255).astype(np.uint8)
    kinds = [u16, (u16 // 16).astype(np.uint8), (u16.astype(np.float32) - 1000) / 10,
             palette("iron")[idx], torch.from_numpy(u16.astype(np.float32))]
    out = det.batch(kinds)
    assert len(out) == len(kinds) and all(len(d) > 0 for d in out)


def _shipped_manifest():
    from ledgepose.detector import MANIFEST, weights_dir

    path = weights_dir() / MANIFEST
    if not path.is_file():
        pytest.skip(f"no shipped ledge detector weights at {path}")
    return path


def test_shipped_weights_load_and_find_ledges(tmp_path, monkeypatch):
    from ledgepose.synth.thermal import render_scene, scene_seed
    from ledgepose.train.det_metrics import box_iou_np

    monkeypatch.setenv("LEDGEPOSE_CACHE", str(tmp_path))
    man = read_manifest(_shipped_manifest())
    entry = man["models"][man["default"]]
    assert entry["bytes"] < 20_000_000  # small enough to commit
    det = LedgeDetector.from_pretrained(runtime="onnx")
    hits, negatives_clean = 0, 0
    for i in range(6):  # bench seeds, never trained on
        sc = render_scene(scene_seed(777, i), preset="optris-pi450-o53", negative=i == 5)
        dets = det(sc.frame)
        if sc.ledge is None:
            negatives_clean += not dets
        elif dets and box_iou_np([dets[0].box], [sc.ledge.box])[0, 0] >= 0.5:
            hits += 1
    assert hits >= 4 and negatives_clean == 1


def _stub_outputs(det, scores, angles):
    """Make ``det``'s network return one box per score (network pixels, apart)."""
    n = len(scores)
    boxes = torch.tensor([[4.0 + 12 * k, 4.0, 12.0 + 12 * k, 20.0] for k in range(n)])[None]
    out = (boxes, torch.tensor([scores]), torch.zeros(1, n, dtype=torch.long),
           torch.tensor([angles]))
    det.raw_outputs = lambda x: out


def test_axis_threshold_keeps_near_axis_boxes(shipped):
    tmp, _, _ = shipped
    scores, angles = [0.9, 0.3, 0.3, 0.3, 0.1], [40.0, 3.0, 88.0, 30.0, 2.0]
    plain = LedgeDetector.from_pretrained(runtime="torch", manifest=tmp / "manifest.json",
                                          score_threshold=0.4)
    _stub_outputs(plain, scores, angles)
    assert [d.angle_deg for d in plain(_frame())] == pytest.approx([40.0])
    axis = LedgeDetector.from_pretrained(runtime="torch", manifest=tmp / "manifest.json",
                                         score_threshold=0.4, axis_score_threshold=0.25)
    _stub_outputs(axis, scores, angles)
    got = axis(_frame())
    # 3 and 88 deg lie within 10 deg of an axis; 30 deg does not; 0.1 is below both
    assert [d.angle_deg for d in got] == pytest.approx([40.0, 3.0, 88.0])
    assert [d.score for d in got] == pytest.approx([0.9, 0.3, 0.3])  # scores unchanged


def test_manifest_axis_threshold_is_the_default(shipped, tmp_path):
    from ledgepose.detector import shipped_detector_config

    tmp, path, _ = shipped
    man = read_manifest(tmp / "manifest.json")
    man["models"]["tiny"].update(axis_score_threshold=0.2, axis_window_deg=5.0)
    folder = tmp_path / "w"
    folder.mkdir()
    (folder / "manifest.json").write_text(json.dumps(man))
    (folder / path.name).write_bytes(path.read_bytes())
    det = LedgeDetector.from_pretrained(runtime="torch", manifest=folder / "manifest.json")
    assert (det.config.axis_score_threshold, det.config.axis_window_deg) == (0.2, 5.0)
    cfg = shipped_detector_config(manifest=folder / "manifest.json", threads=1)
    assert (cfg.axis_score_threshold, cfg.threads) == (0.2, 1)
    # an entry without the rule (the tiny one) keeps one threshold for every box
    assert LedgeDetector.from_pretrained(runtime="torch", manifest=tmp / "manifest.json"
                                         ).config.axis_score_threshold is None


@pytest.mark.parametrize("field, value", [("axis_score_threshold", 1.0),
                                          ("axis_score_threshold", -0.1),
                                          ("axis_score_threshold", "0.2"),
                                          ("axis_score_threshold", True),
                                          ("axis_window_deg", 0.0), ("axis_window_deg", 50.0),
                                          ("axis_window_deg", None)])
def test_axis_config_errors_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        DetectorConfig(**{field: value})


def test_kept_at_threshold_without_angles():
    from ledgepose.detector import kept_at_threshold

    cfg = DetectorConfig(score_threshold=0.4, axis_score_threshold=0.25)
    assert kept_at_threshold([0.5, 0.3], None, cfg).tolist() == [True, False]
    assert kept_at_threshold([0.5, 0.3], [np.nan, np.nan], cfg).tolist() == [True, False]
    assert kept_at_threshold([], [], cfg).shape == (0,)
