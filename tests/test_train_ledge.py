"""``ledgepose train ledge``: YOLO and VOC folders, checkpoints, --resume, plot, metrics, and
an unchanged run under torchrun (DDP, gloo) with two CPU processes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from ledgepose.data import write_voc_xml, write_yolo_labels
from ledgepose.train.det_metrics import average_precision, detection_metrics
from ledgepose.train.ledge import cli, lr_factor, multiscale_sizes
from ledgepose.train.ledge_data import load_folder, split_set

TINY = ["--epochs", "1", "--batch", "4", "--input", "64x96", "--warmup", "2", "--bf16", "off",
        "--threads", "1", "--no-progress", "--val-frac", "0.25"]


def _write_folder(root: Path, n: int = 8, voc: bool = False) -> Path:
    """Synthetic labelled frames: a bright strip on a noisy background (uint16 PNG)."""
    rng = np.random.default_rng(0)
    (root / "images").mkdir(parents=True)
    (root / ("annotations" if voc else "labels")).mkdir()
    for i in range(n):
        img = rng.normal(2500, 20, (60, 90)).astype(np.uint16)
        x0 = 10 + 7 * i
        img[5:55, x0:x0 + 6] = 2900
        box = [(x0 - 0.5, 4.5, x0 + 5.5, 54.5)] if i % 4 != 3 else []
        if box == []:
            img[5:55, x0:x0 + 6] = 2500
        cv2.imwrite(str(root / "images" / f"{i:03d}.png"), img)
        if voc:
            write_voc_xml(root / "annotations" / f"{i:03d}.xml", f"{i:03d}.png", box,
                          ["ledge"] * len(box), 90, 60)
        else:
            write_yolo_labels(root / "labels" / f"{i:03d}.txt", box, [0] * len(box), 90, 60)
    return root


@pytest.mark.parametrize("voc", [False, True])
def test_load_folder_reads_labels(tmp_path, voc):
    from ledgepose.preprocess import PreprocessConfig

    ds = load_folder(_write_folder(tmp_path / "d", voc=voc), PreprocessConfig(input_hw=(64, 96)))
    assert ds.images.shape == (8, 1, 64, 96) and ds.images.dtype == torch.uint8
    valid = ds.targets[..., 0] >= 0
    assert int(valid.sum()) == 6  # two negatives
    assert torch.isnan(ds.targets[valid][:, 5]).all()  # no truth JSON: angle unknown
    tr, va = split_set(ds, 0.25, seed=0)
    assert len(tr) + len(va) == 8 and len(va) == 2


def test_cli_trains_checkpoints_and_resumes(tmp_path):
    data = _write_folder(tmp_path / "d")
    out = tmp_path / "run"
    assert cli(["--data", str(data), "--out", str(out), *TINY]) == 0
    for name in ("best.pt", "last.ckpt", "training.png", "history.json", "config.json"):
        assert (out / name).is_file(), name
    hist = json.loads((out / "history.json").read_text())
    assert len(hist) == 1 and {"loss", "ap50", "recall", "img_s"} <= set(hist[0])
    payload = torch.load(out / "best.pt", weights_only=True)
    assert payload["input_hw"] == [64, 96] and len(payload["model"]["anchors"]) == 5
    resume = [a if a != "1" else "2" for a in TINY]
    assert cli(["--data", str(data), "--out", str(out), *resume, "--resume"]) == 0
    hist = json.loads((out / "history.json").read_text())
    assert [h["epoch"] for h in hist] == [1, 2] and hist[1]["seen"] > hist[0]["seen"]


def test_time_budget_spent_in_validation_adds_no_empty_epoch(tmp_path, monkeypatch, capsys):
    """The budget runs out while epoch 1 is validated: epoch 2 takes no step, so it is not
    validated, recorded or checkpointed (it used to be logged as ``loss=nan img_s=0``)."""
    import ledgepose.train.ledge as tl

    real_end = tl._end_epoch

    def slow_validation(ctx, epoch, loss, img_s):
        real_end(ctx, epoch, loss, img_s)
        ctx["state"]["elapsed_s"] += 3600.0  # as if validating took an hour

    monkeypatch.setattr(tl, "_end_epoch", slow_validation)
    data = _write_folder(tmp_path / "d")
    out = tmp_path / "run"
    args = [a if a != "1" else "3" for a in TINY]  # --epochs 3
    assert cli(["--data", str(data), "--out", str(out), *args, "--max-minutes", "30"]) == 0
    hist = json.loads((out / "history.json").read_text())
    assert [h["epoch"] for h in hist] == [1] and np.isfinite(hist[0]["loss"])
    assert "time budget of 30.0 min reached after epoch 1" in capsys.readouterr().out
    assert torch.load(out / "last.ckpt", weights_only=True)["state"]["epoch"] == 1


def test_cache_is_reused_only_for_its_own_frames(tmp_path, capsys):
    data, other = _write_folder(tmp_path / "d"), _write_folder(tmp_path / "e", n=4)
    cache = tmp_path / "frames.pt"
    run = ["--out", str(tmp_path / "run"), "--cache", str(cache), *TINY]
    assert cli(["--data", str(data), *run]) == 0 and cache.is_file()
    assert cli(["--data", str(data), *run]) == 0  # same folder and size: loaded from the cache
    capsys.readouterr()
    assert cli(["--data", str(other), *run]) == 2
    msg = capsys.readouterr().out
    assert f"--cache {cache} holds folder {data.resolve()} at 64x96" in msg
    assert f"not folder {other.resolve()} at 64x96" in msg
    small = [a if a != "64x96" else "32x64" for a in run]
    assert cli(["--data", str(data), *small]) == 2
    assert "at 32x64: delete it or name another file" in capsys.readouterr().out
    d = torch.load(cache, weights_only=True)
    del d["source"]  # a cache from before the check
    torch.save(d, cache)
    assert cli(["--data", str(data), *run]) == 2
    assert "holds frames of unknown origin" in capsys.readouterr().out


def test_cli_usage_errors(tmp_path):
    assert cli(["--data", str(tmp_path / "missing"), "--out", str(tmp_path / "o"), *TINY]) == 2
    data = _write_folder(tmp_path / "d")
    assert cli(["--data", str(data), "--out", str(tmp_path / "o"), *TINY, "--resume"]) == 2
    with pytest.raises(SystemExit):
        cli(["--data", str(data), "--input", "100x96"])


@pytest.mark.slow
def test_torchrun_ddp_two_processes(tmp_path):
    torchrun = Path(sys.executable).with_name("torchrun")
    if not torchrun.exists():
        pytest.skip("torchrun not installed")
    data = _write_folder(tmp_path / "d")
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [str(torchrun), "--standalone", "--nproc_per_node", "2", "-m", "ledgepose.cli",
           "train", "ledge", "--data", str(data), "--out", str(out), *TINY]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    hist = json.loads((out / "history.json").read_text())
    # 6 training frames sharded over 2 ranks: one step of 3 frames per rank, 6 seen in all
    assert len(hist) == 1 and hist[0]["seen"] == 6
    assert (out / "best.pt").is_file()
    shutil.rmtree(out)


def test_schedule_and_sizes():
    assert lr_factor(0.0, 0, 10, 0.05) == pytest.approx(0.1)
    assert lr_factor(0.0, 10, 10, 0.05) == pytest.approx(1.0)
    assert lr_factor(1.0, 1000, 10, 0.05) == pytest.approx(0.05)
    sizes = multiscale_sizes((288, 384), (0.78, 1.0, 1.22))
    assert all(h % 32 == 0 and w % 32 == 0 for h, w in sizes) and (288, 384) in sizes


def test_ap_by_hand():
    # 3 truths; detections by score: TP, FP, TP -> precision envelope 1, 2/3
    assert average_precision(np.array([0.9, 0.8, 0.7]), np.array([1, 0, 1]), 3) == \
        pytest.approx(1 / 3 * 1.0 + 1 / 3 * 2 / 3)
    m = detection_metrics(
        [{"boxes": np.array([[0, 0, 10, 10.0]]), "scores": np.array([0.9]),
          "angles": np.array([10.0])},
         {"boxes": np.array([[0, 0, 5, 5.0]]), "scores": np.array([0.6]),
          "angles": np.array([0.0])}],
        [np.array([[0, 0, 10, 11.0]]), np.zeros((0, 4))], [np.array([178.0]), np.zeros(0)])
    assert m["ap50"] == 1.0 and m["recall"] == 1.0 and m["fp_per_negative"] == 1.0
    assert m["angle_err_median_deg"] == pytest.approx(12.0)


def test_cli_init_fine_tunes_from_weights(tmp_path):
    data = _write_folder(tmp_path / "d")
    assert cli(["--data", str(data), "--out", str(tmp_path / "a"), *TINY]) == 0
    init = torch.load(tmp_path / "a" / "best.pt", weights_only=True)
    init["model"]["anchors"] = [[w * 1.25, h * 0.8] for w, h in init["model"]["anchors"]]
    key = "backbone.stage4.0.0.weight"  # the first convolution of the backbone
    init["state_dict"][key] = init["state_dict"][key] + 0.5
    torch.save(init, tmp_path / "init.pt")
    out = tmp_path / "b"
    assert cli(["--data", str(data), "--out", str(out), *TINY, "--lr", "0",
                "--init", str(tmp_path / "init.pt")]) == 0
    tuned = torch.load(out / "best.pt", weights_only=True)
    assert np.allclose(tuned["model"]["anchors"], init["model"]["anchors"])
    # lr 0: the convolution weights stay the init's (the EMA of an unchanged tensor)
    assert torch.allclose(tuned["state_dict"][key], init["state_dict"][key], atol=1e-6)


@pytest.mark.parametrize("flag, rescore", [([], True), (["--no-rescore"], False)])
def test_cli_objectness_target(tmp_path, flag, rescore):
    data = _write_folder(tmp_path / "d")
    assert cli(["--data", str(data), "--out", str(tmp_path / "a"), *TINY, *flag]) == 0
    assert json.loads((tmp_path / "a" / "config.json").read_text())["loss"]["rescore"] is rescore


def test_cli_init_errors(tmp_path):
    data = _write_folder(tmp_path / "d")
    assert cli(["--data", str(data), "--out", str(tmp_path / "a"), *TINY]) == 0
    best = tmp_path / "a" / "best.pt"
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    for args in (["--init", str(bad)], ["--init", str(tmp_path / "none.pt")],
                 ["--init", str(best), "--width", "0.5"]):
        assert cli(["--data", str(data), "--out", str(tmp_path / "o"), *TINY, *args]) == 2


def test_detection_metrics_operating_point_from_kept():
    preds = [{"boxes": np.array([[0, 0, 10, 10.0], [20, 20, 30, 30.0]]),
              "scores": np.array([0.3, 0.2]), "kept": np.array([True, False])},
             {"boxes": np.array([[0, 0, 5, 5.0]]), "scores": np.array([0.35]),
              "kept": np.array([True])}]
    gts = [np.array([[0, 0, 10, 10.0]]), np.zeros((0, 4))]
    m = detection_metrics(preds, gts, score_threshold=0.4)  # every score below 0.4
    assert m["recall"] == 1.0 and m["fp_per_negative"] == 1.0
    plain = detection_metrics([{k: v for k, v in p.items() if k != "kept"} for p in preds],
                              gts, score_threshold=0.4)
    assert plain["recall"] == 0.0 and plain["fp_per_negative"] == 0.0
    assert m["ap50"] == plain["ap50"]  # AP ranks every detection either way
