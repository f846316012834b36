"""Pre-processing (percentile normalisation, letterbox + inverse box map) and augmentation
(boxes and ledge angles carried through)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ledgepose.augment import (
    AugmentConfig,
    Augmenter,
    angle_difference_deg,
    keypoints_to_targets,
    resize_batch,
    targets_to_keypoints,
)
from ledgepose.preprocess import (
    PreprocessConfig,
    boxes_from_network,
    boxes_to_network,
    letterbox,
    letterbox_params,
    normalize_batch,
    preprocess_frames,
)


def test_normalize_percentiles_and_flat():
    x = torch.arange(10000, dtype=torch.float32).reshape(1, 1, 100, 100)
    y = normalize_batch(torch.cat([x, torch.full_like(x, 7.0)]))
    assert y.shape == (2, 1, 100, 100)
    assert float(y[0].min()) == 0.0 and float(y[0].max()) == 1.0
    assert abs(float((y[0] > 0.5).float().mean()) - 0.5) < 0.01
    assert float(y[1].abs().max()) == 0.0  # a flat frame maps to zeros
    z = torch.rand(1, 1, 50, 60) * 1e4  # alone (nothing to zero) as beside a flat frame
    both = normalize_batch(torch.cat([z, torch.full_like(z, 3.0)]))
    assert torch.equal(normalize_batch(z)[0], both[0]) and float(both[1].abs().max()) == 0.0


def test_normalize_ignores_nonfinite():
    x = torch.rand(1, 1, 32, 32)
    x[0, 0, :4] = float("nan")
    x[0, 0, 4, :] = float("inf")
    y = normalize_batch(x)
    assert torch.isfinite(y).all() and float(y[0, 0, :5].abs().max()) == 0.0


@pytest.mark.parametrize("src, out", [((288, 382), (288, 384)), ((120, 160), (192, 256)),
                                      ((512, 640), (288, 384)), ((300, 100), (96, 128))])
def test_letterbox_geometry_and_inverse(src, out):
    x = torch.rand(2, 1, *src)
    y, params = letterbox(x, out)
    assert y.shape == (2, 1, *out) and params.shape == (2, 3)
    s, px, py = letterbox_params(src, out)
    assert round(src[0] * s) <= out[0] and round(src[1] * s) <= out[1]
    boxes = torch.tensor([[[-0.5, -0.5, src[1] - 0.5, src[0] - 0.5], [3.0, 4.0, 20.0, 30.0]]])
    boxes = boxes.repeat(2, 1, 1)
    net = boxes_to_network(boxes, params)
    # the whole frame maps to the un-padded region of the canvas
    torch.testing.assert_close(net[0, 0, :2], torch.tensor([px - 0.5, py - 0.5]))
    torch.testing.assert_close(boxes_from_network(net, params), boxes, atol=1e-4, rtol=0)


def test_letterbox_moves_content_with_boxes():
    frame = np.zeros((120, 160), np.float32)
    frame[40:60, 100:130] = 1.0  # pixels 100..129 x 40..59 -> box (99.5, 39.5, 129.5, 59.5)
    x, params = preprocess_frames([frame], PreprocessConfig(input_hw=(288, 384)))
    net = boxes_to_network(torch.tensor([[[99.5, 39.5, 129.5, 59.5]]]), params)[0, 0]
    ys, xs = torch.nonzero(x[0, 0] > 0.5, as_tuple=True)
    assert abs(float(xs.min()) - 0.5 - float(net[0])) < 1.0
    assert abs(float(xs.max()) + 0.5 - float(net[2])) < 1.0
    assert abs(float(ys.min()) - 0.5 - float(net[1])) < 1.0


def test_preprocess_accepts_kinds_and_rejects_bad_input():
    u16 = (np.random.default_rng(0).uniform(2000, 3000, (288, 382))).astype(np.uint16)
    rgb = np.stack([u16 % 256] * 3, -1).astype(np.uint8)
    x, params = preprocess_frames([u16, u16.astype(np.float32) / 10, rgb, (u16 // 16)
                                   .astype(np.uint8)])
    assert x.shape == (4, 1, 288, 384) and x.dtype == torch.float32
    assert 0.0 <= float(x.min()) and float(x.max()) <= 1.0
    with pytest.raises(ValueError, match="empty"):
        preprocess_frames([])
    with pytest.raises(TypeError, match="frames\\[1\\]"):
        preprocess_frames([u16, np.zeros((10, 10), bool)])
    with pytest.raises(ValueError, match="shape"):
        preprocess_frames([np.zeros((4, 5, 6, 7), np.float32)])
    with pytest.raises(ValueError, match="finite"):
        preprocess_frames([np.full((20, 20), np.nan, np.float32)])


def _targets(angle: float) -> torch.Tensor:
    return torch.tensor([[[0, 40.0, 20.0, 140.0, 60.0, angle]], [[-1, -1, -1, -1, -1, -1.0]]])


def test_keypoints_round_trip_identity():
    for angle in (0.0, 10.0, 30.0, 60.0, 95.0, 170.0, float("nan")):
        t = _targets(angle)
        back = keypoints_to_targets(targets_to_keypoints(t), t, (96, 160))
        torch.testing.assert_close(back, t, atol=1e-3, rtol=0, equal_nan=True)


def test_keypoints_follow_a_rotation():
    t = _targets(20.0)
    kp = targets_to_keypoints(t)
    c = torch.tensor([80.0, 40.0])
    phi = math.radians(30.0)  # +30 deg in (u right, v down) pixels
    rot = torch.tensor([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    out = keypoints_to_targets((kp - c) @ rot.T + c, t, (400, 400))
    assert float(angle_difference_deg(out[0, 0, 5], torch.tensor(50.0))) < 1e-3


def test_hflip_moves_box_and_angle():
    cfg = AugmentConfig(rotation_deg=0.0, scale=(1.0, 1.0), translate_frac=0.0, hflip_p=1.0,
                        vflip_p=0.0, photometric_p=0.0, noise_p=0.0, blur_p=0.0, erase_p=0.0,
                        invert_p=0.0)
    aug = Augmenter(cfg)
    aug.geometric[0].p = 0.0  # no affine at all
    x = torch.zeros(2, 1, 96, 160)
    x[0, 0, 20:60, 40:140] = 1.0
    t = _targets(30.0)
    y, t2 = aug(x, t)
    assert torch.equal(y[0, 0], torch.flip(x[0, 0], dims=[-1]))
    assert abs(float(t2[0, 0, 1]) - (159 - 140)) < 1.01
    assert abs(float(t2[0, 0, 3]) - (159 - 40)) < 1.01
    assert float(angle_difference_deg(t2[0, 0, 5], torch.tensor(150.0))) < 1e-3
    assert float(t2[1, 0, 0]) == -1  # padding stays padding


def test_random_augment_keeps_targets_valid():
    torch.manual_seed(0)
    x = torch.rand(8, 1, 96, 128)
    t = torch.tensor([[[0, 10.0, 10.0, 100.0, 40.0, 15.0]]]).repeat(8, 1, 1)
    y, t2 = Augmenter()(x, t)
    assert y.shape == x.shape and 0 <= float(y.min()) and float(y.max()) <= 1
    valid = t2[..., 0] >= 0
    assert valid.any()
    v = t2[valid]
    assert (v[:, 1] >= 0).all() and (v[:, 3] <= 127).all() and (v[:, 2] >= 0).all()
    assert (v[:, 3] > v[:, 1]).all() and ((v[:, 5] >= 0) & (v[:, 5] < 180)).all()


def test_resize_batch_maps_boxes_and_angles():
    x = torch.rand(1, 1, 96, 128)
    t = torch.tensor([[[0, 10.0, 10.0, 50.0, 50.0, 45.0]]])
    y, t2 = resize_batch(x, t, (96, 256))  # stretch u by 2
    assert y.shape == (1, 1, 96, 256)
    torch.testing.assert_close(t2[0, 0, 1:5], torch.tensor([20.5, 10.0, 100.5, 50.0]))
    assert abs(float(t2[0, 0, 5]) - math.degrees(math.atan2(1.0, 2.0))) < 1e-3
