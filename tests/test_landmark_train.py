from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from ledgepose.cli import main
from ledgepose.landmarks import LandmarkDetector, read_manifest
from ledgepose.synth.landmarks import write_dataset
from ledgepose.train.landmarks import (
    TrainConfig,
    _colour_jitter,
    _flip_turn,
    augment_batch,
    load_folder,
)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("lm") / "data", 12, seed=5)


def test_load_folder_reads_labels(folder):
    images, boxes, classes = load_folder(folder)
    truths = [json.loads(x) for x in (folder / "truth.jsonl").read_text().splitlines()]
    assert images.shape == (12, 3, 224, 224) and images.dtype == torch.uint8
    assert classes.tolist() == [t["label"] for t in truths]
    for b, t in zip(boxes, truths, strict=True):
        if t["label"] >= 0:
            want = np.array(t["box"]) / [t["width"], t["height"], t["width"], t["height"]]
            assert np.allclose(b.numpy(), want, atol=1e-4)


def test_load_folder_errors(tmp_path):
    with pytest.raises(ValueError, match="no images"):
        load_folder(tmp_path)


def test_flips_move_boxes_with_the_pixels():
    gen = torch.Generator().manual_seed(0)
    img = torch.zeros(1, 3, 224, 224, dtype=torch.uint8)
    img[..., 20:60, 100:180] = 255
    box = torch.tensor([[100 / 224, 20 / 224, 180 / 224, 60 / 224]])
    seen = set()
    for _ in range(24):
        x, b = _flip_turn(img, box, gen)
        ys, xs = (x[0, 0] > 0).nonzero(as_tuple=True)
        got = torch.tensor([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]) / 224.0
        assert torch.allclose(got, b[0], atol=1e-5)
        seen.add(tuple(b[0].round(decimals=3).tolist()))
    assert len(seen) == 8  # all flips and transpositions occur


def test_colour_jitter_exposure_saturation_hue():
    gen = torch.Generator().manual_seed(0)
    grey = torch.full((64, 3, 8, 8), 0.4)
    out = _colour_jitter(grey, TrainConfig(), gen)
    # grey stays grey (no chroma to rotate or scale); exposure scales it within [1/1.5, 1.5]
    assert torch.allclose(out[:, 0], out[:, 1], atol=1e-5)
    assert out.min() >= 0.4 / 1.5 - 1e-4 and out.max() <= 0.4 * 1.5 + 1e-4
    assert out.std() > 0.02
    red = torch.zeros(64, 3, 8, 8)
    red[:, 0] = 0.8
    hue = _colour_jitter(red, TrainConfig(exposure=1.0, saturation=1.0, hue=0.1), gen)
    assert (hue[:, 1:] > 0.01).any()  # hue moved away from pure red


def test_augment_batch_shapes(folder):
    images, boxes, _ = load_folder(folder)
    x, b = augment_batch(images[:4], boxes[:4], TrainConfig(), torch.Generator().manual_seed(1))
    assert x.shape == (4, 3, 224, 224) and x.dtype == torch.float32
    assert 0 <= float(x.min()) and float(x.max()) <= 1 and b.shape == (4, 4)


def test_train_cli_writes_checkpoints_and_weights(folder, tmp_path):
    out = tmp_path / "run"
    weights = tmp_path / "w" / "tiny.pt"
    rc = main(["train", "landmarks", "--data", str(folder), "--val", str(folder), "--out",
               str(out), "--epochs", "1", "--batch-size", "4", "--fc", "16",
               "--weights-out", str(weights)])
    assert rc == 0
    assert (out / "last.pt").is_file() and (out / "best.pt").is_file()
    ck = torch.load(out / "best.pt", weights_only=True)
    assert {"accuracy", "mean_iou", "rejection"} <= set(ck["metrics"])
    man = weights.parent / "landmarks_manifest.json"
    data = read_manifest(man)
    assert data["default"] == "tiny" and data["models"]["tiny"]["config"]["fc_features"] == 16
    det = LandmarkDetector.from_pretrained(manifest=man)
    assert det.model.config.fc_features == 16


