"""Second-stage ledge box refiner: a small CNN that re-looks at a detector box at full resolution.

**Beyond the paper.** The thermal paper (001_*) feeds the YOLOv2 box straight to LSD. Our
geometry stage reads the box as *tight* around the ledge top (``ledgepose.geometry.boxfit``),
and measured on 200 rendered 382 x 288 frames (seeds 800000..800199) it finds the right pair
in 70 % of frames given the true box but in 45 % given the detector's (median IoU 0.73 with
the truth): the 6 x 8 grid of a 192 x 256 input places the box's sides across a thin ledge
only to ~10 px. This stage crops the box, grown by ``context`` on every side, from the
*original* frame, resizes it to ``input_hw`` (each axis on its own: a 380 x 20 box stays
readable across the ledge) and predicts the tight box and whether a ledge is there at all.

**Status: experimental, not shipped.** Trained on boxes jittered around the truth (80 k
samples from 9,000 rendered frames, 5 epochs), it tightened jittered validation boxes (mean
IoU 0.595 -> 0.711) but not the detector's own (0.701 -> 0.708 on 150 rendered frames,
seeds 800000..800149), and the geometry stage found the right pair less often in its boxes
(50.0 -> 47.3 %). The detector errs differently from the jitter, so the sixteenth session
trained it on the detector's own boxes as well: ``ledgepose train ledge-refiner --data
<6,000 frames, seed 1300> --extra-data <8,000 frames, seed 1301> --val-data <600, seed 1302>
--detector-boxes --threads 2 --max-minutes 30 --seed 16`` (136,529 samples, 15 epochs). On
the validation frames' detector boxes the mean IoU went 0.716 -> 0.746 (median 0.816, IoU >
0.85: 32 -> 42 %). Through the pipeline on 300 + 300 tuning frames (seed 800000, the shipped
verifier): the top box's median IoU 0.783 -> 0.828, but IoU >= 0.5 only 81.3 -> 81.7 %, right
poses before the verifier 180 -> 185 of 300, after it 131 -> 130, false poses 9 -> 8 of 300:
no gain beyond noise, so still not shipped. The thirty-third session retrained it for the
geometry stage of then (14,000 new frames, 35 min): detector-box IoU 0.705 -> 0.751 on its
validation frames; through the pipeline more right poses at any score on two of three sets
but fewer at the verifier's strict end on all 3,200 frames (719 against 811 at 8 false;
``docs/experiments/s33/README.md``). :class:`ledgepose.LedgePoseEstimator` runs a
refiner only when the manifest lists one (``box_refiner``), so none runs today.

Layout (``input_hw = (64, 64)``, ``channels = (16, 32, 64, 128)``):

====== ============================================================ ============
stage  operation                                                      output
====== ============================================================ ============
S1..S4 conv 3x3 stride 2 + BN + leaky 0.1 (one stage per width)       128 x 4 x 4
FC1    fully connected 2048 -> ``fc_features`` + leaky (+ dropout)    fc_features
FC2    fully connected -> 4 box residuals + 1 ledge logit             (B, 5)
====== ============================================================ ============

Input: 2 channels, the robustly normalised crop in [0, 1] and a mask that is 1 inside the
frame (a ledge box usually ends at the frame border, which the mask shows).

Conventions: box values are ``(x1, y1, x2, y2)`` as fractions of the crop's extent (0: its
left / top edge, 1: its right / bottom edge); the network predicts the *residual* from the
input box's own fractions, so an untrained or unsure refiner leaves the box where it was.
Frame pixels: pixel centres at integers, pixel ``i`` covers ``[i - 0.5, i + 0.5]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["LedgeRefinerConfig", "LedgeRefiner", "crop_region", "crop_box", "to_crop",
           "from_crop", "ledge_refiner_loss"]


@dataclass(frozen=True)
class LedgeRefinerConfig:
    """Refiner configuration.

    Args:
        input_hw: network input ``(h, w)`` (multiples of 16).
        context: the crop grows by this fraction of the box's size on every side ...
        min_context_px: ... and by at least this many pixels.
        channels: widths of the four stride-2 conv stages.
        fc_features: width of FC1.
        dropout: dropout after FC1 during training.
    """

    input_hw: tuple[int, int] = (64, 64)
    context: float = 0.5
    min_context_px: float = 12.0
    channels: tuple[int, ...] = (16, 32, 64, 128)
    fc_features: int = 128
    dropout: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "input_hw", tuple(int(v) for v in self.input_hw))
        object.__setattr__(self, "channels", tuple(int(v) for v in self.channels))
        if any(v % 16 for v in self.input_hw) or min(self.input_hw) < 16:
            raise ValueError(f"input_hw must be multiples of 16, got {self.input_hw}")
        if len(self.channels) != 4:
            raise ValueError(f"channels must hold 4 widths, got {self.channels}")


def _conv(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False),
                         nn.BatchNorm2d(c_out), nn.LeakyReLU(0.1, inplace=True))


class LedgeRefiner(nn.Module):
    """Tight box (as a residual) and a ledge logit of one crop.

    Shape:
        input ``(B, 2, h, w)`` float (crop in [0, 1], in-frame mask); output ``(B, 5)``:
        ``dx1, dy1, dx2, dy2`` (crop fractions, added to the input box's fractions) then
        the logit that the crop holds a ledge.

    Example:
        >>> net = LedgeRefiner().eval()
        >>> net(torch.zeros(3, 2, 64, 64)).shape
        torch.Size([3, 5])
    """

    def __init__(self, config: LedgeRefinerConfig = LedgeRefinerConfig()) -> None:
        super().__init__()
        self.config = config
        layers, c_in = [], 2
        for c in config.channels:
            layers.append(_conv(c_in, c))
            c_in = c
        self.features = nn.Sequential(*layers)
        h, w = (v // 16 for v in config.input_hw)
        self.fc1 = nn.Linear(c_in * h * w, config.fc_features)
        self.drop = nn.Dropout(config.dropout)
        self.fc2 = nn.Linear(config.fc_features, 5)
        nn.init.zeros_(self.fc2.weight)  # starts as "keep the box"
        nn.init.zeros_(self.fc2.bias)

    @classmethod
    def from_payload(cls, payload: dict) -> LedgeRefiner:
        """A refiner (eval mode) from a saved ``{"model": config dict, "state_dict": ...}``."""
        model = cls(LedgeRefinerConfig(**payload["model"]))
        model.load_state_dict(payload["state_dict"])
        return model.eval()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.features(x).flatten(1)
        return self.fc2(self.drop(F.leaky_relu(self.fc1(f), 0.1)))

    @torch.inference_mode()
    def refine(self, frame: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Refine detector boxes of one frame.

        Args:
            frame: ``(H, W)`` scalar frame (any dtype and scale, finite where it matters).
            boxes: ``(N, 4)`` xyxy raw-frame pixels.

        Returns:
            ``(boxes (N, 4) float64, ledge probability (N,))``; refined boxes are clipped to
            the frame and keep at least 2 px per side.
        """
        b = np.asarray(boxes, np.float64).reshape(-1, 4)
        if len(b) == 0:
            return b.copy(), np.zeros(0)
        img = np.asarray(frame)
        reg = crop_region(b, self.config)
        x = torch.from_numpy(np.stack([crop_box(img, r, self.config) for r in reg]))
        out = self.eval()(x).double().numpy()
        new = from_crop(to_crop(b, reg) + out[:, :4], reg)
        h, w = img.shape
        new[:, [0, 2]] = np.clip(new[:, [0, 2]], -0.5, w - 0.5)
        new[:, [1, 3]] = np.clip(new[:, [1, 3]], -0.5, h - 0.5)
        new[:, 2] = np.maximum(new[:, 2], new[:, 0] + 2)
        new[:, 3] = np.maximum(new[:, 3], new[:, 1] + 2)
        return new, 1.0 / (1.0 + np.exp(-out[:, 4]))


def crop_region(box: np.ndarray, cfg: LedgeRefinerConfig) -> np.ndarray:
    """Integer pixel bounds ``(N, 4)`` ``x0, y0, x1, y1`` (exclusive) of the grown boxes; the
    crop covers ``[x0 - 0.5, x1 - 0.5]`` in frame coordinates (may leave the frame)."""
    b = np.asarray(box, np.float64).reshape(-1, 4)
    w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
    mx = np.maximum(cfg.context * w, cfg.min_context_px)
    my = np.maximum(cfg.context * h, cfg.min_context_px)
    x0 = np.floor(b[:, 0] - mx + 0.5)
    y0 = np.floor(b[:, 1] - my + 0.5)
    x1 = np.maximum(np.ceil(b[:, 2] + mx + 0.5), x0 + 4)
    y1 = np.maximum(np.ceil(b[:, 3] + my + 0.5), y0 + 4)
    return np.stack([x0, y0, x1, y1], 1).astype(np.int64)


def to_crop(boxes: np.ndarray, region: np.ndarray) -> np.ndarray:
    """Frame-pixel boxes ``(N, 4)`` -> fractions of their crop regions ``(N, 4)``."""
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    r = np.asarray(region, np.float64).reshape(-1, 4)
    ox, oy = r[:, 0] - 0.5, r[:, 1] - 0.5
    sw, sh = r[:, 2] - r[:, 0], r[:, 3] - r[:, 1]
    return np.stack([(b[:, 0] - ox) / sw, (b[:, 1] - oy) / sh, (b[:, 2] - ox) / sw,
                     (b[:, 3] - oy) / sh], 1)


def from_crop(frac: np.ndarray, region: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_crop`."""
    f = np.asarray(frac, np.float64).reshape(-1, 4)
    r = np.asarray(region, np.float64).reshape(-1, 4)
    ox, oy = r[:, 0] - 0.5, r[:, 1] - 0.5
    sw, sh = r[:, 2] - r[:, 0], r[:, 3] - r[:, 1]
    return np.stack([ox + f[:, 0] * sw, oy + f[:, 1] * sh, ox + f[:, 2] * sw,
                     oy + f[:, 3] * sh], 1)


def _resize_axis(img: np.ndarray, w: int, h: int) -> np.ndarray:
    """Resize each axis on its own: area-averaging where it shrinks, linear where it grows."""
    if img.shape[1] != w:
        inter = cv2.INTER_AREA if img.shape[1] > w else cv2.INTER_LINEAR
        img = cv2.resize(img, (w, img.shape[0]), interpolation=inter)
    if img.shape[0] != h:
        inter = cv2.INTER_AREA if img.shape[0] > h else cv2.INTER_LINEAR
        img = cv2.resize(img, (img.shape[1], h), interpolation=inter)
    return img


def crop_box(frame: np.ndarray, region: np.ndarray, cfg: LedgeRefinerConfig) -> np.ndarray:
    """The network input of one region: ``(2, h, w)`` float32 (crop stretched to [0, 1] by
    its own 1st / 99th percentiles, in-frame mask).

    Args:
        frame: ``(H, W)`` scalar frame (any dtype and scale; NaN counts as 0).
        region: ``(4,)`` integer bounds from :func:`crop_region`.
    """
    norm = frame
    from ledgepose.io import percentiles

    x0, y0, x1, y1 = (int(v) for v in region)
    hh, ww = norm.shape
    canvas = np.zeros((2, y1 - y0, x1 - x0), np.float32)
    ax0, ay0, ax1, ay1 = max(x0, 0), max(y0, 0), min(x1, ww), min(y1, hh)
    if ax1 > ax0 and ay1 > ay0:
        inside = np.nan_to_num(np.asarray(norm[ay0:ay1, ax0:ax1], np.float32))
        canvas[0, ay0 - y0:ay1 - y0, ax0 - x0:ax1 - x0] = inside
        canvas[1, ay0 - y0:ay1 - y0, ax0 - x0:ax1 - x0] = 1.0
        lo, hi = percentiles(inside, (1.0, 99.0)) if inside.size > 16 else (0.0, 1.0)
        if hi - lo > 1e-6:  # stretch the crop's own range (a faint ledge in a hot frame)
            canvas[0] = np.clip((canvas[0] - lo) / (hi - lo), 0.0, 1.0) * canvas[1]
    h, w = cfg.input_hw
    out = _resize_axis(np.ascontiguousarray(canvas.transpose(1, 2, 0)), w, h)
    return np.ascontiguousarray(out.transpose(2, 0, 1))


def ledge_refiner_loss(out: torch.Tensor, in_frac: torch.Tensor, true_frac: torch.Tensor,
                       is_ledge: torch.Tensor, box_l1: float = 5.0, box_giou: float = 2.0
                       ) -> dict[str, torch.Tensor]:
    """Binary cross-entropy of the ledge logit plus, on ledge crops, L1 and GIoU box terms.

    Args:
        out: refiner output ``(B, 5)``.
        in_frac / true_frac: ``(B, 4)`` input and true boxes as crop fractions.
        is_ledge: ``(B,)`` float 1/0.
    """
    from ledgepose.models.landmark_refiner import box_l1_giou

    pred = in_frac + out[:, :4]
    obj = F.binary_cross_entropy_with_logits(out[:, 4], is_ledge)
    l1, g = box_l1_giou(pred, true_frac, is_ledge > 0.5, out)
    parts = {"obj": obj, "l1": box_l1 * l1, "giou": box_giou * g}
    parts["loss"] = parts["obj"] + parts["l1"] + parts["giou"]
    return parts
