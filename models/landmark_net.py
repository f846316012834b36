"""The RGB landing-landmark network of the landmark paper (000_*): a YOLOv1-style regressor with
SqueezeNet-style "squeezed" layers, its decoding and its loss.

Layout (input ``(B, 3, 224, 224)`` RGB in [0, 1]):

====== =========================================================== ===========
layer  operation                                                    output
====== =========================================================== ===========
C1     conv 3x3 /2 (3->16) + BN + leaky, max-pool 2x2 (YOLO style)   16 x 56 x 56
C2     squeeze 1x1 (16->8), 3x3 (8->16), expand 1x1 (16->32), pool   32 x 28 x 28
C3     squeeze 1x1 (32->16), 3x3 (16->32), expand 1x1 (32->64), pool 64 x 14 x 14
C4     conv 3x3 (64->128) + BN + leaky, max-pool 2x2 (YOLO style)    128 x 7 x 7
FC1    fully connected 6272 -> ``fc_features`` + leaky (+ dropout)   fc_features
D1     fully connected -> 7 x 7 x 15                                 (B, 7, 7, 15)
====== =========================================================== ===========

Each of the 49 cells holds ``(x, y, w, h, conf) x 2`` boxes then five class probabilities
(order of :data:`ledgepose.types.LANDMARK_CLASSES`). ``x, y`` are the box centre inside the
cell, ``w, h`` the box size relative to the image (the network regresses ``sqrt(w), sqrt(h)``
as YOLOv1 does); class score = P(class | object) x confidence, and the best of the 49 x 2
predictions wins (the paper keeps one landmark per frame).

Where the paper is vague or garbled, and what was decided here:

* C1 must turn 224 into 56 with one conv + one pool ("CAP"): a stride-2 3x3 convolution then a
  2x2 max-pool (a stride-1 conv + 4x4 pool costs 4x the multiply-adds for no gain here).
* C2/C3 "squeezed size 1 filters ... the SqueezeNet parallelism made serial": a fire module's
  squeeze 1x1, then its two expand convolutions in series (3x3 on the squeezed maps, then the
  1x1 expand to the layer width) instead of side by side and concatenated.
* Batch normalisation after every convolution (YOLOv2 practice; the paper shows none) and
  leaky ReLU 0.1 (YOLO). BN folds into the convolutions for inference.
* "After the training procedure, we obtain about 4000 optimal parameters": impossible for the
  architecture the paper itself describes. The four conv layers alone hold ~84 k parameters
  and FC1 with 4096 outputs holds 6272 x 4096 = 25.7 M (28.8 M in all, 115 MB float32). The
  sentence is read as garbled; the paper's configuration (``fc_features=4096``) is kept as
  :data:`PAPER_CONFIG` and measured beside the shipped one (:data:`DEFAULT_CONFIG`, FC1 with
  128 outputs: 0.98 M parameters, 3.9 MB) by ``ledgepose bench landmarks``.
* Output squashing is not stated. Here ``x, y, sqrt w, sqrt h`` and the confidence pass a
  sigmoid and the five class logits a softmax (YOLOv1 itself used linear outputs; the squashing
  keeps the sum-squared loss bounded and the decoded boxes valid).
* Loss: YOLOv1's sum-squared error with lambda_coord = 5 on centre and sqrt-size, the
  responsible box's confidence regressed to 1 (YOLOv1 regresses it to the IoU; available as
  ``LossWeights(rescore=True)``, much slower to start), lambda_noobj = 0.5 on every other
  confidence, class probabilities regressed in the cell holding the centre.
  Frames with no landmark (or the fake) only teach "no object".
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

__all__ = [
    "LandmarkNetConfig", "DEFAULT_CONFIG", "PAPER_CONFIG", "LandmarkNet", "decode_landmarks",
    "landmark_loss", "LossWeights", "build_targets", "box_iou", "count_parameters", "fuse_bn",
    "landmark_candidates",
]

GRID = 7
BOXES = 2
NUM_CLASSES = 5
CELL_VALUES = BOXES * 5 + NUM_CLASSES  # 15


@dataclass(frozen=True)
class LandmarkNetConfig:
    """Network configuration.

    Args:
        fc_features: width of FC1 (paper: 4096; shipped: 128).
        input_px: square input size in pixels (paper: 224; must be a multiple of 32).
        dropout: dropout after FC1 during training (YOLOv1 used 0.5 on its 4096 FC).
        num_classes: landmark classes (five).
    """

    fc_features: int = 128
    input_px: int = 224
    dropout: float = 0.1
    num_classes: int = NUM_CLASSES


DEFAULT_CONFIG = LandmarkNetConfig()
PAPER_CONFIG = LandmarkNetConfig(fc_features=4096, dropout=0.5)


def _conv(c_in: int, c_out: int, k: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, k, stride=stride, padding=k // 2, bias=False),
        nn.BatchNorm2d(c_out),
        nn.LeakyReLU(0.1, inplace=True),
    )


class SerialSqueeze(nn.Sequential):
    """SqueezeNet fire module with the expand convolutions in series (paper's C2, C3).

    squeeze 1x1 (``c_out / 4``) -> 3x3 (``c_out / 2``) -> expand 1x1 (``c_out``) -> max-pool 2.
    Shape: ``(B, c_in, H, W)`` -> ``(B, c_out, H / 2, W / 2)``.
    """

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__(
            _conv(c_in, c_out // 4, 1),
            _conv(c_out // 4, c_out // 2, 3),
            _conv(c_out // 2, c_out, 1),
            nn.MaxPool2d(2, 2),
        )


class LandmarkNet(nn.Module):
    """The landmark detector network (see module docstring for the layout).

    Args:
        config: :class:`LandmarkNetConfig`.

    Shape:
        input ``(B, 3, S, S)`` float RGB in [0, 1], ``S = config.input_px``;
        output ``(B, 7, 7, 15)`` raw (un-squashed) values; decode with
        :func:`decode_landmarks`, train with :func:`landmark_loss`.

    Example:
        >>> net = LandmarkNet().eval()
        >>> net(torch.zeros(2, 3, 224, 224)).shape
        torch.Size([2, 7, 7, 15])
    """

    def __init__(self, config: LandmarkNetConfig = DEFAULT_CONFIG) -> None:
        super().__init__()
        if config.input_px % 32:
            raise ValueError(f"config.input_px must be a multiple of 32, got {config.input_px}")
        self.config = config
        self.c1 = nn.Sequential(_conv(3, 16, 3, stride=2), nn.MaxPool2d(2, 2))
        self.c2 = SerialSqueeze(16, 32)
        self.c3 = SerialSqueeze(32, 64)
        self.c4 = nn.Sequential(_conv(64, 128, 3), nn.MaxPool2d(2, 2))
        grid = config.input_px // 32
        self.fc1 = nn.Linear(128 * grid * grid, config.fc_features)
        self.drop = nn.Dropout(config.dropout)
        self.d1 = nn.Linear(config.fc_features, GRID * GRID * (BOXES * 5 + config.num_classes))
        nn.init.normal_(self.d1.weight, std=0.01)
        nn.init.zeros_(self.d1.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.c4(self.c3(self.c2(self.c1(x))))
        f = F.leaky_relu(self.fc1(f.flatten(1)), 0.1)
        out = self.d1(self.drop(f))
        return out.view(x.shape[0], GRID, GRID, -1)


def count_parameters(model: nn.Module) -> int:
    """Number of parameters (BN running statistics excluded)."""
    return sum(p.numel() for p in model.parameters())


def fuse_bn(model: LandmarkNet) -> LandmarkNet:
    """Fold every BatchNorm into the convolution before it (eval mode, in place); returns model."""
    model.eval()
    for seq in model.modules():
        if not isinstance(seq, nn.Sequential) or len(seq) < 2:
            continue
        if isinstance(seq[0], nn.Conv2d) and isinstance(seq[1], nn.BatchNorm2d):
            seq[0] = torch.nn.utils.fusion.fuse_conv_bn_eval(seq[0], seq[1])
            seq[1] = nn.Identity()
    return model


def _split(raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """raw ``(B, 7, 7, 15)`` -> boxes ``(B, 7, 7, 2, 4)`` (x, y, sqrt w, sqrt h squashed),
    conf ``(B, 7, 7, 2)``, class probabilities ``(B, 7, 7, C)``."""
    b = raw[..., : BOXES * 5].reshape(*raw.shape[:3], BOXES, 5)
    box = torch.sigmoid(b[..., :4])
    conf = torch.sigmoid(b[..., 4])
    probs = torch.softmax(raw[..., BOXES * 5:], dim=-1)
    return box, conf, probs


def _to_xyxy(box: torch.Tensor) -> torch.Tensor:
    """Cell-relative squashed boxes ``(B, 7, 7, 2, 4)`` -> xyxy in [0, 1] image units."""
    g = box.shape[1]
    idx = torch.arange(g, dtype=box.dtype, device=box.device)
    cx = (box[..., 0] + idx.view(1, 1, g, 1)) / g
    cy = (box[..., 1] + idx.view(1, g, 1, 1)) / g
    w, h = box[..., 2] ** 2, box[..., 3] ** 2
    return torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], dim=-1)


def box_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Element-wise IoU of broadcastable xyxy boxes ``(..., 4)`` -> ``(...)``.

    The pairwise IoU of :mod:`ledgepose.models.yolov2` on one box against one box.
    """
    from ledgepose.models.yolov2 import box_iou as pairwise_iou

    return pairwise_iou(a[..., None, :], b[..., None, :])[..., 0, 0]


def decode_landmarks(raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Best prediction per image.

    Args:
        raw: network output ``(B, 7, 7, 15)``.

    Returns:
        ``boxes (B, 4)`` xyxy in image units [0, 1] (multiply by the width / height),
        ``scores (B,)`` best class score, ``class_scores (B, C)`` the class scores
        P(class | object) x confidence of the winning box.
    """
    box, conf, probs = _split(raw)
    xyxy = _to_xyxy(box)  # (B, 7, 7, 2, 4)
    scores = conf.unsqueeze(-1) * probs.unsqueeze(-2)  # (B, 7, 7, 2, C)
    bsz = raw.shape[0]
    flat = scores.reshape(bsz, -1, scores.shape[-1])
    best = flat.amax(-1).argmax(-1)  # (B,)
    ar = torch.arange(bsz, device=raw.device)
    class_scores = flat[ar, best]
    boxes = xyxy.reshape(bsz, -1, 4)[ar, best].clamp(0, 1)
    return boxes, class_scores.amax(-1), class_scores


def landmark_candidates(raw: torch.Tensor, k: int, iou_threshold: float = 0.3
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The ``k`` best distinct predictions per image (greedy NMS over the 98 boxes).

    Greedy NMS that stops once ``k`` boxes are kept (a full NMS over all 98 boxes cost
    ~4 ms here; this visits only as many boxes as it needs).

    Args:
        raw: network output ``(B, 7, 7, 15)``.
        k: candidates per image.
        iou_threshold: a box overlapping a better one by more than this is dropped.

    Returns:
        ``boxes (B, k, 4)`` xyxy in [0, 1], ``scores (B, k)``, ``class_scores (B, k, C)``,
        best first; images with fewer distinct boxes are padded with score ``-1``.
        Candidate 0 is :func:`decode_landmarks`' prediction.
    """
    box, conf, probs = _split(raw)
    bsz = raw.shape[0]
    xyxy = _to_xyxy(box).reshape(bsz, -1, 4).clamp(0, 1)
    flat = (conf.unsqueeze(-1) * probs.unsqueeze(-2)).reshape(bsz, xyxy.shape[1], -1)
    best = flat.amax(-1)
    out_b = torch.zeros(bsz, k, 4, dtype=xyxy.dtype)
    out_s = torch.full((bsz, k), -1.0, dtype=xyxy.dtype)
    out_c = torch.zeros(bsz, k, flat.shape[-1], dtype=xyxy.dtype)
    from ledgepose.models.yolov2 import box_iou as pairwise_iou

    for i in range(bsz):
        keep: list[int] = []
        for j in torch.sort(best[i], descending=True, stable=True).indices.tolist():
            if keep and bool((pairwise_iou(xyxy[i, keep], xyxy[i, j:j + 1])
                              > iou_threshold).any()):
                continue
            keep.append(j)
            if len(keep) == k:
                break
        n = len(keep)
        out_b[i, :n], out_s[i, :n], out_c[i, :n] = xyxy[i, keep], best[i, keep], flat[i, keep]
    return out_b, out_s, out_c


def build_targets(boxes: torch.Tensor, classes: torch.Tensor, grid: int = GRID
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One landmark per image -> its cell and cell-relative target.

    Args:
        boxes: ``(B, 4)`` xyxy in image units [0, 1].
        classes: ``(B,)`` class index, ``-1`` for a frame with no landmark (or the fake).

    Returns:
        ``cell (B,)`` flat cell index (row * grid + col), ``target (B, 4)`` as
        ``(x_in_cell, y_in_cell, sqrt w, sqrt h)``, ``has_obj (B,)`` bool.
    """
    cx = ((boxes[:, 0] + boxes[:, 2]) / 2).clamp(0, 1 - 1e-6)
    cy = ((boxes[:, 1] + boxes[:, 3]) / 2).clamp(0, 1 - 1e-6)
    col, row = (cx * grid).floor(), (cy * grid).floor()
    w = (boxes[:, 2] - boxes[:, 0]).clamp(min=0)
    h = (boxes[:, 3] - boxes[:, 1]).clamp(min=0)
    target = torch.stack([cx * grid - col, cy * grid - row, w.sqrt(), h.sqrt()], dim=-1)
    return (row * grid + col).long(), target, classes >= 0


@dataclass(frozen=True)
class LossWeights:
    """YOLOv1 loss weights.

    ``rescore``: regress the responsible box's confidence to its IoU with the truth (YOLOv1);
    off (the default here, darknet's ``rescore=0``), the target is 1. With IoU targets every
    confidence starts near 0 and the best-of-49 selection is noise for thousands of steps.
    ``class_mse``: YOLOv1's squared error on class probabilities instead of cross-entropy.
    """

    coord: float = 5.0
    noobj: float = 0.5
    obj: float = 1.0
    cls: float = 1.0
    rescore: bool = False
    class_mse: bool = False


def landmark_loss(raw: torch.Tensor, boxes: torch.Tensor, classes: torch.Tensor,
                  weights: LossWeights = LossWeights()) -> dict[str, torch.Tensor]:
    """YOLOv1 sum-squared loss, averaged over the batch.

    Args:
        raw: network output ``(B, 7, 7, 15)``.
        boxes: ``(B, 4)`` xyxy image units; ignored where ``classes < 0``.
        classes: ``(B,)`` class index or ``-1`` (no landmark / fake).

    Returns:
        dict with ``loss`` (the sum) and its parts ``coord``, ``obj``, ``noobj``, ``cls``.
    """
    bsz = raw.shape[0]
    box, conf, probs = _split(raw)
    box = box.reshape(bsz, GRID * GRID, BOXES, 4)
    conf = conf.reshape(bsz, GRID * GRID, BOXES)
    probs = probs.reshape(bsz, GRID * GRID, -1)
    cell, target, has_obj = build_targets(boxes, classes)
    ar = torch.arange(bsz, device=raw.device)
    pred_box = box[ar, cell]  # (B, 2, 4)
    with torch.no_grad():
        xyxy = _to_xyxy(box.reshape(bsz, GRID, GRID, BOXES, 4)).reshape(bsz, -1, BOXES, 4)
        ious = box_iou(xyxy[ar, cell], boxes[:, None, :])  # (B, 2)
        resp = ious.argmax(-1)
    obj_mask = torch.zeros_like(conf, dtype=torch.bool)
    obj_mask[ar[has_obj], cell[has_obj], resp[has_obj]] = True
    m = has_obj.float()
    coord = (((pred_box[ar, resp] - target) ** 2).sum(-1) * m).sum()
    obj_target = ious[ar, resp][has_obj] if weights.rescore else 1.0
    obj = ((conf[obj_mask] - obj_target) ** 2).sum()
    noobj = (conf[~obj_mask] ** 2).sum()
    if weights.class_mse:
        onehot = F.one_hot(classes.clamp(min=0), probs.shape[-1]).to(probs.dtype)
        cls = (((probs[ar, cell] - onehot) ** 2).sum(-1) * m).sum()
    else:
        logits = raw.reshape(bsz, GRID * GRID, -1)[ar, cell, BOXES * 5:]
        cls = (F.cross_entropy(logits, classes.clamp(min=0), reduction="none") * m).sum()
    parts = {"coord": weights.coord * coord / bsz, "obj": weights.obj * obj / bsz,
             "noobj": weights.noobj * noobj / bsz, "cls": weights.cls * cls / bsz}
    parts["loss"] = sum(parts.values())
    return parts
