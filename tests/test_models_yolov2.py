"""YOLOv2 / DarkNet-19: shapes, darknet reorg order, decode round trip, NMS, loss terms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from ledgepose.models.darknet19 import DarkNet19, DarkNet19Config, scaled_channels
from ledgepose.models.yolov2 import (
    DecodedYOLOv2,
    LossConfig,
    YOLOv2,
    YOLOv2Config,
    batched_nms,
    box_iou,
    decode,
    encode_targets,
    generalized_iou,
    nms,
    postprocess,
    reorg,
    yolo_loss,
)


def _reorg_reference(x: np.ndarray, stride: int) -> np.ndarray:
    """Literal port of darknet's reorg_cpu(x, w, h, c, batch, stride, forward=0, out)."""
    b_, c, h, w = x.shape
    flat_in = x.ravel()
    out = np.zeros_like(flat_in)
    out_c = c // (stride * stride)
    for b in range(b_):
        for k in range(c):
            for j in range(h):
                for i in range(w):
                    in_index = i + w * (j + h * (k + c * b))
                    c2 = k % out_c
                    offset = k // out_c
                    w2 = i * stride + offset % stride
                    h2 = j * stride + offset // stride
                    out_index = w2 + w * stride * (h2 + h * stride * (c2 + out_c * b))
                    out[in_index] = flat_in[out_index]
    return out.reshape(b_, c * stride * stride, h // stride, w // stride)


def test_reorg_hand_computed_example():
    x = torch.arange(16, dtype=torch.float32).reshape(1, 4, 2, 2)
    expected = [0, 2, 8, 10, 1, 3, 9, 11, 4, 6, 12, 14, 5, 7, 13, 15]  # worked out by hand
    got = reorg(x)
    assert got.shape == (1, 16, 1, 1)
    assert got.flatten().tolist() == expected
    # ... and it is not pixel_unshuffle (whose order here is simply 0..15)
    assert torch.nn.functional.pixel_unshuffle(x, 2).flatten().tolist() == list(range(16))


@pytest.mark.parametrize("shape", [(1, 8, 4, 4), (2, 16, 6, 4), (1, 4, 8, 2)])
def test_reorg_matches_darknet_loop(shape):
    x = torch.randn(*shape)
    np.testing.assert_array_equal(reorg(x).numpy(), _reorg_reference(x.numpy(), 2))


def test_reorg_rejects_indivisible():
    with pytest.raises(ValueError, match="shape"):
        reorg(torch.zeros(1, 6, 4, 4))


@pytest.mark.parametrize("hw", [(64, 96), (96, 128), (128, 64), (160, 224)])
def test_yolov2_output_shapes(hw):
    cfg = YOLOv2Config(width=0.125)
    m = YOLOv2(cfg).eval()
    with torch.no_grad():
        y = m(torch.rand(2, 1, *hw))
    assert y.shape == (2, 5 * (5 + 1 + 2), hw[0] // 32, hw[1] // 32)
    boxes, scores, labels, angles = DecodedYOLOv2(m)(torch.rand(1, 1, *hw))
    n = 5 * (hw[0] // 32) * (hw[1] // 32)
    assert boxes.shape == (1, n, 4) and scores.shape == angles.shape == labels.shape == (1, n)
    assert ((angles >= 0) & (angles < 180)).all() and ((scores >= 0) & (scores <= 1)).all()


def test_darknet19_table2_structure():
    net = DarkNet19(DarkNet19Config(width=1.0, in_channels=3, num_classes=1000))
    convs = [m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
    # 18 conv layers of Table II + the 1000-way 1x1 classifier = the 19 of DarkNet-19
    assert len(convs) == 19
    assert [c.out_channels for c in convs] == [
        32, 64, 128, 64, 128, 256, 128, 256, 512, 256, 512, 256, 512,
        1024, 512, 1024, 512, 1024, 1000]
    assert [c.kernel_size[0] for c in convs[:18]] == [3, 3, 3, 1, 3, 3, 1, 3, 3, 1, 3, 1, 3,
                                                      3, 1, 3, 1, 3]
    assert sum(isinstance(m, torch.nn.MaxPool2d) for m in net.modules()) == 5
    assert all(isinstance(m.negative_slope, float) and m.negative_slope == 0.1
               for m in net.modules() if isinstance(m, torch.nn.LeakyReLU))
    c4, c5 = net(torch.rand(1, 3, 224, 224))
    assert c4.shape == (1, 512, 14, 14) and c5.shape == (1, 1024, 7, 7)
    assert net.classify(torch.rand(2, 3, 64, 64)).shape == (2, 1000)


def test_width_multiplier_rounds_to_eight():
    assert scaled_channels(32, 0.25) == 8 and scaled_channels(1024, 0.25) == 256
    assert scaled_channels(32, 0.1) == 8


def _raw_for(targets: torch.Tensor, anchors: torch.Tensor, grid_hw: tuple[int, int],
             num_classes: int = 1) -> torch.Tensor:
    """A head output that predicts exactly ``targets`` (inverse of decode)."""
    k = 5 + num_classes + 2
    b = targets.shape[0]
    a = anchors.shape[0]
    raw = torch.full((b, a, k, *grid_hw), 0.0)
    raw[:, :, 4] = -12.0
    enc = encode_targets(targets, anchors, grid_hw)
    for n in range(len(enc["b"])):
        bi, ai, j, i = (int(enc[key][n]) for key in ("b", "a", "j", "i"))
        txy = enc["txy"][n].clamp(1e-6, 1 - 1e-6)
        raw[bi, ai, 0:2, j, i] = torch.log(txy / (1 - txy))
        raw[bi, ai, 2:4, j, i] = enc["twh"][n]
        raw[bi, ai, 4, j, i] = 12.0
        raw[bi, ai, 6:8, j, i] = enc["sc"][n]
    return raw.reshape(b, a * k, *grid_hw)


def test_encode_decode_round_trip():
    anchors = torch.tensor([[1.0, 1.0], [3.0, 1.0], [1.0, 3.0]])
    targets = torch.tensor([[[0, 10.0, 20.0, 100.0, 60.0, 30.0], [0, 120, 5, 150, 90, 95.0]],
                            [[0, 40.0, 40.0, 60.0, 120.0, 179.0], [-1, -1, -1, -1, -1, -1]]])
    raw = _raw_for(targets, anchors, (4, 6))
    boxes, scores, _, angles = decode(raw, anchors, 1)
    for b in range(2):
        for row in targets[b][targets[b, :, 0] >= 0]:
            best = int(torch.argmax(box_iou(row[None, 1:5], boxes[b])[0] * scores[b]))
            torch.testing.assert_close(boxes[b, best], row[1:5], atol=1e-3, rtol=0)
            assert abs(float(angles[b, best]) - float(row[5])) < 1e-3
            assert float(scores[b, best]) > 0.99
    assert int((scores > 0.5).sum()) == 3


def _nms_reference(boxes: np.ndarray, scores: np.ndarray, thr: float) -> list[int]:
    order = sorted(range(len(scores)), key=lambda i: (-scores[i], i))
    keep: list[int] = []
    for i in order:
        ok = True
        for k in keep:
            xx1, yy1 = max(boxes[i, 0], boxes[k, 0]), max(boxes[i, 1], boxes[k, 1])
            xx2, yy2 = min(boxes[i, 2], boxes[k, 2]), min(boxes[i, 3], boxes[k, 3])
            inter = max(0.0, xx2 - xx1) * max(0.0, yy2 - yy1)
            area = lambda b: (b[2] - b[0]) * (b[3] - b[1])  # noqa: E731
            if inter / (area(boxes[i]) + area(boxes[k]) - inter) > thr:
                ok = False
                break
        if ok:
            keep.append(i)
    return keep


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("thr", [0.3, 0.5, 0.7])
def test_nms_matches_brute_force(seed, thr):
    rng = np.random.default_rng(seed)
    n = 60
    xy = rng.uniform(0, 100, (n, 2))
    wh = rng.uniform(5, 40, (n, 2))
    boxes = np.concatenate([xy, xy + wh], 1).astype(np.float32)
    scores = rng.uniform(0, 1, n).astype(np.float32)
    got = nms(torch.from_numpy(boxes), torch.from_numpy(scores), thr).tolist()
    assert got == _nms_reference(boxes.astype(np.float64), scores.astype(np.float64), thr)


def test_nms_empty_and_batched_labels():
    assert nms(torch.zeros(0, 4), torch.zeros(0), 0.5).shape == (0,)
    boxes = torch.tensor([[0, 0, 10, 10], [0, 0, 10, 10.0]])
    scores = torch.tensor([0.9, 0.8])
    assert batched_nms(boxes, scores, torch.tensor([0, 0]), 0.5).tolist() == [0]
    assert sorted(batched_nms(boxes, scores, torch.tensor([0, 1]), 0.5).tolist()) == [0, 1]


def test_postprocess_best_first_and_threshold():
    boxes = torch.tensor([[[0, 0, 10, 10], [1, 1, 11, 11], [50, 50, 60, 60.0]]])
    scores = torch.tensor([[0.5, 0.9, 0.1]])
    out = postprocess(boxes, scores, torch.zeros(1, 3, dtype=torch.long), torch.zeros(1, 3),
                      score_threshold=0.2, iou_threshold=0.45)
    assert out[0]["scores"].tolist() == [pytest.approx(0.9)]


def _loss_case():
    anchors = torch.tensor([[1.0, 1.0], [2.0, 2.0]])
    targets = torch.tensor([[[0, 32.0, 32.0, 96.0, 96.0, 45.0]]])  # 2x2 cells at (1..3)
    return anchors, targets


def test_loss_is_small_for_a_perfect_prediction():
    anchors, targets = _loss_case()
    raw = _raw_for(targets, anchors, (4, 4))
    loss, parts = yolo_loss(raw, targets, anchors, 1, seen_images=10**6,
                            config=LossConfig(rescore=False))
    assert float(loss) < 1e-3, parts


def test_loss_ignore_threshold_spares_good_non_responsible_boxes():
    anchors, targets = _loss_case()
    raw = _raw_for(targets, anchors, (4, 4)).reshape(1, 2, 8, 4, 4)
    # The other anchor at the same cell predicts the box 10% larger (IoU 0.83), confidently.
    enc = encode_targets(targets, anchors, (4, 4))
    other, j, i = 1 - int(enc["a"][0]), int(enc["j"][0]), int(enc["i"][0])
    raw[0, other, :4, j, i] = raw[0, 1 - other, :4, j, i]
    raw[0, other, 2:4, j, i] += torch.log(anchors[1 - other] / anchors[other]) + math.log(1.1)
    raw[0, other, 4, j, i] = 12.0
    raw = raw.reshape(1, 16, 4, 4)
    _, lax = yolo_loss(raw, targets, anchors, 1, 10**6, LossConfig(ignore_threshold=0.6))
    _, strict = yolo_loss(raw, targets, anchors, 1, 10**6, LossConfig(ignore_threshold=0.9))
    assert lax["noobj"] < 1e-6 and strict["noobj"] > 0.9


def test_loss_prior_warmup_only_early():
    anchors, targets = _loss_case()
    raw = torch.randn(1, 16, 4, 4)
    _, early = yolo_loss(raw, targets, anchors, 1, seen_images=0)
    _, late = yolo_loss(raw, targets, anchors, 1, seen_images=12800)
    assert early["prior"] > 0 and late["prior"] == 0


def test_loss_skips_unknown_angles_and_handles_negatives():
    anchors, targets = _loss_case()
    raw = torch.randn(2, 16, 4, 4)
    t = torch.cat([targets, torch.full((1, 1, 6), -1.0)])
    t_nan = t.clone()
    t_nan[0, 0, 5] = math.nan
    loss, parts = yolo_loss(raw, t_nan, anchors, 1)
    assert torch.isfinite(loss) and parts["angle"] == 0
    assert yolo_loss(raw, t, anchors, 1)[1]["angle"] > 0
    neg = torch.full((2, 1, 6), -1.0)
    loss, parts = yolo_loss(raw, neg, anchors, 1)
    assert torch.isfinite(loss) and parts["coord"] == 0 and parts["noobj"] > 0


def test_generalized_iou_hand_values():
    a = torch.tensor([[0.0, 0.0, 2.0, 2.0], [0.0, 0.0, 2.0, 2.0], [0.0, 0.0, 1.0, 1.0]])
    b = torch.tensor([[0.0, 0.0, 2.0, 2.0], [1.0, 0.0, 3.0, 2.0], [2.0, 0.0, 3.0, 1.0]])
    # identical: 1; half overlap: IoU 2/6, hull 6 = union; disjoint: 0 - (3 - 2) / 3
    assert torch.allclose(generalized_iou(a, b), torch.tensor([1.0, 1 / 3, -1 / 3]))
    assert torch.allclose(generalized_iou(a, b)[:2], box_iou(a, b).diagonal()[:2])


def test_loss_giou_term_only_when_asked_and_it_pulls_a_thin_box_across():
    anchors, targets = _loss_case()
    targets = torch.tensor([[[0, 8.0, 40.0, 120.0, 48.0, 0.0]]])  # 112 x 8 px, horizontal
    raw = _raw_for(targets, anchors, (4, 4)).reshape(1, 2, 8, 4, 4)
    enc = encode_targets(targets, anchors, (4, 4))
    a, j, i = int(enc["a"][0]), int(enc["j"][0]), int(enc["i"][0])
    raw[0, a, 1, j, i] += 0.3  # the centre a few pixels off across the box
    raw = raw.reshape(1, 16, 4, 4).requires_grad_(True)
    off_loss, off = yolo_loss(raw, targets, anchors, 1, 10**6)
    on_loss, on = yolo_loss(raw, targets, anchors, 1, 10**6, LossConfig(giou_scale=2.0))
    assert off["giou"] == 0 and on["giou"] > 0.1
    assert float((on_loss - off_loss).detach()) == pytest.approx(on["giou"], rel=1e-5)
    (grad,) = torch.autograd.grad(on_loss - off_loss, raw)
    ty = grad.reshape(1, 2, 8, 4, 4)[0, a, 1, j, i]
    assert ty > 0  # descending moves the centre back toward the truth


def test_loss_falls_on_tiny_overfit_batch():
    torch.manual_seed(0)
    x = torch.rand(4, 1, 64, 96) * 0.2
    targets = torch.full((4, 1, 6), -1.0)
    for b in range(4):
        x0 = 8 + 16 * b
        x[b, 0, 4:60, x0:x0 + 8] = 0.9  # a bright vertical strip
        targets[b, 0] = torch.tensor([0, x0 - 0.5, 3.5, x0 + 7.5, 59.5, 90.0])
    m = YOLOv2(YOLOv2Config(width=0.125, anchors=((0.5, 1.8), (1.0, 1.0))))
    opt = torch.optim.AdamW(m.parameters(), 3e-3)
    first = None
    for _ in range(40):
        loss, _ = yolo_loss(m(x), targets, m.anchors, 1, seen_images=10**6)
        opt.zero_grad()
        loss.backward()
        opt.step()
        first = float(loss.detach()) if first is None else first
    assert float(loss.detach()) < 0.2 * first
