from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch
from ledgepose.models.landmark_net import box_iou, fuse_bn
from ledgepose.models.landmark_refiner import (
    REFINER_CLASSES,
    REJECT,
    LandmarkRefiner,
    RefinerConfig,
    crop_square,
    crop_to_frame_boxes,
    decode_refiner,
    frame_to_crop_boxes,
    giou,
    normalize_crops,
    refiner_loss,
)

from ledgepose.cli import main
from ledgepose.landmarks import LandmarkDetector, load_weights, read_manifest, weights_dir
from ledgepose.synth.landmarks import LandmarkSceneConfig, render_scene, write_dataset
from ledgepose.train.landmark_refiner import (
    RefinerTrainConfig,
    augment_crops,
    crop_label,
    jitter_box,
    make_crops,
    ship_refiner,
)


def _shipped_sub():
    data = read_manifest()
    return data["models"][data["default"]].get("refiner")


needs_refiner = pytest.mark.skipif(_shipped_sub() is None,
                                   reason="the manifest ships no refiner yet")


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """Tiny networks: two threads on a loaded 2-core machine are ~20x slower than one."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


@pytest.fixture(scope="module")
def det():
    return LandmarkDetector.from_pretrained()


# ----------------------------------------------------------------------------- network
@pytest.mark.parametrize("batch, px, stride", [(1, 64, 1), (3, 64, 1), (2, 48, 1), (2, 64, 2)])
def test_shapes(batch, px, stride):
    net = LandmarkRefiner(RefinerConfig(input_px=px, conv_stride=stride)).eval()
    out = net(torch.rand(batch, 3, px, px))
    assert out.shape == (batch, len(REFINER_CLASSES) + 4) == (batch, 10)
    probs, boxes = decode_refiner(out)
    assert probs.shape == (batch, 6) and boxes.shape == (batch, 4)
    assert torch.allclose(probs.sum(-1), torch.ones(batch))
    # an untrained refiner starts with the box at the crop's centre, 1 / context wide
    half = 0.5 / net.config.context
    assert torch.allclose(boxes.mean(0), torch.tensor([0.5 - half, 0.5 - half, 0.5 + half,
                                                       0.5 + half]), atol=0.1)
    assert REFINER_CLASSES[REJECT] == "reject" and len(REFINER_CLASSES) == 6


def test_config_errors_and_json_round_trip():
    with pytest.raises(ValueError, match="input_px"):
        RefinerConfig(input_px=50)
    with pytest.raises(ValueError, match="channels"):
        RefinerConfig(channels=(8, 16))
    with pytest.raises(ValueError, match="conv_stride"):
        RefinerConfig(conv_stride=3)
    with pytest.raises(ValueError, match="context"):
        RefinerConfig(context=0.0)
    cfg = RefinerConfig(channels=[8, 16, 32, 64])  # as read back from JSON
    assert cfg.channels == (8, 16, 32, 64) and hash(cfg)


def test_normalized_crops_undo_the_brightness_scale():
    from ledgepose.synth.landmarks import apply_brightness

    rng = np.random.default_rng(3)
    frame = render_scene(5)[0]
    crop, _ = crop_square(frame, np.array([200.0, 150, 330, 280]))
    x = crop.astype(np.float32) / 255
    looks = {b: torch.from_numpy(apply_brightness(x, b).transpose(2, 0, 1)[None].copy())
             for b in (10, 50, 90)}
    out = {b: normalize_crops(v) for b, v in looks.items()}
    for b, v in out.items():  # mean 0.5, std 0.25 * s / (s + 0.004) for a crop's std s
        s_b = float(looks[b].std(unbiased=False))
        assert abs(float(v.mean()) - 0.5) < 1e-5, b
        assert abs(float(v.std(unbiased=False)) - 0.25 * s_b / (s_b + 0.004)) < 1e-4, b
    # brightness 10 and 90 are affine maps of every pixel (std 0.031 here against 0.153 at
    # 50): undone up to the std floor and 8-bit rounding
    for b in (10, 90):
        assert float((looks[b] - looks[50]).abs().mean()) > 0.1
        assert float((out[b] - out[50]).abs().mean()) < 0.03, b
        assert float((out[b] - out[50]).abs().max()) < 0.05, b
    # the map is per crop: two crops in one batch do not mix
    two = torch.cat([looks[10], looks[90]])
    assert torch.allclose(normalize_crops(two), torch.cat([out[10], out[90]]), atol=1e-6)
    # a flat crop is not blown up: its spread stays below the floor's
    flat = torch.full((1, 3, 64, 64), 0.3) + 1e-3 * torch.from_numpy(
        rng.standard_normal((1, 3, 64, 64)).astype(np.float32))
    assert float(normalize_crops(flat).std()) < 0.25 * 0.001 / 0.004 * 1.1
    # the shipped weights: with the standardisation on they answer nearly the same at
    # brightness 10 as at 50; the same weights without it do not
    from ledgepose.landmarks import load_refiner

    shipped = load_refiner(weights_dir() / "landmark_refiner.pt")
    plain = LandmarkRefiner(replace(shipped.config, normalize=False)).eval()
    norm = LandmarkRefiner(replace(shipped.config, normalize=True)).eval()
    plain.load_state_dict(shipped.state_dict())
    norm.load_state_dict(shipped.state_dict())
    with torch.no_grad():
        d_norm = (norm(looks[10]) - norm(looks[50])).abs().max()
        d_plain = (plain(looks[10]) - plain(looks[50])).abs().max()
    assert float(d_norm) < 0.5 * float(d_plain)  # shipped weights: 0.27 against 1.24-2.11
    assert RefinerConfig(**{k: v for k, v in json.loads(json.dumps(
        {"input_px": 64, "normalize": True})).items()}).normalize


def test_giou_known_values():
    a = torch.tensor([[0.0, 0, 2, 2], [0, 0, 1, 1]])
    b = torch.tensor([[1.0, 1, 3, 3], [2, 0, 3, 1]])
    iou, g = giou(a, b)
    assert iou[0] == pytest.approx(1 / 7) and iou[1] == 0
    assert g[0] == pytest.approx(1 / 7 - 2 / 9) and g[1] == pytest.approx(-1 / 3)


def test_loss_falls_on_a_tiny_overfit_batch():
    torch.manual_seed(0)
    net = LandmarkRefiner(RefinerConfig(channels=(8, 16, 16, 32), fc_features=32, dropout=0.0))
    x = torch.rand(12, 3, 64, 64)
    cls = torch.tensor([0, 1, 2, 3, 4, 5] * 2)
    boxes = torch.rand(12, 2) * 0.3
    boxes = torch.cat([boxes, boxes + 0.5], -1)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    first = None
    for _ in range(80):
        parts = refiner_loss(net(x), cls, boxes)
        first = first if first is not None else float(parts["loss"].detach())
        opt.zero_grad()
        parts["loss"].backward()
        opt.step()
    assert set(parts) == {"loss", "cls", "l1", "giou"}
    assert float(parts["loss"].detach()) < 0.2 * first
    net.eval()
    assert (net(x)[:, :6].argmax(-1) == cls).all()


def test_loss_ignores_boxes_of_reject_crops():
    out = torch.randn(4, 10)
    cls = torch.full((4,), REJECT)
    a = refiner_loss(out, cls, torch.zeros(4, 4))
    b = refiner_loss(out, cls, torch.rand(4, 4))
    assert float(a["loss"]) == float(b["loss"]) and float(a["l1"]) == 0


# ----------------------------------------------------------------------------- crops
@pytest.mark.parametrize("box", [(100.0, 60.0, 140.0, 100.0), (0.0, 0.0, 300.0, 200.0),
                                 (280.5, 190.25, 330.0, 230.0), (10.2, 50.7, 14.9, 60.1)])
def test_box_round_trip_through_the_crop(box):
    frame = np.zeros((200, 300, 3), np.uint8)
    cfg = RefinerConfig()
    _, affine = crop_square(frame, box, cfg)
    rng = np.random.default_rng(0)
    boxes = rng.uniform(-50, 350, (20, 4))
    back = crop_to_frame_boxes(frame_to_crop_boxes(boxes, affine, 64), affine, 64)
    np.testing.assert_allclose(back, boxes, rtol=0, atol=1e-9)
    # the box the crop is centred on sits at the centre, 1 / context of the side wide (long side)
    frac = frame_to_crop_boxes(np.array(box), affine, 64)
    w, h = box[2] - box[0], box[3] - box[1]
    assert (frac[:2] + frac[2:]) / 2 == pytest.approx([0.5, 0.5])
    assert max(frac[2] - frac[0], frac[3] - frac[1]) == pytest.approx(1 / cfg.context)
    assert (frac[2] - frac[0]) / (frac[3] - frac[1]) == pytest.approx(w / h)


@pytest.mark.parametrize("scale", [0.85, 1.0, 3.0])  # up-, same-, down-sampled crops
def test_known_board_lands_where_expected(scale):
    """A white square drawn on pixels 120..159 x 80..119 (continuous box 119.5..159.5 x
    79.5..119.5) is found in the crop where frame_to_crop_boxes puts it."""
    frame = np.zeros((300, 400, 3), np.uint8)
    frame[80:120, 120:160] = 255
    board = np.array([119.5, 79.5, 159.5, 119.5])
    c = (board[:2] + board[2:]) / 2 + (5, -3)
    half = 20 * scale
    crop, affine = crop_square(frame, np.r_[c - half, c + half], RefinerConfig())
    assert crop.shape == (64, 64, 3) and crop.dtype == np.uint8
    expect = frame_to_crop_boxes(board, affine, 64) * 64  # crop pixel edges
    white = crop[..., 0] > 127
    cols, rows = np.nonzero(white.any(0))[0], np.nonzero(white.any(1))[0]
    tol = 1.0
    assert cols[0] == pytest.approx(expect[0], abs=tol)
    assert cols[-1] + 1 == pytest.approx(expect[2], abs=tol)
    assert rows[0] == pytest.approx(expect[1], abs=tol)
    assert rows[-1] + 1 == pytest.approx(expect[3], abs=tol)


def test_crop_replicates_the_border():
    frame = np.zeros((100, 100, 3), np.uint8)
    frame[:, -1] = (10, 200, 30)  # the last column
    crop, affine = crop_square(frame, (90, 40, 99, 60), RefinerConfig(context=3.0))
    outside = crop_to_frame_boxes(np.array([0.9, 0.5, 1.0, 0.6]), affine, 64)[0] > 99.5
    assert outside
    np.testing.assert_array_equal(crop[32, -1], (10, 200, 30))


@pytest.mark.parametrize("frame, box, match", [
    (np.zeros((10, 10), np.uint8), (1, 1, 5, 5), r"\(H, W, 3\)"),
    (np.zeros((10, 10, 3), np.float32), (1, 1, 5, 5), "float32"),
    ("img.png", (1, 1, 5, 5), "str"),
    (np.zeros((10, 10, 3), np.uint8), (5, 1, 5, 5), "x2 > x1"),
    (np.zeros((10, 10, 3), np.uint8), (1, 1, np.nan, 5), "finite"),
    (np.zeros((10, 10, 3), np.uint8), (1, 2, 3), "x1, y1, x2, y2"),
])
def test_crop_bad_inputs(frame, box, match):
    with pytest.raises(ValueError, match=match):
        crop_square(frame, box)


# ----------------------------------------------------------------------------- training parts
def test_crop_label_and_jitter():
    assert crop_label(2, np.array([0.2, 0.2, 0.8, 0.8])) == 2
    assert crop_label(2, np.array([0.7, 0.2, 1.5, 0.8])) == REJECT  # centre outside
    assert crop_label(2, np.array([-0.5, -0.5, 0.6, 0.6])) == REJECT  # < half inside
    assert crop_label(-1, np.array([0.2, 0.2, 0.8, 0.8])) == REJECT  # the fake
    cfg = RefinerTrainConfig()
    rng = np.random.default_rng(1)
    truth = np.array([100.0, 100.0, 140.0, 120.0])
    j = np.stack([jitter_box(truth, rng, cfg) for _ in range(500)])
    size = (j[:, 2] - j[:, 0]) / 40
    shift = ((j[:, :2] + j[:, 2:]) / 2 - (120, 110)) / 40
    assert cfg.scale_min - 1e-9 <= size.min() and size.max() <= cfg.scale_max + 1e-9
    assert np.abs(shift).max() <= cfg.shift_frac + 1e-9 and np.abs(shift).max() > 0.3
    assert np.allclose((j[:, 2] - j[:, 0]) / (j[:, 3] - j[:, 1]), 2.0)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("lmr") / "data", 10, seed=3)


def test_make_crops_and_augment(folder):
    rcfg, cfg = RefinerConfig(), RefinerTrainConfig(jitters=2)
    d = make_crops(folder, rcfg, cfg, log=lambda *a: None)
    n = len(d["crops"])
    assert d["crops"].shape == (n, 3, 64, 64) and d["crops"].dtype == torch.uint8
    assert d["classes"].shape == d["scene"].shape == (n,) and d["boxes"].shape == (n, 4)
    rows = [json.loads(x) for x in (folder / "truth.jsonl").read_text().splitlines()]
    for i, row in enumerate(rows):  # fakes and empty scenes only give reject crops
        if row["label"] < 0:
            assert (d["classes"][d["scene"] == i] == REJECT).all()
        else:
            assert (d["classes"][d["scene"] == i] == row["label"]).any()
    pos = d["classes"] < REJECT
    assert ((d["boxes"][pos, 2:] - d["boxes"][pos, :2]) > 0).all()
    x, b = augment_crops(d["crops"][:8], d["boxes"][:8], cfg, torch.Generator().manual_seed(0))
    assert x.shape == (8, 3, 64, 64) and x.dtype == torch.float32
    assert 0 <= float(x.min()) and float(x.max()) <= 1
    # flips / turns keep every box's size (the pair of side lengths, possibly swapped)
    sides = lambda t: torch.sort(torch.stack([t[:, 2] - t[:, 0], t[:, 3] - t[:, 1]], -1))[0]  # noqa: E731
    assert torch.allclose(sides(b), sides(d["boxes"][:8]), atol=1e-6)


def test_crops_around_recorded_distractors_are_rejects(tmp_path):
    folder = write_dataset(tmp_path / "neg", 1, seed=0)
    row = json.loads((folder / "truth.jsonl").read_text())
    ring = {"kind": "ring", "box": [20.0, 30.0, 60.0, 70.0]}
    bar = {"kind": "line", "box": [100.0, 10.0, 160.0, 20.0]}
    for extra, more in (([], 0), ([ring], 3), ([ring, bar], 4)):
        row = {**row, "kind": "none", "label": -1, "box": None,
               "extra": {"distractors": extra}}
        (folder / "truth.jsonl").write_text(json.dumps(row) + "\n")
        d = make_crops(folder, RefinerConfig(), RefinerTrainConfig(jitters=2,
                       distractor_jitters=3), log=lambda *a: None)
        assert len(d["crops"]) == 2 + more and (d["classes"] == REJECT).all()


def test_train_cli_and_ship(folder, tmp_path):
    out = tmp_path / "run"
    rc = main(["train", "landmark-refiner", "--data", str(folder), "--val", str(folder),
               "--out", str(out), "--epochs", "1", "--batch-size", "8", "--jitters", "1"])
    assert rc == 0
    ck = torch.load(out / "best.pt", weights_only=True)
    assert {"accuracy", "mean_iou", "fake_rejected", "fake_as_circles"} <= set(ck["metrics"])
    man = tmp_path / "landmarks_manifest.json"
    data = read_manifest()
    entry = data["models"][data["default"]]
    shutil.copy(weights_dir() / entry["file"], tmp_path / entry["file"])
    man.write_text(json.dumps(data))
    ship_refiner(out / "best.pt", tmp_path / "ref.pt", manifest=man, score_threshold=0.3,
                 fallback_proposals=3, fallback_score_threshold=0.8,
                 tiles={"fraction": 0.6, "candidates": 2, "proposals": 1,
                        "score_threshold": 0.85})
    sub = read_manifest(man)["models"][data["default"]]["refiner"]
    assert sub["file"] == "ref.pt" and sub["score_threshold"] == 0.3
    det = LandmarkDetector.from_pretrained(manifest=man)
    assert det.refiner is not None and det.refiner_threshold == 0.3
    assert det.refiner_sha256 == sub["sha256"]
    assert det.fallback_proposals == 3 and det.fallback_threshold == 0.8
    assert (det.tile_fraction, det.tile_candidates, det.tile_proposals, det.tile_threshold) \
        == (0.6, 2, 1, 0.85)
    det = LandmarkDetector.from_pretrained(manifest=man, refiner_threshold=0.6,
                                           tile_threshold=0.7)
    assert (det.refiner_threshold, det.tile_threshold) == (0.6, 0.7)
    # re-shipping the network under the same name keeps the refiner sub-entry
    from ledgepose.landmarks import export_weights

    net_run = tmp_path / "net"
    assert main(["train", "landmarks", "--data", str(folder), "--val", str(folder), "--out",
                 str(net_run), "--epochs", "1", "--batch-size", "4", "--fc", "16"]) == 0
    export_weights(net_run / "best.pt", tmp_path / "net.pt", name=data["default"], manifest=man)
    entry = read_manifest(man)["models"][data["default"]]
    assert entry["file"] == "net.pt" and entry["refiner"] == sub
    det = LandmarkDetector.from_pretrained(manifest=man)
    assert det.model.config.fc_features == 16 and det.refiner_sha256 == sub["sha256"]
    assert main(["train", "landmark-refiner", "--data", str(tmp_path / "nope")]) == 1
    # --mine names folders of --data; the mined boxes are cached in --out
    assert main(["train", "landmark-refiner", "--data", str(folder), "--mine",
                 str(tmp_path)]) == 1
    rc = main(["train", "landmark-refiner", "--data", str(folder), "--mine", str(folder),
               "--out", str(tmp_path / "mined"), "--epochs", "1", "--batch-size", "8",
               "--jitters", "1", "--limit", "4", "--bf16", "off"])
    cache = json.loads((tmp_path / "mined" / f"hard_boxes_{folder.name}.json").read_text())
    assert rc == 0 and cache["key"]["limit"] == 4 and set(cache["boxes"]) <= {
        r["file"] for r in map(json.loads, (folder / "truth.jsonl").read_text().splitlines())}
    assert cache["key"]["miss_threshold"] == 0.8
    # --miss-threshold 0: false accepts only, a cache of its own; out of range: exit 1
    rc = main(["train", "landmark-refiner", "--data", str(folder), "--mine", str(folder),
               "--out", str(tmp_path / "mined0"), "--epochs", "1", "--batch-size", "8",
               "--jitters", "1", "--limit", "4", "--bf16", "off", "--miss-threshold", "0"])
    cache = json.loads((tmp_path / "mined0" / f"hard_boxes_{folder.name}.json").read_text())
    assert rc == 0 and cache["key"]["miss_threshold"] is None
    assert main(["train", "landmark-refiner", "--data", str(folder), "--mine", str(folder),
                 "--miss-threshold", "1.5"]) == 1
    # fine-tuning from a checkpoint, on two folders at once
    rc = main(["train", "landmark-refiner", "--data", str(folder), str(folder), "--out",
               str(tmp_path / "ft"), "--epochs", "1", "--batch-size", "8", "--jitters", "1",
               "--init", str(out / "best.pt"), "--lr", "0"])
    assert rc == 0
    assert torch.load(tmp_path / "ft" / "best.pt", weights_only=True)["config"]["normalize"] \
        is False
    # --normalize with --init switches the loaded refiner's standardisation on
    rc = main(["train", "landmark-refiner", "--data", str(folder), "--out",
               str(tmp_path / "ftn"), "--epochs", "1", "--batch-size", "8", "--jitters", "1",
               "--init", str(out / "best.pt"), "--lr", "0", "--normalize", "--limit", "4"])
    ck = torch.load(tmp_path / "ftn" / "best.pt", weights_only=True)
    assert rc == 0 and ck["config"]["normalize"] is True
    from ledgepose.landmarks import load_refiner

    ship_refiner(tmp_path / "ftn" / "best.pt", tmp_path / "refn.pt", manifest=man)
    assert load_refiner(tmp_path / "refn.pt").config.normalize
    before = torch.load(out / "best.pt", weights_only=True)["model"]
    after = torch.load(tmp_path / "ft" / "best.pt", weights_only=True)["model"]
    # lr 0: the weights stay the checkpoint's (up to the weight average's rounding); only
    # the BatchNorm running statistics move
    assert all(torch.allclose(before[k], after[k], atol=1e-6) for k in before
               if "running" not in k and "num_batches" not in k)


# ----------------------------------------------------------------------------- detector
def _plain_detector(**kw):
    data = read_manifest()
    entry = data["models"][data["default"]]
    from ledgepose.models.landmark_net import LandmarkNet

    state, config = load_weights(weights_dir() / entry["file"], entry["sha256"])
    net = LandmarkNet(config)
    net.load_state_dict(state)
    return LandmarkDetector(net, score_threshold=entry["score_threshold"], **kw)


def test_refine_false_is_the_single_stage_detector():
    frames = [render_scene(s)[0] for s in range(40, 46)]
    frames.append(render_scene(46, kind="fake")[0])
    plain = _plain_detector().batch(frames)
    off = LandmarkDetector.from_pretrained(refine=False)
    assert off.refiner is None
    for a, b in zip(plain, off.batch(frames), strict=True):
        assert a == b  # dataclass equality: label, box, score, class_scores, centre


def test_refiner_onnx_parity():
    sub = _shipped_sub()
    if sub is not None:
        from ledgepose.landmarks import load_refiner

        net = load_refiner(weights_dir() / sub["file"], sub["sha256"])
    else:
        torch.manual_seed(0)
        net = LandmarkRefiner().eval()
    det_t = _plain_detector(refiner=net)
    det_o = LandmarkDetector(det_t.model, runtime="onnx", refiner=net)
    assert det_o._refiner_runner is not None
    rng = np.random.default_rng(0)
    for b in (1, 4):
        x = rng.uniform(0, 1, (b, 3, 64, 64)).astype(np.float32)
        np.testing.assert_allclose(det_o.refiner_raw(x).numpy(), det_t.refiner_raw(x).numpy(),
                                   rtol=1e-3, atol=1e-5)
    # a normalising refiner exports its per-crop standardisation
    torch.manual_seed(1)
    norm = LandmarkRefiner(RefinerConfig(normalize=True)).eval()
    det_t = _plain_detector(refiner=norm)
    det_o = LandmarkDetector(det_t.model, runtime="onnx", refiner=norm)
    x = rng.uniform(0, 0.2, (3, 3, 64, 64)).astype(np.float32)
    np.testing.assert_allclose(det_o.refiner_raw(x).numpy(), det_t.refiner_raw(x).numpy(),
                               rtol=1e-3, atol=1e-4)
    # folded BN keeps the unfused network's output
    fresh = LandmarkRefiner().eval()
    x = torch.rand(2, 3, 64, 64)
    ref = fresh(x)
    np.testing.assert_allclose(fuse_bn(fresh)(x).detach(), ref.detach(), rtol=1e-4, atol=1e-5)


def test_refiner_detector_bad_arguments():
    with pytest.raises(TypeError, match="refiner"):
        _plain_detector(refiner="weights.pt")
    with pytest.raises(ValueError, match="proposal_threshold"):
        _plain_detector(proposal_threshold=1.5)
    with pytest.raises(ValueError, match="refiner_threshold"):
        _plain_detector(refiner=LandmarkRefiner(), refiner_threshold=-0.1)
    with pytest.raises(ValueError, match="refiner_passes"):
        _plain_detector(refiner=LandmarkRefiner(), refiner_passes=0)
    with pytest.raises(ValueError, match="no refiner"):
        _plain_detector().refiner_raw(np.zeros((1, 3, 64, 64), np.float32))
    det = _plain_detector(refiner=LandmarkRefiner())
    with pytest.raises(TypeError, match="uint8"):
        det(np.zeros((10, 10, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        det(np.zeros((10, 10), np.uint8))


@needs_refiner
def test_tampered_or_missing_refiner_is_named(tmp_path):
    data = read_manifest()
    entry = data["models"][data["default"]]
    for f in (entry["file"], entry["refiner"]["file"]):
        shutil.copy(weights_dir() / f, tmp_path / f)
    man = tmp_path / "landmarks_manifest.json"
    man.write_text(json.dumps(data))
    assert LandmarkDetector.from_pretrained(manifest=man).refiner is not None
    ref = tmp_path / entry["refiner"]["file"]
    blob = bytearray(ref.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    ref.write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="refiner weights .* are corrupt: sha256"):
        LandmarkDetector.from_pretrained(manifest=man)
    assert LandmarkDetector.from_pretrained(manifest=man, refine=False).refiner is None
    data["models"][data["default"]]["refiner"]["file"] = "gone.pt"
    man.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="gone.pt"):
        LandmarkDetector.from_pretrained(manifest=man)


@needs_refiner
def test_shipped_refiner_is_small_and_loaded(det):
    sub = _shipped_sub()
    assert (weights_dir() / sub["file"]).stat().st_size < 2_000_000
    assert det.refiner is not None and det.refiner_sha256 == sub["sha256"]
    assert 0 < det.proposal_threshold < det.refiner_threshold < 1


@needs_refiner
def test_refined_detector_finds_designs_and_rejects_the_fake(det):
    cfg = LandmarkSceneConfig(brightness=50.0, distance_range_m=(2.0, 5.0))
    frames, truths = zip(*[render_scene(700 + i, cfg, kind=k) for i, k in enumerate(
        ["t_shape", "h_shape", "eight_squares", "concentric_circles", "h_in_circles"] * 2)],
        strict=True)
    fakes = [render_scene(800 + i, cfg, kind="fake")[0] for i in range(8)]
    good = 0
    for lm, t in zip(det.batch(list(frames)), truths, strict=True):
        if lm is not None:
            iou = float(box_iou(torch.tensor(lm.box), torch.tensor(t.box)))
            good += lm.label == t.kind and iou >= 0.5
            assert lm.score == pytest.approx(max(lm.class_scores.values()))
            assert lm.score >= det.refiner_threshold
    assert good >= 9
    assert sum(lm is None for lm in det.batch(fakes)) >= 7
    assert det(np.zeros((240, 320, 3), np.uint8)) is None


def _logits(cls: int, prob: float) -> list[float]:
    """Refiner output row: class ``cls`` at softmax probability ``prob``, box (0.2..0.8)."""
    row = [0.0] * 6
    row[cls] = float(np.log(5 * prob / (1 - prob)))
    return row + [0.2, 0.2, 0.8, 0.8]


def test_fallback_proposals_try_the_next_boxes_when_the_refiner_rejects():
    rgb = render_scene(40)[0]

    def scripted(script):
        calls = []

        def refiner_raw(crops):
            calls.append(len(crops))
            rows = script[len(calls) - 1]
            assert len(rows) == len(crops)
            return torch.tensor(rows)
        return calls, refiner_raw

    reject = [_logits(REJECT, 0.99)]
    fallback = [_logits(1, 0.8), _logits(2, 0.99), _logits(3, 0.95)]
    for fb, last, expect in ((4, 0.97, "eight_squares"), (4, 0.85, None), (1, None, None)):
        det = _plain_detector(refiner=LandmarkRefiner(), proposal_threshold=0.0,
                              fallback_proposals=fb, fallback_threshold=0.9)
        script = [reject, reject, fallback, [_logits(2, 0.97 if last is None else last)]]
        calls, det.refiner_raw = scripted(script)
        lm = det(rgb)
        # two passes on the best box; then (fallback) the 3 next boxes in one batch, and the
        # most probable non-reject one above the threshold (class 2, not class 1 at 0.8)
        # gets the remaining pass, whose probability must reach the fallback threshold too
        assert calls == ([1, 1, 3, 1] if fb > 1 else [1, 1])
        assert (lm.label if lm else None) == expect
        if lm:
            assert lm.score == pytest.approx(0.97, abs=1e-5)
    # a best box the refiner accepts never pays for the fallback
    det = _plain_detector(refiner=LandmarkRefiner(), proposal_threshold=0.0,
                          fallback_proposals=4)
    calls, det.refiner_raw = scripted([[_logits(0, 0.99)], [_logits(0, 0.99)]])
    assert det(rgb).label == "t_shape" and calls == [1, 1]
    with pytest.raises(ValueError, match="fallback_proposals"):
        _plain_detector(refiner=LandmarkRefiner(), fallback_proposals=0)
    with pytest.raises(ValueError, match="fallback_threshold"):
        _plain_detector(refiner=LandmarkRefiner(), fallback_threshold=1.5)


@needs_refiner
def test_shipped_fallback_settings_are_loaded():
    sub = _shipped_sub()
    det = LandmarkDetector.from_pretrained()
    assert det.fallback_proposals == sub.get("fallback_proposals", 1)
    assert det.fallback_threshold == sub.get("fallback_score_threshold", sub["score_threshold"])


def test_tiles_look_again_at_frames_without_a_landmark():
    from ledgepose.models.landmark_net import landmark_candidates

    from ledgepose.landmarks import _to_input, resize_square

    rgb = render_scene(41)[0]
    h, w = rgb.shape[:2]
    det = _plain_detector(refiner=LandmarkRefiner(), proposal_threshold=0.0, tile_fraction=0.6,
                          tile_candidates=3, tile_proposals=2, tile_threshold=0.9)
    net_calls, real_raw = [], det.raw

    def raw(batch):
        net_calls.append(len(batch))
        return real_raw(batch)
    det.raw = raw
    # what the tiles' network boxes are, in frame pixels, computed here independently
    tw, th = round(0.6 * w), round(0.6 * h)
    corners = [(x, y) for y in (0, h - th) for x in (0, w - tw)]
    tiles = np.stack([resize_square(np.ascontiguousarray(rgb[y:y + th, x:x + tw]), 224)
                      for x, y in corners])
    cand, scores, _ = landmark_candidates(real_raw(_to_input(tiles)), 3)
    found = sorted(((float(s), (np.array(b) * (tw, th, tw, th) + (x, y, x, y)))
                    for (x, y), bs, ss in zip(corners, cand.tolist(), scores.tolist(),
                                              strict=True)
                    for b, s in zip(bs, ss, strict=True)), key=lambda sb: -sb[0])[:2]
    reject = [_logits(REJECT, 0.99)]
    # the most probable of the tiles' boxes above tile_threshold wins
    for first, second, expect, k in ((0.92, 0.95, "h_shape", 1), (0.92, 0.85, "t_shape", 0),
                                     (0.6, 0.85, None, None)):
        calls = []

        def refiner_raw(crops, first=first, second=second, calls=calls):
            calls.append(len(crops))
            if len(calls) <= 2:  # the frame's own box, two passes: rejected
                return torch.tensor(reject * len(crops))
            return torch.tensor([_logits(0, first), _logits(1, second)])
        det.refiner_raw = refiner_raw
        net_calls.clear()
        lm = det(rgb)
        assert net_calls == [1, 4] and calls == [1, 1, 2, 2]
        assert (lm.label if lm else None) == expect
        if lm:  # the refiner's centred box keeps the centre of the tile box it looked at
            centre = (found[k][1][:2] + found[k][1][2:]) / 2
            np.testing.assert_allclose(lm.center_px, centre, atol=0.01)
    # a frame the refiner accepts never pays for the tiles
    det.refiner_raw = lambda crops: torch.tensor([_logits(0, 0.99)] * len(crops))
    net_calls.clear()
    assert det(rgb).label == "t_shape" and net_calls == [1]
    with pytest.raises(ValueError, match="tile_fraction"):
        _plain_detector(refiner=LandmarkRefiner(), tile_fraction=0.3)
    with pytest.raises(ValueError, match="needs a refiner"):
        _plain_detector(tile_fraction=0.6)
    with pytest.raises(ValueError, match="tile_proposals"):
        _plain_detector(refiner=LandmarkRefiner(), tile_fraction=0.6, tile_proposals=0)
    with pytest.raises(ValueError, match="tile_threshold"):
        _plain_detector(refiner=LandmarkRefiner(), tile_fraction=0.6, tile_threshold=2.0)


def test_proposals_are_the_frame_and_tile_boxes():
    from ledgepose.models.landmark_net import landmark_candidates

    from ledgepose.landmarks import _to_input, resize_square

    rgb = render_scene(41)[0]
    h, w = rgb.shape[:2]
    det = _plain_detector(refiner=LandmarkRefiner(), proposal_threshold=0.0, tile_fraction=0.6,
                          tile_candidates=2)
    whole, _, _ = landmark_candidates(det.raw(_to_input(resize_square(rgb, 224)[None])), 3)
    expect = [np.array(b) * (w, h, w, h) for b in whole[0].tolist()]
    tw, th = round(0.6 * w), round(0.6 * h)
    for y in (0, h - th):
        for x in (0, w - tw):
            tile = resize_square(np.ascontiguousarray(rgb[y:y + th, x:x + tw]), 224)
            cand, _, _ = landmark_candidates(det.raw(_to_input(tile[None])), 2)
            expect += [np.array(b) * (tw, th, tw, th) + (x, y, x, y) for b in cand[0].tolist()]
    got = det.proposals([rgb], k=3)
    assert len(got) == 1 and len(got[0]) == 3 + 4 * 2
    np.testing.assert_allclose(np.stack(got[0]), np.stack(expect), atol=1e-3)
    assert len(det.proposals([rgb], k=3, tiles=False)[0]) == 3
    assert det.proposals([]) == []


def test_mining_keeps_the_wrong_confident_boxes(folder):
    from ledgepose.train.landmark_refiner import mine_hard_boxes, read_truth

    rows = read_truth(folder)
    assert any(r["label"] >= 0 for r in rows) and any(r["label"] < 0 for r in rows)
    det = _plain_detector(refiner=LandmarkRefiner())
    corner = [4.0, 4.0, 40.0, 40.0]
    script, boxes, expect = [], {}, {}
    for row in rows:
        if row["label"] >= 0:
            truth = row["box"]
            far = corner if truth[0] > 60 or truth[1] > 60 else [truth[2] + 50, truth[3] + 50,
                                                               truth[2] + 90, truth[3] + 90]
            boxes[row["file"]] = [truth, far, truth]
            # right and sure / right class, wrong place / wrong class below the threshold
            script += [_logits(row["label"], 0.9), _logits(row["label"], 0.9),
                       _logits((row["label"] + 1) % 5, 0.2)]
            expect[row["file"]] = [far]
        else:
            boxes[row["file"]] = [corner]
            script.append(_logits(0, 0.9))
            expect[row["file"]] = [corner]
    order = iter(read_truth(folder))
    det.proposals = lambda frames: [[np.array(b) for b in boxes[next(order)["file"]]]
                                    for _ in frames]
    calls = []

    def refiner_raw(crops):
        calls.append(len(crops))
        return torch.tensor(script)
    det.refiner_raw = refiner_raw
    mined = mine_hard_boxes(folder, detector=det, batch_size=len(rows), log=lambda *a: None,
                            miss_threshold=None)
    assert calls == [len(script)] * 2  # both passes, one batch each
    assert mined.keys() == expect.keys()
    for f, want in expect.items():
        np.testing.assert_allclose(mined[f], want, atol=1e-6)
    with pytest.raises(ValueError, match="refiner"):
        mine_hard_boxes(folder, detector=_plain_detector())


def test_mining_keeps_the_missed_boards(folder):
    from ledgepose.train.landmark_refiner import MISS_THRESHOLD, mine_hard_boxes, read_truth

    rows = read_truth(folder)
    det = _plain_detector(refiner=LandmarkRefiner(), refiner_passes=1)
    script, boxes, expect = [], {}, {}
    n_board = 0
    for row in rows:
        if row["label"] >= 0:
            t = np.asarray(row["box"], np.float64)
            shifted = t + 0.25 * (t[2] - t[0]) * np.array([1, 0, 1, 0])  # IoU 0.6 with the truth
            far = np.array([t[2] + 50, t[3] + 50, t[2] + 90, t[3] + 90])
            boxes[row["file"]] = [shifted, far]
            # the shifted box: rejected, or its class below MISS_THRESHOLD (both missed);
            # the far box rightly rejected; the true box itself (mining adds it) sure and right
            first = _logits(REJECT, 0.9) if n_board % 2 else \
                _logits(row["label"], MISS_THRESHOLD - 0.1)
            script += [first, _logits(REJECT, 0.9), _logits(row["label"], 0.95)]
            expect[row["file"]] = [shifted]
            n_board += 1
        else:
            boxes[row["file"]] = [np.array([4.0, 4.0, 40.0, 40.0])]
            script.append(_logits(REJECT, 0.9))
    assert n_board >= 2
    order = iter(rows)
    det.proposals = lambda frames: [list(boxes[next(order)["file"]]) for _ in frames]
    shown = []

    def refiner_raw(crops):
        shown.append(len(crops))
        return torch.tensor(script)
    det.refiner_raw = refiner_raw
    mined = mine_hard_boxes(folder, detector=det, batch_size=len(rows), log=lambda *a: None)
    assert shown == [len(script)]  # the true box went through with the proposals
    assert mined.keys() == expect.keys()
    for f, want in expect.items():
        np.testing.assert_allclose(mined[f], want, atol=1e-6)


def test_make_crops_adds_the_hard_boxes(folder):
    rows = [json.loads(x) for x in (folder / "truth.jsonl").read_text().splitlines()]
    row = next(r for r in rows if r["label"] >= 0)
    cfg = RefinerTrainConfig(jitters=1, distractor_jitters=0, hard_jitters=2, seed=5)
    rcfg = RefinerConfig()
    base = make_crops(folder, rcfg, cfg, log=lambda *a: None)
    far = [2.0, 2.0, 20.0, 20.0]
    hard = make_crops(folder, rcfg, cfg, hard={row["file"]: [row["box"], far]},
                      log=lambda *a: None)
    i = rows.index(row)
    assert len(hard["crops"]) == len(base["crops"]) + 2 * 3
    cls = hard["classes"][hard["scene"] == i]
    assert cls[0] == row["label"] and cls[3] == REJECT  # the boxes themselves, then jitters


def test_mining_with_a_candidate_keeps_earlier_rounds(folder, tmp_path, monkeypatch):
    """``--mine-with``: a candidate refiner mines (its sha256 names the cache);
    ``--mined-before``: earlier runs' boxes of the folder are added, each box once."""
    from dataclasses import asdict

    import ledgepose.train.landmark_refiner as lr
    from ledgepose.landmarks import sha256_file

    cand = LandmarkRefiner(RefinerConfig(normalize=True))
    ckpt = tmp_path / "cand.pt"
    torch.save({"model": cand.state_dict(), "config": asdict(cand.config)}, ckpt)
    seen = []

    def fake_mine(folder_, detector=None, **kw):
        seen.append(detector)
        return {"a.jpg": [[1.0, 2.0, 3.0, 4.0]]}
    monkeypatch.setattr(lr, "mine_hard_boxes", fake_mine)
    earlier = tmp_path / "round1"
    earlier.mkdir()
    (earlier / f"hard_boxes_{folder.name}.json").write_text(json.dumps(
        {"key": {}, "boxes": {"a.jpg": [[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]],
                              "b.jpg": [[0.0, 0.0, 9.0, 9.0]]}}))
    (tmp_path / "empty").mkdir()
    out, logs = tmp_path / "round2", []
    got = lr._mined(folder, out, None, 1, logs.append, mine_with=ckpt,
                    before=[earlier, earlier, tmp_path / "empty"])
    assert got == {"a.jpg": [[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]],
                   "b.jpg": [[0.0, 0.0, 9.0, 9.0]]}
    cache = json.loads((out / f"hard_boxes_{folder.name}.json").read_text())
    assert cache["boxes"] == {"a.jpg": [[1.0, 2.0, 3.0, 4.0]]}  # only what was mined now
    assert cache["key"]["refiner"] == sha256_file(ckpt)
    det = seen[0]  # the shipped network with the candidate refiner
    shipped = read_manifest()["models"][read_manifest()["default"]]
    assert det.sha256 == shipped["sha256"] and det.refiner_sha256 != shipped["refiner"]["sha256"]
    assert det.refiner.config == cand.config
    assert any("no earlier hard boxes" in m for m in logs)
    # the same call again reads the cache; the shipped refiner's key is another cache
    lr._mined(folder, out, None, 1, logs.append, mine_with=ckpt)
    assert len(seen) == 1
    lr._mined(folder, out, None, 1, logs.append)
    assert len(seen) == 2 and seen[1] is None
    base = ["train", "landmark-refiner", "--data", str(folder), "--out", str(tmp_path / "x")]
    assert main(base + ["--mine-with", str(ckpt)]) == 1  # needs --mine
    assert main(base + ["--mine", str(folder), "--mine-with", str(tmp_path / "nope.pt")]) == 1
    assert main(base + ["--mine", str(folder), "--mined-before", str(tmp_path / "nope")]) == 1


