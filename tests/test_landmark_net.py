from __future__ import annotations

import pytest
import torch
from ledgepose.models.landmark_net import (
    DEFAULT_CONFIG,
    PAPER_CONFIG,
    LandmarkNet,
    LandmarkNetConfig,
    box_iou,
    build_targets,
    count_parameters,
    decode_landmarks,
    fuse_bn,
    landmark_loss,
)


@pytest.mark.parametrize("batch", [1, 3])
def test_shapes_follow_the_paper(batch):
    net = LandmarkNet().eval()
    x = torch.rand(batch, 3, 224, 224)
    c1 = net.c1(x)
    c2 = net.c2(c1)
    c3 = net.c3(c2)
    c4 = net.c4(c3)
    assert c1.shape[1:] == (16, 56, 56) and c2.shape[1:] == (32, 28, 28)
    assert c3.shape[1:] == (64, 14, 14) and c4.shape[1:] == (128, 7, 7)
    assert net(x).shape == (batch, 7, 7, 15)


def test_c2_c3_are_serial_squeeze_blocks():
    net = LandmarkNet()
    kernels = [m.kernel_size for m in net.c2.modules() if isinstance(m, torch.nn.Conv2d)]
    assert kernels == [(1, 1), (3, 3), (1, 1)]


def test_parameter_counts():
    assert count_parameters(LandmarkNet(PAPER_CONFIG)) > 25_000_000  # FC1 6272 x 4096 alone
    assert count_parameters(LandmarkNet(DEFAULT_CONFIG)) < 1_500_000
    assert PAPER_CONFIG.fc_features == 4096


def test_bad_config():
    with pytest.raises(ValueError, match="input_px"):
        LandmarkNet(LandmarkNetConfig(input_px=200))


def test_fuse_bn_keeps_outputs():
    torch.manual_seed(0)
    net = LandmarkNet()
    net.train()
    for _ in range(3):  # give BN non-trivial running statistics
        net(torch.rand(4, 3, 224, 224))
    net.eval()
    x = torch.rand(2, 3, 224, 224)
    with torch.no_grad():
        ref = net(x)
        fused = fuse_bn(net)(x)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
    assert torch.allclose(ref, fused, atol=1e-4)


def test_targets_and_decode_round_trip():
    boxes = torch.tensor([[0.10, 0.20, 0.30, 0.50], [0.6, 0.6, 0.95, 0.9]])
    cell, target, has = build_targets(boxes, torch.tensor([2, -1]))
    assert cell.tolist() == [2 * 7 + 1, 5 * 7 + 5] and has.tolist() == [True, False]
    # write the target into a raw tensor as logits and decode it back
    raw = torch.full((1, 7, 7, 15), -12.0)
    row, col = divmod(int(cell[0]), 7)
    t = target[0].clamp(1e-4, 1 - 1e-4)
    raw[0, row, col, :4] = torch.log(t / (1 - t))
    raw[0, row, col, 4] = 12.0
    raw[0, row, col, 10 + 2] = 12.0
    box, score, cls = decode_landmarks(raw)
    assert torch.allclose(box[0], boxes[0], atol=1e-3)
    assert int(cls[0].argmax()) == 2 and score[0] > 0.99


def test_box_iou():
    a = torch.tensor([0.0, 0.0, 2.0, 2.0])
    assert box_iou(a, a) == pytest.approx(1.0)
    assert box_iou(a, torch.tensor([1.0, 0.0, 3.0, 2.0])) == pytest.approx(1 / 3)
    assert box_iou(a, torch.tensor([5.0, 5.0, 6.0, 6.0])) == 0.0


def test_loss_parts_and_negatives():
    torch.manual_seed(0)
    raw = torch.randn(4, 7, 7, 15)
    boxes = torch.tensor([[0.1, 0.1, 0.4, 0.4]] * 4)
    parts = landmark_loss(raw, boxes, torch.tensor([0, 1, -1, -1]))
    assert set(parts) == {"loss", "coord", "obj", "noobj", "cls"}
    assert all(torch.isfinite(v) for v in parts.values())
    only_neg = landmark_loss(raw, boxes, torch.tensor([-1, -1, -1, -1]))
    assert only_neg["coord"] == 0 and only_neg["cls"] == 0 and only_neg["obj"] == 0


def test_loss_falls_on_a_tiny_batch():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # 2 threads on 2 busy cores run 50x slower than 1 here
    try:
        _fit_tiny_batch()
    finally:
        torch.set_num_threads(threads)


def _fit_tiny_batch():
    torch.manual_seed(0)
    net = LandmarkNet(LandmarkNetConfig(fc_features=64, dropout=0.0))
    x = torch.rand(4, 3, 224, 224)
    boxes = torch.tensor([[0.1, 0.1, 0.4, 0.4], [0.5, 0.2, 0.9, 0.6], [0.3, 0.3, 0.5, 0.5],
                          [0, 0, 0, 0]])
    classes = torch.tensor([0, 3, 4, -1])
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    first = None
    for _ in range(30):
        loss = landmark_loss(net(x), boxes, classes)["loss"]
        first = first if first is not None else loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.25 * first


def test_candidates_are_distinct_and_start_with_the_best():
    from ledgepose.models.landmark_net import landmark_candidates

    torch.manual_seed(0)
    raw = torch.randn(3, 7, 7, 15) * 2
    boxes, scores, cls = landmark_candidates(raw, 5)
    b0, s0, c0 = decode_landmarks(raw)
    assert boxes.shape == (3, 5, 4) and scores.shape == (3, 5) and cls.shape == (3, 5, 5)
    assert torch.allclose(boxes[:, 0], b0) and torch.allclose(scores[:, 0], s0)
    assert torch.allclose(cls[:, 0], c0)
    assert (scores[:, :-1] >= scores[:, 1:]).all()  # best first
    for i in range(3):
        for a in range(5):
            for b in range(a + 1, 5):
                assert float(box_iou(boxes[i, a], boxes[i, b])) <= 0.3
    # one confident box in an otherwise empty output comes first; asking for more boxes
    # than the 98 the grid holds pads with score -1
    one = torch.full((1, 7, 7, 15), -12.0)
    one[0, 3, 4, :4] = 0.0
    one[0, 3, 4, 4] = 12.0
    one[0, 3, 4, 10] = 12.0
    b, s, _ = landmark_candidates(one, 100, iou_threshold=1.0)
    assert s[0, 0] > 0.99 and (s[0, 1:98] < 1e-4).all() and (s[0, 98:] == -1).all()
    assert torch.allclose(b[0, 0], torch.tensor([4.5 / 7 - 0.125, 3.5 / 7 - 0.125,
                                                 4.5 / 7 + 0.125, 3.5 / 7 + 0.125]))
