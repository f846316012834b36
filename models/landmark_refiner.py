"""Second-stage landmark refiner: a small CNN that re-looks at the landmark at full resolution.

**Beyond the paper.** The landmark paper (000_*) stops at its single-shot detector. Measured on
our scenes, that detector (FC-128, ``landmark_net_fc128``) reaches only 73-75 % accuracy (label
right and IoU >= 0.5; target 99.5 %), mean IoU 0.61 (target 0.80) and takes the asymmetric
fake for the concentric circles 88 % of the time (target 0 %). Labels are mostly right; the
loss is localisation (median IoU of right labels 0.68) and the fake: frames are resized to
224 x 224, a landmark at 5 m is ~20 px there, regressed through a 7 x 7 grid and a 128-wide
FC bottleneck, and the fake's asymmetry is invisible at that scale. This stage crops a square
around the detector's box from the *original* frame (:func:`crop_square`), resizes it to
``input_px`` and predicts the class again (with a sixth "reject" class: the fake or nothing)
and the board's box inside the crop.

Layout (``input_px = 64``, ``channels = (16, 32, 64, 128)``):

====== ============================================================ ============
stage  operation                                                      output
====== ============================================================ ============
S1..S4 conv 3x3 + BN + leaky 0.1, max-pool 2x2 (one stage per width)  128 x 4 x 4
FC1    fully connected 2048 -> ``fc_features`` + leaky (+ dropout)    fc_features
FC2    fully connected -> 6 class logits + 4 box values               (B, 10)
====== ============================================================ ============

0.36 M parameters (1.4 MB). With ``conv_stride=1`` (conv + pool per stage, the shipped
refiner) 16 M multiply-adds, 0.44 ms per crop on onnxruntime with one thread; with
``conv_stride=2`` (stride-2 convs) 4 M, 0.15 ms. On ``lm_val`` (two passes) the first
reaches 98.2 % accuracy, the second 97.6 % and it took the fake for the circles on the
benchmark (1 %), so the first is shipped.

Conventions: crops are ``(B, 3, S, S)`` RGB float in [0, 1]. Box values are
``(x1, y1, x2, y2)`` as fractions of the crop's extent (0: its left / top edge, 1: its right /
bottom edge), plain (not squashed): a crop around a detector box that was too small cuts the
board, whose true box then lies partly outside [0, 1]. Frame pixels: pixel centres at
integers, pixel ``i`` covers ``[i - 0.5, i + 0.5]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ledgepose.types import LANDMARK_CLASSES

__all__ = [
    "RefinerConfig", "DEFAULT_REFINER_CONFIG", "REFINER_CLASSES", "REJECT", "LandmarkRefiner",
    "crop_square", "crop_to_frame_boxes", "frame_to_crop_boxes", "decode_refiner",
    "refiner_loss", "giou", "box_l1_giou", "normalize_crops",
]

REFINER_CLASSES: tuple[str, ...] = (*LANDMARK_CLASSES, "reject")
REJECT = len(LANDMARK_CLASSES)  # index 5: the fake, or no landmark in the crop


@dataclass(frozen=True)
class RefinerConfig:
    """Refiner configuration.

    Args:
        input_px: side of the square network input in pixels (a multiple of 16).
        context: the crop's side is ``context * max(w, h)`` of the box it is centred on.
        channels: widths of the four conv stages.
        fc_features: width of FC1.
        dropout: dropout after FC1 during training.
        max_supersample: :func:`crop_square` samples at up to this integer factor above
            ``input_px`` and area-averages down (no aliasing when the crop is shrunk).
        conv_stride: 1: each stage is a stride-1 conv then a 2x2 max-pool (16 M
            multiply-adds at 64 px); 2: a stride-2 conv and no pool (4 M, ~4x cheaper).
        normalize: standardise each crop before the first convolution (see
            :func:`normalize_crops`), so that the paper's brightness scale, an affine change
            of every pixel, leaves the crop the network sees unchanged.
    """

    input_px: int = 64
    context: float = 1.6
    channels: tuple[int, ...] = (16, 32, 64, 128)
    fc_features: int = 128
    dropout: float = 0.1
    max_supersample: int = 4
    conv_stride: int = 1
    normalize: bool = False

    def __post_init__(self) -> None:
        if self.input_px < 16 or self.input_px % 16:
            raise ValueError(f"input_px must be a multiple of 16 (>= 16), got {self.input_px}")
        if len(self.channels) != 4:
            raise ValueError(f"channels must hold four widths, got {self.channels}")
        if self.conv_stride not in (1, 2):
            raise ValueError(f"conv_stride must be 1 or 2, got {self.conv_stride}")
        if not self.context > 0:
            raise ValueError(f"context must be > 0, got {self.context}")
        # JSON round trips give lists; keep the dataclass hashable
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))


DEFAULT_REFINER_CONFIG = RefinerConfig()


CROP_STD_FLOOR = 0.004  # added to a crop's standard deviation (about one grey level of 255)


def normalize_crops(x: torch.Tensor) -> torch.Tensor:
    """Per-crop standardisation: ``(x - mean) / (std + 0.004) * 0.25 + 0.5`` with the mean and
    standard deviation of each crop over its channels and pixels.

    One affine map per crop, the same for the three channels, so colours keep their relations
    while brightness and contrast are undone: the paper's brightness scale (``x * b / 50`` at
    ``b <= 50``, ``x + (1 - x) (b - 50) / 50`` above) is such a map, so a board at brightness 10
    or 90 reaches the first convolution as it would at 50, up to 8-bit quantisation and the
    sensor noise, which is amplified with it. The output has mean 0.5 and standard deviation
    about 0.25, the statistics of a typical crop at brightness 50, so weights trained on plain
    ``[0, 1]`` crops are a good start for fine-tuning.

    Shape: ``(B, 3, S, S)`` -> ``(B, 3, S, S)``.
    """
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    std = (x - mean).square().mean(dim=(1, 2, 3), keepdim=True).sqrt()
    return (x - mean) / (std + CROP_STD_FLOOR) * 0.25 + 0.5


def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
                         nn.BatchNorm2d(c_out), nn.LeakyReLU(0.1, inplace=True))


class LandmarkRefiner(nn.Module):
    """Class (5 landmarks + reject) and board box of one square crop.

    Args:
        config: :class:`RefinerConfig`.

    Shape:
        input ``(B, 3, S, S)`` float RGB in [0, 1], ``S = config.input_px``;
        output ``(B, 10)``: 6 class logits (order of :data:`REFINER_CLASSES`) then
        ``x1, y1, x2, y2`` as crop fractions. Split with :func:`decode_refiner`, train with
        :func:`refiner_loss`.

    Example:
        >>> net = LandmarkRefiner().eval()
        >>> net(torch.zeros(2, 3, 64, 64)).shape
        torch.Size([2, 10])
    """

    def __init__(self, config: RefinerConfig = DEFAULT_REFINER_CONFIG) -> None:
        super().__init__()
        self.config = config
        layers, c_in = [], 3
        for c in config.channels:
            layers += ([_conv(c_in, c), nn.MaxPool2d(2, 2)] if config.conv_stride == 1
                       else [_conv(c_in, c, stride=2)])
            c_in = c
        self.features = nn.Sequential(*layers)
        side = config.input_px // 16
        self.fc1 = nn.Linear(c_in * side * side, config.fc_features)
        self.drop = nn.Dropout(config.dropout)
        self.fc2 = nn.Linear(config.fc_features, len(REFINER_CLASSES) + 4)
        with torch.no_grad():  # start with the box at the crop's centre, 1 / context wide
            half = 0.5 / config.context
            self.fc2.bias[-4:] = torch.tensor([0.5 - half, 0.5 - half, 0.5 + half, 0.5 + half])
            self.fc2.weight[-4:] *= 0.1

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.config.normalize:
            x = normalize_crops(x)
        f = self.features(x).flatten(1)
        return self.fc2(self.drop(F.leaky_relu(self.fc1(f), 0.1)))


def decode_refiner(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(B, 10)`` refiner output -> class probabilities ``(B, 6)`` (softmax) and boxes
    ``(B, 4)`` xyxy crop fractions."""
    return torch.softmax(out[:, : len(REFINER_CLASSES)], -1), out[:, len(REFINER_CLASSES):]