def test_mining_in_processes_gives_the_same_boxes(folder, tmp_path):
    """``--mine-workers``: P spawned processes of one thread, each every P-th scene, find the
    boxes one process finds on the same scenes, in the folder's order; a failing worker is
    named."""
    from ledgepose.train.landmark_refiner import mine_hard_boxes, mine_parallel, read_truth

    det = LandmarkDetector.from_pretrained(runtime="onnx", threads=1)
    quiet = lambda *a: None  # noqa: E731
    # 0.999: nearly every well-shown board counts as missed, so there is something to find
    shards = [mine_hard_boxes(folder, detector=det, shard=(k, 2), miss_threshold=0.999,
                              log=quiet) for k in range(2)]
    files = [r["file"] for r in read_truth(folder)]
    assert set(shards[0]) <= set(files[0::2]) and set(shards[1]) <= set(files[1::2])
    serial = {**shards[0], **shards[1]}
    assert len(serial) >= 3
    par = mine_parallel(folder, 2, miss_threshold=0.999)
    assert par == serial  # the same batches in each process: the same numbers
    assert list(par) == [f for f in files if f in serial]
    whole = mine_hard_boxes(folder, detector=det, miss_threshold=0.999, log=quiet)
    assert whole.keys() == par.keys()  # one batch of all ten scenes: up to float rounding
    for f in whole:
        np.testing.assert_allclose(whole[f], par[f], atol=1e-3)
    with pytest.raises(RuntimeError, match="mining worker 0 of 2 failed.*nope"):
        mine_parallel(folder, 2, mine_with=tmp_path / "nope.pt")
    with pytest.raises(ValueError, match="workers"):
        mine_parallel(folder, 0)
    base = ["train", "landmark-refiner", "--data", str(folder), "--out", str(tmp_path / "x")]
    assert main(base + ["--mine", str(folder), "--mine-workers", "0"]) == 1


