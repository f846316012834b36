"""Training augmentation on batches with ``kornia.augmentation``; boxes and ledge-axis angles
are carried through every geometric step.

Targets are padded tensors ``(B, M, 6)`` with rows ``(class, x1, y1, x2, y2, angle_deg)``
in pixels of the batch images; ``class < 0`` marks padding and ``angle_deg`` is NaN when
unknown (labels without an angle). Each object travels as keypoints: the four corners of
the thin strip its box and angle describe (the box corners when the strip is ill-posed,
near 45 degrees or without an angle), its centre and a point along its axis. After the
transforms, the box is the clipped bound of the corners and the angle is the direction
centre -> axis point, so rotations, flips and scaling all move the angle correctly.
"""

from __future__ import annotations

from dataclasses import dataclass

import kornia.augmentation as K
import torch

from ledgepose.checks import describe

__all__ = ["AugmentConfig", "Augmenter", "resize_batch", "targets_to_keypoints",
           "keypoints_to_targets"]

_KP = 6  # keypoints per object: 4 corners, centre, axis point
_AXIS_PX = 16.0


@dataclass(frozen=True)
class AugmentConfig:
    """Augmentation strengths (probabilities ``*_p``; ranges as ``(lo, hi)``).

    Args:
        rotation_deg: uniform rotation in [-r, r]. scale: zoom range. translate_frac:
            shift as a fraction of the size. hflip_p, vflip_p: flip probabilities.
        brightness, contrast, gamma: exposure/contrast jitter ranges (kornia factors).
        noise_std: Gaussian noise std in [0, 1] units. blur_sigma_px: Gaussian blur range.
        erase_p, erase_scale: random erasing (occlusion) probability and area fraction.
        invert_p: invert the image (a cold ledge on a warm roof and vice versa).
        min_visible: drop an object whose clipped box keeps less than this fraction.
    """

    rotation_deg: float = 12.0
    scale: tuple[float, float] = (0.75, 1.25)
    translate_frac: float = 0.1
    hflip_p: float = 0.5
    vflip_p: float = 0.5
    brightness: tuple[float, float] = (0.85, 1.15)
    contrast: tuple[float, float] = (0.7, 1.3)
    gamma: tuple[float, float] = (0.7, 1.4)
    photometric_p: float = 0.8
    noise_std: float = 0.03
    noise_p: float = 0.5
    blur_sigma_px: tuple[float, float] = (0.1, 1.5)
    blur_p: float = 0.3
    erase_p: float = 0.3
    erase_scale: tuple[float, float] = (0.01, 0.05)
    invert_p: float = 0.15
    min_visible: float = 0.4


def _strip_corners(box: torch.Tensor, angle_deg: torch.Tensor) -> torch.Tensor:
    """Corners ``(K, 4, 2)`` of the strip inside ``box`` along ``angle_deg`` (box corners when
    the strip is not well determined)."""
    x1, y1, x2, y2 = box.unbind(-1)
    bw, bh = x2 - x1, y2 - y1
    t = torch.deg2rad(torch.nan_to_num(angle_deg, nan=0.0))
    c, s = t.cos(), t.sin()
    ac, as_ = c.abs(), s.abs()
    det = ac * ac - as_ * as_
    ok = torch.isfinite(angle_deg) & (det.abs() > 0.3)
    det = torch.where(ok, det, torch.ones_like(det))
    length = (bw * ac - bh * as_) / det
    width = (bh * ac - bw * as_) / det
    ok &= (length > 0) & (width > 0.5)
    cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
    u = torch.stack([c, s], -1) * (length / 2)[:, None]
    n = torch.stack([-s, c], -1) * (width / 2)[:, None]
    ctr = torch.stack([cx, cy], -1)
    strip = torch.stack([ctr + u + n, ctr + u - n, ctr - u - n, ctr - u + n], 1)
    corners = torch.stack([torch.stack([x1, y1], -1), torch.stack([x2, y1], -1),
                           torch.stack([x2, y2], -1), torch.stack([x1, y2], -1)], 1)
    return torch.where(ok[:, None, None], strip, corners)


def targets_to_keypoints(targets: torch.Tensor) -> torch.Tensor:
    """``(B, M, 6)`` targets -> ``(B, M * 6, 2)`` keypoints (see module docstring)."""
    b, m, _ = targets.shape
    flat = targets.reshape(-1, 6).float()
    corners = _strip_corners(flat[:, 1:5], flat[:, 5])
    ctr = (flat[:, 1:3] + flat[:, 3:5]) / 2
    t = torch.deg2rad(torch.nan_to_num(flat[:, 5], nan=0.0))
    axis = ctr + _AXIS_PX * torch.stack([t.cos(), t.sin()], -1)
    kp = torch.cat([corners, ctr[:, None], axis[:, None]], 1)
    return kp.reshape(b, m * _KP, 2)


