from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from ledgepose.cli import main
from ledgepose.data import (
    read_labels,
    read_voc_xml,
    read_yolo_labels,
    write_voc_xml,
    write_yolo_labels,
)
from ledgepose.export import OnnxRunner, export_onnx, read_metadata


def test_yolo_round_trip(tmp_path):
    boxes = np.array([[10.0, 20.0, 110.0, 60.0], [0, 0, 382, 288]])
    write_yolo_labels(tmp_path / "a.txt", boxes, [0, 0], 382, 288)
    got, cls = read_yolo_labels(tmp_path / "a.txt", 382, 288)
    assert np.allclose(got, boxes, atol=1e-3) and cls.tolist() == [0, 0]
    write_yolo_labels(tmp_path / "neg.txt", [], [], 382, 288)
    assert read_yolo_labels(tmp_path / "neg.txt", 382, 288)[0].shape == (0, 4)


def test_voc_round_trip_and_layout(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "annotations").mkdir()
    boxes = np.array([[10.0, 20.0, 110.0, 60.0]])
    write_voc_xml(tmp_path / "annotations" / "f.xml", "f.png", boxes, ["ledge"], 382, 288)
    got, names, wh = read_voc_xml(tmp_path / "annotations" / "f.xml")
    assert np.allclose(got, boxes) and names == ["ledge"] and wh == (382, 288)
    b, c = read_labels(tmp_path / "images" / "f.png", 382, 288)
    assert np.allclose(b, boxes) and c.tolist() == [0]
    with pytest.raises(ValueError, match="unknown class names"):
        read_labels(tmp_path / "images" / "f.png", 382, 288, class_names=("roof",))
    assert read_labels(tmp_path / "images" / "none.png", 382, 288)[0].shape == (0, 4)


def test_bad_yolo_line(tmp_path):
    (tmp_path / "b.txt").write_text("0 0.5 0.5\n")
    with pytest.raises(ValueError, match=r"b.txt:1"):
        read_yolo_labels(tmp_path / "b.txt", 10, 10)


def test_export_parity_and_metadata(tmp_path):
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Conv2d(1, 4, 3, padding=1), torch.nn.BatchNorm2d(4),
                                torch.nn.LeakyReLU(0.1)).eval()
    path = export_onnx(model, tmp_path / "m.onnx", (1, 1, 32, 32), {"classes": ["ledge"]},
                       dynamic_hw=True)
    runner = OnnxRunner(path, threads=1)
    for shape in ((2, 1, 32, 32), (1, 1, 64, 96)):
        x = torch.rand(shape)
        np.testing.assert_allclose(runner(x)[0], model(x).detach().numpy(), rtol=1e-3, atol=1e-5)
    assert read_metadata(path) == {"classes": ["ledge"]}
    with pytest.raises(ValueError, match="not found"):
        OnnxRunner(tmp_path / "missing.onnx")


def test_cli_usage_errors(capsys):
    assert main([]) == 2
    assert main(["--help"]) == 0
    assert main(["frobnicate"]) == 2
    assert "unknown command" in capsys.readouterr().err
    assert main(["synth", "nothing"]) == 2


def test_console_script_installed():
    out = subprocess.run([sys.executable, "-m", "ledgepose.cli", "--help"], capture_output=True,
                         text=True, check=True)
    assert "ledgepose synth thermal" in out.stdout