def test_train_cli_concatenates_several_folders(folder, tmp_path, capsys):
    other = write_dataset(tmp_path / "other", 5, seed=9)
    rc = main(["train", "landmarks", "--data", str(folder), str(other), "--val", str(folder),
               "--out", str(tmp_path / "run"), "--epochs", "1", "--batch-size", "4", "--fc",
               "16", "--weights-out", str(tmp_path / "w" / "two.pt")])
    assert rc == 0
    assert "loaded 17 training images from 2 folders" in capsys.readouterr().out
    recipe = read_manifest(tmp_path / "w" / "landmarks_manifest.json")["models"]["two"]["recipe"]
    assert recipe["train_images"] == 17 and recipe["data"] == [str(folder), str(other)]
    # a missing folder among them: exit status 2, named, before any training
    rc = main(["train", "landmarks", "--data", str(folder), str(tmp_path / "nope"), "--val",
               str(folder), "--out", str(tmp_path / "x"), "--epochs", "1"])
    assert rc == 2 and "nope" in capsys.readouterr().out
    assert not (tmp_path / "x").exists()


def test_train_init_fine_tunes_given_weights(folder, tmp_path):
    out = tmp_path / "run"
    args = ["train", "landmarks", "--data", str(folder), "--val", str(folder), "--epochs", "1",
            "--batch-size", "4", "--fc", "16", "--lr", "0"]
    assert main([*args, "--out", str(out)]) == 0
    # lr 0: a run that starts from these weights must keep them (EMA of equal weights)
    assert main([*args, "--out", str(tmp_path / "ft"), "--init", str(out / "best.pt")]) == 0
    a = torch.load(out / "best.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "ft" / "best.pt", weights_only=True)["model"]
    for k in a:
        if a[k].is_floating_point() and "running" not in k:
            torch.testing.assert_close(a[k], b[k], msg=k)
    # another configuration, or a missing file: a clear error, exit status 2
    assert main([*args[:-4], "--fc", "32", "--out", str(tmp_path / "x"), "--init",
                 str(out / "best.pt")]) == 2
    assert main([*args, "--out", str(tmp_path / "y"), "--init", str(tmp_path / "no.pt")]) == 2


def test_head_only_training_keeps_the_backbone(folder, tmp_path):
    base = ["train", "landmarks", "--data", str(folder), "--val", str(folder), "--epochs", "1",
            "--batch-size", "4"]
    assert main([*base, "--fc", "16", "--out", str(tmp_path / "bb")]) == 0
    backbone = tmp_path / "bb" / "best.pt"
    assert main([*base, "--fc", "32", "--lr", "0.01", "--out", str(tmp_path / "head"),
                 "--head-only-from", str(backbone)]) == 0
    a = torch.load(backbone, weights_only=True)
    b = torch.load(tmp_path / "head" / "best.pt", weights_only=True)
    assert b["config"]["fc_features"] == 32
    assert b["metrics"]["head_only_from"] == str(backbone)
    convs = [k for k in a["model"] if k.split(".")[0] in ("c1", "c2", "c3", "c4")]
    assert convs and {k for k in b["model"] if k.split(".")[0] in ("c1", "c2", "c3", "c4")} \
        == set(convs)
    for k in convs:  # the frozen convolutions come back exactly
        torch.testing.assert_close(a["model"][k], b["model"][k], msg=k)
    # a file that holds no LandmarkNet, or no file: exit status 2 with the reason
    torch.save({"model": {"w": torch.zeros(1)}}, tmp_path / "other.pt")
    for bad in (tmp_path / "other.pt", tmp_path / "missing.pt"):
        assert main([*base, "--fc", "32", "--out", str(tmp_path / "z"),
                     "--head-only-from", str(bad)]) == 2
