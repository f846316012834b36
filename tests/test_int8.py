"""Static INT8 quantisation (``ledgepose.export.quantize_int8``) and the detector's
``runtime="onnx-int8"``: a real onnxruntime QDQ model, calibrated, compared with float32."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from ledgepose.detector import (
    LedgeDetector,
    calibration_batches,
    cli_export,
    read_manifest,
    ship_int8,
    write_shipped_weights,
)
from ledgepose.export import OnnxRunner, export_onnx, quantize_int8, read_metadata
from ledgepose.train.det_metrics import box_iou_np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ledge_doubles import TINY_INPUT_HW, ship_tiny_detector  # noqa: E402

INPUT_HW = TINY_INPUT_HW


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """A tiny detector shipped into a temporary weights folder, with its INT8 model."""
    tmp = tmp_path_factory.mktemp("weights8")
    ship_tiny_detector(tmp)
    int8 = ship_int8("tiny", n=12, seed=3, out_dir=tmp)
    return tmp, int8


def _frames(n, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(2000, 2600, (48, 80)).astype(np.uint16) for _ in range(n)]


def test_quantized_graph_is_qdq_with_float_ends(shipped, tmp_path):
    tmp, int8 = shipped
    proto = onnx.load(str(int8))
    ops = [n.op_type for n in proto.graph.node]
    assert "QuantizeLinear" in ops and "DequantizeLinear" in ops
    assert "ConvInteger" not in ops  # static QDQ, not dynamic quantisation
    meta = read_metadata(int8)
    q = meta["quantization"]
    assert q["format"] == "QDQ" and q["calibration_inputs"] == 12
    assert meta["input_hw"] == list(INPUT_HW)  # the float model's metadata is kept
    # the first and the last convolution read float weights (no DequantizeLinear before them)
    producer = {o: n for n in proto.graph.node for o in n.output}
    convs = {n.name: n for n in proto.graph.node if n.op_type == "Conv"}
    assert set(q["float_nodes"]) <= set(convs) and len(q["float_nodes"]) == 2
    for name, node in convs.items():
        w = producer.get(node.input[1])
        dequantized = w is not None and w.op_type == "DequantizeLinear"
        assert dequantized == (name not in q["float_nodes"]), name


def test_int8_detections_match_float(shipped, tmp_path, monkeypatch):
    monkeypatch.setenv("LEDGEPOSE_CACHE", str(tmp_path))
    tmp, _ = shipped
    man = tmp / "manifest.json"
    fp = LedgeDetector.from_pretrained(runtime="onnx", manifest=man, score_threshold=0.3)
    q8 = LedgeDetector.from_pretrained(runtime="onnx-int8", manifest=man, score_threshold=0.3)
    assert q8.runtime == "onnx-int8" and q8._runner.path.name == "tiny.int8.onnx"
    x = np.concatenate(calibration_batches(fp, _frames(4, seed=5)))
    a, b = fp._runner(x), q8._runner(x)
    # scores agree to a few hundredths, boxes to a fraction of the 64x96 input
    assert np.abs(a[1] - b[1]).max() < 0.08
    assert np.median(np.abs(a[0] - b[0])) < 1.0
    for da, db in zip(fp.batch(_frames(3, seed=6)), q8.batch(_frames(3, seed=6)), strict=True):
        assert da and db
        assert box_iou_np([da[0].box], [db[0].box])[0, 0] > 0.8


def test_int8_sha256_and_missing_entry_errors(shipped, tmp_path):
    tmp, int8 = shipped
    man = read_manifest(tmp / "manifest.json")
    bad = tmp_path / "w"
    bad.mkdir()
    for f in ("tiny.pt", "best.pt"):
        (bad / f).write_bytes((tmp / f).read_bytes())
    data = bytearray(int8.read_bytes())
    data[len(data) // 2] ^= 0xFF
    (bad / int8.name).write_bytes(bytes(data))
    (bad / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(ValueError, match="sha256 mismatch") as err:
        LedgeDetector.from_pretrained(runtime="onnx-int8", manifest=bad / "manifest.json")
    assert int8.name in str(err.value)
    # no int8 sub-entry: a clear error naming the fix; re-shipping the weights drops it
    write_shipped_weights(bad / "best.pt", "tiny", {"epochs": 0}, {"ap50": 0.5}, out_dir=bad)
    assert "int8" not in read_manifest(bad / "manifest.json")["models"]["tiny"]
    with pytest.raises(ValueError, match="ships no INT8 model"):
        LedgeDetector.from_pretrained(runtime="onnx-int8", manifest=bad / "manifest.json")
    det = LedgeDetector.from_pretrained(runtime="torch", manifest=bad / "manifest.json")
    with pytest.raises(ValueError, match="needs onnx_path"):
        LedgeDetector(det.model, det.input_hw, runtime="onnx-int8")
    with pytest.raises(ValueError, match="runtime must be one of"):
        LedgeDetector(det.model, det.input_hw, runtime="int8")


def test_quantize_int8_bad_input(shipped, tmp_path):
    tmp, _ = shipped
    det = LedgeDetector.from_pretrained(runtime="torch", manifest=tmp / "manifest.json")
    src = det.export_onnx(tmp_path / "fp32.onnx")
    good = calibration_batches(det, _frames(2))
    with pytest.raises(ValueError, match="not found"):
        quantize_int8(tmp_path / "nope.onnx", tmp_path / "q.onnx", good)
    with pytest.raises(ValueError, match="at least one"):
        quantize_int8(src, tmp_path / "q.onnx", [])
    with pytest.raises(ValueError, match=r"calibration batch 1 has shape \(1, 1, 32, 32\)"):
        quantize_int8(src, tmp_path / "q.onnx", [good[0], np.zeros((1, 1, 32, 32), np.float32)])
    with pytest.raises(ValueError, match="keep_float"):
        quantize_int8(src, tmp_path / "q.onnx", good, keep_float=("middle",))
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="could not read"):
        quantize_int8(tmp_path / "junk.onnx", tmp_path / "q.onnx", good)
    assert not (tmp_path / "q.onnx").exists()  # nothing half-written


def test_quantize_int8_any_model(tmp_path):
    """The function is generic: a small conv + linear classifier, float vs int8."""
    torch.manual_seed(1)
    net = torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3, padding=1), torch.nn.ReLU(),
                              torch.nn.Conv2d(8, 8, 3, padding=1), torch.nn.ReLU(),
                              torch.nn.AdaptiveAvgPool2d(1), torch.nn.Flatten(),
                              torch.nn.Linear(8, 4)).eval()
    src = export_onnx(net, tmp_path / "n.onnx", (1, 3, 16, 16), metadata={"k": [1, 2]})
    rng = np.random.default_rng(0)
    calib = [rng.uniform(0, 1, (4, 3, 16, 16)).astype(np.float32) for _ in range(8)]
    dst = quantize_int8(src, tmp_path / "n8.onnx", calib, keep_float=())
    x = rng.uniform(0, 1, (5, 3, 16, 16)).astype(np.float32)
    ref = net(torch.from_numpy(x)).detach().numpy()
    got = OnnxRunner(dst, threads=1)(x)[0]
    assert np.abs(got - ref).max() < 0.05 * np.abs(ref).max() + 1e-3
    assert read_metadata(dst)["k"] == [1, 2]


def test_cli_export_int8(shipped, tmp_path):
    tmp, _ = shipped
    calib = tmp_path / "calib"
    calib.mkdir()
    for k, f in enumerate(_frames(3)):
        np.save(calib / f"f{k}.npy", f.astype(np.float32) / 10 - 100)  # degrees C
    (calib / "broken.png").write_bytes(b"")  # skipped with a message, not fatal
    out = tmp_path / "q.onnx"
    args = ["--onnx", str(out), "--weights", str(tmp / "best.pt"), "--int8"]
    assert cli_export(args + ["--calib", str(calib)]) == 0
    assert read_metadata(out)["quantization"]["calibration_inputs"] == 3
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli_export(args + ["--calib", str(empty)]) == 1
    with pytest.raises(SystemExit):
        cli_export(["--ship"])  # --ship needs --int8
    with pytest.raises(SystemExit):
        cli_export(["--int8"])  # no --onnx


def test_shipped_int8_agrees_with_float(tmp_path, monkeypatch):
    """The committed INT8 model of the shipped detector: loads (sha256), and finds the same
    ledges as the float model on rendered frames of bench seeds."""
    from ledgepose.synth.thermal import render_scene, scene_seed
    from ledgepose.weights import weights_dir

    man = read_manifest(weights_dir() / "manifest.json")
    entry = man["models"][man["default"]]
    if "int8" not in entry:
        pytest.skip("the shipped detector lists no INT8 model")
    assert entry["int8"]["weights_sha256"] == entry["sha256"]  # made from these weights
    monkeypatch.setenv("LEDGEPOSE_CACHE", str(tmp_path))
    fp = LedgeDetector.from_pretrained(runtime="onnx")
    q8 = LedgeDetector.from_pretrained(runtime="onnx-int8")
    same = 0
    for i in range(6):
        sc = render_scene(scene_seed(777, i), preset="optris-pi450-o53", negative=False)
        a, b = fp(sc.frame), q8(sc.frame)
        if a and b:
            same += box_iou_np([a[0].box], [b[0].box])[0, 0] > 0.9
        else:
            same += not a and not b
    assert same >= 5


def test_bench_detector_reports_int8(shipped, tmp_path, monkeypatch):
    """``ledgepose bench detector``'s run() with an INT8 detector: accuracy on the same
    frames and an interleaved latency row (a smoke test on 10 frames, not a measurement)."""
    from ledgepose.bench.detector import format_report, run

    monkeypatch.setenv("LEDGEPOSE_CACHE", str(tmp_path))
    tmp, _ = shipped
    man = tmp / "manifest.json"
    fp = LedgeDetector.from_pretrained(runtime="onnx", manifest=man)
    q8 = LedgeDetector.from_pretrained(runtime="onnx-int8", manifest=man)
    rep = run(fp, n=6, n_clutter=2, n_alt=2, reps=2, full_width=False, log=lambda s: None,
              int8=q8)
    assert set(rep["accuracy_int8"]) == set(rep["accuracy"])
    assert rep["accuracy_int8"]["source:main"]["n_frames"] == 6
    runtimes = [(r["runtime"], tuple(r["input_hw"])) for r in rep["latency"]]
    assert ("onnx-int8", INPUT_HW) in runtimes and len(runtimes) == 5  # int8: shipped size only
    assert all(r["end_to_end_ms"] >= r["end_to_end_best_ms"] > 0 for r in rep["latency"])
    text = format_report(rep)
    assert "int8 source:main" in text and "onnx-int8" in text
