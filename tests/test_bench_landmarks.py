from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from ledgepose.models.landmark_net import PAPER_CONFIG, LandmarkNet

import ledgepose.weights
from ledgepose.bench.landmarks import LEVELS, make_scenes, time_processes
from ledgepose.cli import main


def test_scenes_cover_every_level_and_kind():
    frames, truths = make_scenes(5, 3, seed=7, n_empty=2)
    assert len(frames) == len(truths) == 5 * len(LEVELS) + 3 + 2
    kinds = [t.kind for t in truths]
    assert kinds[-5:] == ["fake"] * 3 + ["none"] * 2
    assert all(t.box is None for t in truths[-2:])
    for i, level in enumerate(LEVELS):
        block = truths[5 * i:5 * i + 5]
        assert {round(t.brightness) for t in block} == {level}
        assert len({t.kind for t in block}) == 5


def test_bench_landmarks_command(tmp_path, capsys):
    out = tmp_path / "bench.json"
    rc = main(["bench", "landmarks", "--n-per-level", "1", "--n-fake", "2", "--n-time", "3",
               "--n-stream", "3", "--n-empty", "2", "--threads", "1", "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    result = json.loads(out.read_text())
    rows = result["models"]
    assert len(rows) == 3 and "paper FC-4096" in rows
    refined = next(r for r in rows.values() if r.get("refiner"))
    for key in ("accuracy", "mean_iou", "worst_brightness_accuracy", "fake_as_circles_rate",
                "fake_rejected_rate", "empty_accepted_rate", "confusion"):
        assert key in refined
    assert refined["empty_frames"] == 2 and refined["empty_accepted_rate"] in (0, 0.5, 1)
    assert refined["frames"] == len(LEVELS)
    assert 0 <= refined["accuracy"] <= 1
    assert sum(map(sum, refined["confusion"])) == len(LEVELS)
    for t in (refined["torch"], refined["onnxruntime"], refined["onnxruntime_fake_frame"]):
        assert t["ms_min"] <= t["ms_median"] <= t["ms_p99"] and t["fps"] > 0
    for r in rows.values():
        b = r["onnxruntime_batched"]
        assert b["frames"] == 3 and b["batch"] == 32 and 0 < b["fps_median"] <= b["fps_best"]
    shipped = [r for name, r in rows.items() if name != "paper FC-4096"]
    for r in shipped:  # two processes of one thread each, the same answers as one process
        m = r["onnxruntime_processes"]
        assert m["processes"] == 2 and m["threads"] == 1 and m["frames"] == 3
        assert m["same_detections"] and m["mismatches"] == 0
        assert 0 < m["fps_median"] <= m["fps_best"]
    assert "onnxruntime_processes" not in rows["paper FC-4096"]
    assert "(P = 2)" in text and "DIFFERENT" not in text
    assert not rows["paper FC-4096"]["trained"]  # no checkpoint given: size and speed only
    assert "| model |" in text and "fake frame" in text and "not trained" in text
    assert "batches of 32" in text and "empty accepted" in text
    assert main(["bench", "landmarks", "--n-empty", "-1"]) == 2  # a usage error
    assert refined["tile_fraction"] == pytest.approx(0.6) and "four tiles" in text


def test_time_processes_names_a_failing_process():
    """A process whose frames are bad reports its error; the parent raises it, not hangs."""
    frames = [np.zeros((48, 64, 3), np.uint8), np.zeros((48, 64, 3), np.float32)]
    with pytest.raises(RuntimeError, match="bench process 1 failed: TypeError.*uint8"):
        time_processes(frames, processes=2, rounds=1)
    with pytest.raises(ValueError, match="processes"):
        time_processes(frames, processes=0)


def test_bench_landmarks_names_a_bad_paper_checkpoint(tmp_path, capsys):
    """A wrong --paper-checkpoint is an error naming it, not a row of random weights."""
    missing = tmp_path / "nope.pt"
    argv = ["bench", "landmarks", "--n-per-level", "1", "--n-fake", "0", "--n-empty", "0",
            "--n-time", "1", "--n-stream", "1", "--processes", "0", "--threads", "1"]
    assert main(argv + ["--paper-checkpoint", str(missing)]) == 2
    assert f"no such file {missing}" in capsys.readouterr().err
    # a file of the shipped FC-128 network is not an FC-4096 checkpoint
    shipped = Path(ledgepose.weights.weights_dir()) / "landmark_net_fc128.pt"
    assert main(argv + ["--paper-checkpoint", str(shipped)]) == 2
    err = capsys.readouterr().err
    assert "is not a checkpoint of the paper's FC-4096 network: its fc1.weight is of shape" in err


def test_bench_landmarks_scores_a_paper_checkpoint_behind_the_refiner(tmp_path, capsys):
    """A paper checkpoint is scored alone and behind the shipped refiner, with progress."""
    torch.manual_seed(0)
    ckpt = tmp_path / "best.pt"
    torch.save({"model": LandmarkNet(PAPER_CONFIG).state_dict(), "epoch": 3,
                "metrics": {"accuracy": 0.5}}, ckpt)
    rc = main(["bench", "landmarks", "--n-per-level", "1", "--n-fake", "1", "--n-empty", "1",
               "--n-time", "2", "--n-stream", "2", "--processes", "0", "--threads", "1",
               "--paper-checkpoint", str(ckpt), "--json", str(tmp_path / "b.json")])
    assert rc == 0
    out, err = capsys.readouterr()
    assert "rendering scenes" in err and "scoring paper FC-4096 + refiner" in err
    rows = json.loads((tmp_path / "b.json").read_text())["models"]
    paper, cascade = rows["paper FC-4096"], rows["paper FC-4096 + refiner"]
    assert paper["trained"] and paper["training"] == {"epoch": 3, "val": {"accuracy": 0.5}}
    assert cascade["refiner"] and cascade["frames"] == paper["frames"] == len(LEVELS)
    shipped = next(r for name, r in rows.items() if name.startswith("shipped") and r["refiner"])
    assert cascade["parameters"] - paper["parameters"] == \
        shipped["parameters"] - rows["shipped (landmark_net_fc128)"]["parameters"]
    for key in ("refiner_threshold", "tile_fraction", "tile_threshold", "refiner_passes"):
        assert cascade[key] == shipped[key]
    assert "| paper FC-4096 + refiner |" in out and "not trained" not in out