def keypoints_to_targets(kp: torch.Tensor, targets: torch.Tensor, hw: tuple[int, int],
                         min_visible: float = 0.4) -> torch.Tensor:
    """Inverse of :func:`targets_to_keypoints` after a transform: boxes clipped to ``hw``;
    objects keeping less than ``min_visible`` of their box area become padding."""
    b, m, _ = targets.shape
    kp = kp.reshape(b, m, _KP, 2)
    lo, hi = kp[:, :, :4].amin(2), kp[:, :, :4].amax(2)
    h, w = hw
    box = torch.cat([lo, hi], -1)
    clipped = torch.stack([box[..., 0].clamp(0, w - 1), box[..., 1].clamp(0, h - 1),
                           box[..., 2].clamp(0, w - 1), box[..., 3].clamp(0, h - 1)], -1)
    area = (box[..., 2:] - box[..., :2]).clamp(min=0).prod(-1)
    area_c = (clipped[..., 2:] - clipped[..., :2]).clamp(min=0).prod(-1)
    d = kp[:, :, 5] - kp[:, :, 4]
    angle = torch.remainder(torch.rad2deg(torch.atan2(d[..., 1], d[..., 0])), 180.0)
    angle = torch.where(torch.isfinite(targets[..., 5]), angle, targets[..., 5])
    keep = (targets[..., 0] >= 0) & (area_c >= min_visible * area.clamp(min=1e-6)) & (
        (clipped[..., 2:] - clipped[..., :2]).amin(-1) >= 2.0)
    out = torch.cat([targets[..., :1], clipped, angle[..., None]], -1)
    return torch.where(keep[..., None], out, torch.full_like(out, -1.0))


def resize_batch(images: torch.Tensor, targets: torch.Tensor, out_hw: tuple[int, int],
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """Resize a batch (aspect may change) and map boxes and angles with it (multi-scale)."""
    h, w = images.shape[-2:]
    if (h, w) == tuple(out_hw):
        return images, targets
    sx, sy = out_hw[1] / w, out_hw[0] / h
    out = torch.nn.functional.interpolate(images, size=tuple(out_hw), mode="bilinear",
                                          align_corners=False, antialias=sx < 1 or sy < 1)
    t = targets.clone()
    valid = t[..., 0] >= 0
    scale = torch.tensor([sx, sy, sx, sy], dtype=t.dtype)
    t[..., 1:5] = torch.where(valid[..., None], (t[..., 1:5] + 0.5) * scale - 0.5, t[..., 1:5])
    ang = torch.deg2rad(t[..., 5])
    new = torch.rad2deg(torch.atan2(sy * ang.sin(), sx * ang.cos())) % 180.0
    t[..., 5] = torch.where(valid, new, t[..., 5])
    return out, t


class Augmenter:
    """Random photometric + geometric augmentation of a training batch.

    ``aug(images, targets) -> (images, targets)``; images ``(B, 1, H, W)`` float in [0, 1]
    (clamped after noise), targets ``(B, M, 6)`` as in the module docstring.
    """

    def __init__(self, config: AugmentConfig = AugmentConfig()) -> None:
        c = config
        self.config = c
        self.geometric = K.AugmentationSequential(
            K.RandomAffine(degrees=c.rotation_deg, translate=(c.translate_frac, c.translate_frac),
                           scale=c.scale, p=0.9, padding_mode="zeros"),
            K.RandomHorizontalFlip(p=c.hflip_p),
            K.RandomVerticalFlip(p=c.vflip_p),
            data_keys=["input", "keypoints"],
        )
        self.photometric = K.AugmentationSequential(
            K.RandomBrightness(c.brightness, p=c.photometric_p),
            K.RandomContrast(c.contrast, p=c.photometric_p),
            K.RandomGamma(c.gamma, p=c.photometric_p),
            K.RandomGaussianBlur((5, 5), c.blur_sigma_px, p=c.blur_p),
            K.RandomGaussianNoise(std=c.noise_std, p=c.noise_p),
            K.RandomInvert(p=c.invert_p),
            K.RandomErasing(scale=c.erase_scale, value=0.5, p=c.erase_p),
            data_keys=["input"],
        )

    def __call__(self, images: torch.Tensor, targets: torch.Tensor,
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        if images.ndim != 4 or targets.ndim != 3 or targets.shape[-1] != 6:
            raise ValueError(f"images must be (B, 1, H, W) and targets (B, M, 6), got "
                             f"{describe(images)} and {describe(targets)}")
        hw = tuple(images.shape[-2:])
        if targets.shape[1]:
            kp = targets_to_keypoints(targets)
            images, kp = self.geometric(images, kp)
            targets = keypoints_to_targets(kp, targets, hw, self.config.min_visible)
        else:
            images = self.geometric(images, torch.zeros(images.shape[0], 0, 2))[0]
        images = self.photometric(images).clamp(0.0, 1.0)
        return images, targets


def angle_difference_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Smallest difference between axis angles (mod 180), in [0, 90]."""
    d = torch.remainder(a - b, 180.0)
    return torch.minimum(d, 180.0 - d)


__all__.append("angle_difference_deg")