# ----------------------------------------------------------------------------- crops
def _check_box(box: np.ndarray) -> np.ndarray:
    b = np.asarray(box, np.float64).reshape(-1)
    if b.shape != (4,) or not np.isfinite(b).all() or b[2] <= b[0] or b[3] <= b[1]:
        raise ValueError(f"box must be finite (x1, y1, x2, y2) with x2 > x1 and y2 > y1, got "
                         f"{np.round(b, 2).tolist() if b.size <= 8 else f'{b.size} values'}")
    return b


def crop_square(frame: np.ndarray, box, cfg: RefinerConfig = DEFAULT_REFINER_CONFIG
                ) -> tuple[np.ndarray, np.ndarray]:
    """Square crop of side ``cfg.context * max(w, h)`` centred on ``box``, resized to
    ``cfg.input_px``.

    Sampled with ``cv2.warpAffine`` (border replicate) at an integer multiple ``f`` of the
    output size such that a sample step is at most about one frame pixel, then area-averaged
    by ``f`` (the composite mapping is exactly the returned affine).

    Args:
        frame: ``(H, W, 3)`` uint8 RGB.
        box: ``(x1, y1, x2, y2)`` frame pixels.
        cfg: :class:`RefinerConfig` (``input_px``, ``context``, ``max_supersample``).

    Returns:
        ``crop (S, S, 3)`` uint8 and ``affine (2, 3)`` float64 mapping crop pixels to frame
        pixels (``[u, v, 1] -> [x, y]``).

    Raises:
        ValueError: a frame that is not ``(H, W, 3)`` uint8, or a degenerate box.
    """
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[2] != 3 \
            or frame.dtype != np.uint8 or frame.shape[0] == 0 or frame.shape[1] == 0:
        from ledgepose.checks import describe

        raise ValueError(f"frame must be a (H, W, 3) uint8 RGB array, got {describe(frame)}")
    b = _check_box(box)
    s = cfg.input_px
    side = cfg.context * max(b[2] - b[0], b[3] - b[1])
    k = side / s
    cx, cy = (b[0] + b[2]) / 2, (b[1] + b[3]) / 2
    affine = np.array([[k, 0, cx + (0.5 - s / 2) * k], [0, k, cy + (0.5 - s / 2) * k]])
    f = int(min(cfg.max_supersample, max(1, np.ceil(k))))
    kf = k / f
    fine = np.array([[kf, 0, cx + (0.5 - s * f / 2) * kf], [0, kf, cy + (0.5 - s * f / 2) * kf]])
    crop = cv2.warpAffine(frame, fine, (s * f, s * f), flags=cv2.INTER_LINEAR
                          | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
    if f > 1:
        crop = cv2.resize(crop, (s, s), interpolation=cv2.INTER_AREA)
    return crop, affine


def crop_to_frame_boxes(boxes: np.ndarray, affine: np.ndarray, input_px: int) -> np.ndarray:
    """Crop-fraction boxes ``(..., 4)`` -> frame pixel boxes ``(..., 4)`` through ``affine``
    (crop pixels -> frame pixels, as :func:`crop_square` returns; axis-aligned)."""
    a = np.asarray(affine, np.float64)
    px = np.asarray(boxes, np.float64) * input_px - 0.5
    out = np.empty_like(px)
    out[..., 0::2] = a[0, 0] * px[..., 0::2] + a[0, 2]
    out[..., 1::2] = a[1, 1] * px[..., 1::2] + a[1, 2]
    return out


def frame_to_crop_boxes(boxes: np.ndarray, affine: np.ndarray, input_px: int) -> np.ndarray:
    """Frame pixel boxes ``(..., 4)`` -> crop-fraction boxes; the inverse of
    :func:`crop_to_frame_boxes`."""
    a = np.asarray(affine, np.float64)
    b = np.asarray(boxes, np.float64)
    out = np.empty_like(b)
    out[..., 0::2] = (b[..., 0::2] - a[0, 2]) / a[0, 0]
    out[..., 1::2] = (b[..., 1::2] - a[1, 2]) / a[1, 1]
    return (out + 0.5) / input_px


# ----------------------------------------------------------------------------- loss
def giou(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Element-wise IoU and generalised IoU of xyxy boxes ``(N, 4)`` -> ``(N,)``, ``(N,)``.

    Differentiable; a box with ``x2 < x1`` counts as empty.
    """
    wa = (a[:, 2] - a[:, 0]).clamp(min=0) * (a[:, 3] - a[:, 1]).clamp(min=0)
    wb = (b[:, 2] - b[:, 0]).clamp(min=0) * (b[:, 3] - b[:, 1]).clamp(min=0)
    iw = (torch.minimum(a[:, 2], b[:, 2]) - torch.maximum(a[:, 0], b[:, 0])).clamp(min=0)
    ih = (torch.minimum(a[:, 3], b[:, 3]) - torch.maximum(a[:, 1], b[:, 1])).clamp(min=0)
    inter = iw * ih
    union = wa + wb - inter + 1e-9
    iou = inter / union
    hull = ((torch.maximum(a[:, 2], b[:, 2]) - torch.minimum(a[:, 0], b[:, 0]))
            * (torch.maximum(a[:, 3], b[:, 3]) - torch.minimum(a[:, 1], b[:, 1]))) + 1e-9
    return iou, iou - (hull - union) / hull


def box_l1_giou(pred: torch.Tensor, target: torch.Tensor, pos: torch.Tensor,
                out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The box terms of the refiner losses: the mean L1 (summed over x1, y1, x2, y2) and the
    mean ``1 - GIoU`` of ``pred`` against ``target`` (both ``(B, 4)``) over the rows where
    ``pos`` (``(B,)`` bool) holds; both are ``0 * out.sum()`` (zero, in ``out``'s graph)
    when no row does."""
    if not pos.any():
        zero = out.sum() * 0
        return zero, zero
    l1 = (pred[pos] - target[pos]).abs().sum(-1).mean()
    return l1, (1 - giou(pred[pos], target[pos])[1]).mean()


def refiner_loss(out: torch.Tensor, classes: torch.Tensor, boxes: torch.Tensor,
                 box_l1: float = 5.0, box_giou: float = 2.0, label_smoothing: float = 0.02
                 ) -> dict[str, torch.Tensor]:
    """Cross-entropy over the six classes plus, for landmark crops, L1 and GIoU box terms.

    Args:
        out: refiner output ``(B, 10)``.
        classes: ``(B,)`` int64 in ``0..5`` (5: reject).
        boxes: ``(B, 4)`` true xyxy crop fractions (ignored for reject crops).

    Returns:
        dict with ``loss`` and its parts ``cls``, ``l1``, ``giou`` (batch means; box terms
        averaged over the landmark crops).
    """
    logits, pred = out[:, : len(REFINER_CLASSES)], out[:, len(REFINER_CLASSES):]
    cls = F.cross_entropy(logits, classes, label_smoothing=label_smoothing)
    l1, g = box_l1_giou(pred, boxes, classes < REJECT, out)
    parts = {"cls": cls, "l1": box_l1 * l1, "giou": box_giou * g}
    parts["loss"] = parts["cls"] + parts["l1"] + parts["giou"]
    return parts