def test_mining_and_proposals_with_a_candidate_network(folder, tmp_path, monkeypatch):
    """--network: an unshipped network proposes for the mining (its sha256 keys the cache)
    and for --proposals; the shipped refiner stays."""
    from dataclasses import asdict

    from ledgepose.models.landmark_net import LandmarkNet, LandmarkNetConfig

    import ledgepose.train.landmark_refiner as lr
    from ledgepose.landmarks import sha256_file

    net = LandmarkNet(LandmarkNetConfig(fc_features=16))
    ckpt = tmp_path / "net.pt"
    torch.save({"model": net.state_dict(), "config": asdict(net.config)}, ckpt)
    seen = []

    def fake_mine(folder_, detector=None, **kw):
        seen.append(detector)
        return {}
    monkeypatch.setattr(lr, "mine_hard_boxes", fake_mine)
    lr._mined(folder, tmp_path / "run", None, 1, lambda *a: None, network=ckpt)
    det = seen[0]
    shipped = read_manifest()["models"][read_manifest()["default"]]
    assert det.model.config.fc_features == 16 and det.sha256 != shipped["sha256"]
    assert det.refiner_sha256 == shipped["refiner"]["sha256"]
    cache = json.loads((tmp_path / "run" / f"hard_boxes_{folder.name}.json").read_text())
    assert cache["key"]["network"] == sha256_file(ckpt)
    # proposals from the candidate network: its own single-stage boxes
    props = lr.detector_proposals(folder, 0.0, network=ckpt, log=lambda *a: None)
    plain = LandmarkDetector(net, score_threshold=0.0)
    rows = lr.read_truth(folder)
    for row in rows:
        want = plain(lr._read_rgb(folder, row))
        if want is not None and row["file"] in props:
            np.testing.assert_allclose(props[row["file"]], want.box, atol=1e-2)
    assert props
    base = ["train", "landmark-refiner", "--data", str(folder), "--out", str(tmp_path / "x")]
    assert main(base + ["--network", str(tmp_path / "nope.pt")]) == 1
