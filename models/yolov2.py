"""YOLOv2 on DarkNet-19 with an extra ledge-axis output: model, reorg, decode, NMS, loss.

Head layout (darknet's): the 1x1 output conv has ``A * (5 + C + 2)`` channels, anchor-major;
per anchor ``(tx, ty, tw, th, to, class logits[C], s, c)`` where ``(s, c)`` regress
``(sin 2t, cos 2t)`` of the ledge long-axis angle ``t`` (the doubled angle makes the
180-degree ambiguity of an axis continuous). Angles follow the project convention
``t = atan2(dv, du) mod 180`` (u right, v down).

Boxes are ``(x1, y1, x2, y2)`` float pixels of the network input unless said otherwise;
anchors are ``(w, h)`` in output-grid cells (stride 32), as darknet stores them.

Beyond the paper: the two angle channels and the angle term of the loss.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from ledgepose.models.darknet19 import ConvBNLeaky, DarkNet19, DarkNet19Config, scaled_channels
from torch import nn

__all__ = [
    "YOLOv2", "YOLOv2Config", "LossConfig", "reorg", "decode", "nms", "batched_nms",
    "postprocess", "yolo_loss", "DecodedYOLOv2", "angle_from_sc", "encode_targets", "box_iou",
    "STRIDE", "DEFAULT_ANCHORS",
]

STRIDE = 32
# YOLOv2-VOC anchors (grid cells); replaced by k-means anchors (models.anchors) for training.
DEFAULT_ANCHORS: tuple[tuple[float, float], ...] = (
    (1.3221, 1.73145), (3.19275, 4.00944), (5.05587, 8.09892), (9.47112, 4.84053),
    (11.2364, 10.0071),
)


def reorg(x: torch.Tensor, stride: int = 2) -> torch.Tensor:
    """Darknet's reorg layer (``reorg_cpu`` with ``forward=0``), in reshape/permute ops.

    Darknet reads the ``(C, H, W)`` buffer as if it were ``(C/s^2, H*s, W*s)`` and writes
    ``out[k, j, i] = in'[k % C', j*s + (k // C') // s, i*s + (k // C') % s]`` with
    ``C' = C/s^2``; the result buffer is then read as ``(C*s^2, H/s, W/s)``. This is *not*
    ``pixel_unshuffle`` / ``space_to_depth`` (their channel order differs).

    Shape:
        x: ``(B, C, H, W)`` with C divisible by ``s^2`` and H, W by ``s``.
        returns: ``(B, C*s^2, H/s, W/s)``.
    """
    b, c, h, w = x.shape
    s = stride
    if c % (s * s) or h % s or w % s:
        raise ValueError(f"reorg: x of shape {tuple(x.shape)} does not divide by stride {s}")
    cp = c // (s * s)
    v = x.reshape(b, cp, h, s, w, s)          # in'[c2, j*s+dy, i*s+dx]
    v = v.permute(0, 3, 5, 1, 2, 4)          # -> [dy, dx, c2, j, i]: k = (dy*s+dx)*C' + c2
    return v.reshape(b, c * s * s, h // s, w // s)


@dataclass(frozen=True)
class YOLOv2Config:
    """Args:
    width: DarkNet-19 filter multiplier (1.0 = the paper's network).
    anchors: ``(w, h)`` anchor priors in grid cells (stride 32).
    classes: class names.
    angle: add the two ledge-axis channels per anchor.
    in_channels: 1 (thermal).
    """

    width: float = 1.0
    anchors: tuple[tuple[float, float], ...] = DEFAULT_ANCHORS
    classes: tuple[str, ...] = ("ledge",)
    angle: bool = True
    in_channels: int = 1

    @property
    def num_outputs(self) -> int:
        """Values per anchor: 5 + C (+ 2 with the angle)."""
        return 5 + len(self.classes) + (2 if self.angle else 0)


class YOLOv2(nn.Module):
    """YOLOv2 (yolo-voc 2.0 layout): DarkNet-19, two 3x3 convs, the passthrough (1x1 conv to
    ``64*width`` channels, darknet reorg), concat ``[reorg, deep]``, one 3x3 conv, 1x1 output.

    ``forward(x)`` returns the raw head output ``(B, A*(5+C+2), H/32, W/32)``; use
    :func:`decode` for boxes. Input: ``(B, 1, H, W)`` float in [0, 1], H and W multiples of 32.
    """

    def __init__(self, config: YOLOv2Config = YOLOv2Config()) -> None:
        super().__init__()
        self.config = config
        w = config.width
        self.backbone = DarkNet19(DarkNet19Config(width=w, in_channels=config.in_channels))
        c5, c4 = self.backbone.c5_channels, self.backbone.c4_channels
        c_deep = scaled_channels(1024, w)
        c_pass = scaled_channels(64, w)
        self.extra = nn.Sequential(ConvBNLeaky(c5, c_deep, 3), ConvBNLeaky(c_deep, c_deep, 3))
        self.passthrough = ConvBNLeaky(c4, c_pass, 1)
        self.fuse = ConvBNLeaky(c_deep + 4 * c_pass, c_deep, 3)
        self.head = nn.Conv2d(c_deep, len(config.anchors) * config.num_outputs, 1)
        self.register_buffer("anchors", torch.tensor(config.anchors, dtype=torch.float32),
                             persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c4, c5 = self.backbone(x)
        deep = self.extra(c5)
        fused = torch.cat([reorg(self.passthrough(c4)), deep], dim=1)
        return self.head(self.fuse(fused))


class DecodedYOLOv2(nn.Module):
    """``YOLOv2`` followed by :func:`decode`: what ONNX export and inference run.

    ``forward(x)`` returns ``(boxes (B, N, 4) xyxy input pixels, scores (B, N),
    labels (B, N) int64, angle_deg (B, N))`` with ``N = A * H/32 * W/32``.
    """

    def __init__(self, model: YOLOv2) -> None:
        super().__init__()
        self.model = model
        self.train(model.training)  # a new Module defaults to training mode; mirror the model

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        cfg = self.model.config
        return decode(self.model(x), self.model.anchors, len(cfg.classes), angle=cfg.angle)


def _split(raw: torch.Tensor, num_anchors: int) -> torch.Tensor:
    """``(B, A*K, H, W)`` -> ``(B, A, H, W, K)``."""
    b, ak, h, w = raw.shape
    if ak % num_anchors:
        raise ValueError(f"raw output has {ak} channels, not a multiple of {num_anchors} anchors")
    return raw.reshape(b, num_anchors, ak // num_anchors, h, w).permute(0, 1, 3, 4, 2)


def _grid(h: int, w: int, ref: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    gy = torch.arange(h, dtype=ref.dtype, device=ref.device).reshape(1, 1, h, 1)
    gx = torch.arange(w, dtype=ref.dtype, device=ref.device).reshape(1, 1, 1, w)
    return gx, gy


def decode(raw: torch.Tensor, anchors: torch.Tensor, num_classes: int, angle: bool = True,
           ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Raw head output -> boxes, scores, labels, angles (no thresholding, no NMS).

    ``bx = (sigmoid(tx) + cx) * 32``, ``bw = a_w * exp(tw) * 32``; score = sigmoid(to) x
    softmax class probability of the best class; angle = ``atan2(s, c) / 2`` in degrees
    mod 180 (0 when the head has no angle channels).

    Args:
        raw: ``(B, A*(5+C[+2]), H, W)`` head output.
        anchors: ``(A, 2)`` anchor ``(w, h)`` in grid cells.
        num_classes: C.
        angle: the head has the two angle channels.

    Returns:
        ``boxes (B, N, 4)`` xyxy pixels of the network input, ``scores (B, N)``,
        ``labels (B, N)`` int64, ``angle_deg (B, N)`` in [0, 180); ``N = A*H*W``,
        ordered anchor-major (a, y, x).
    """
    p = _split(raw, anchors.shape[0]).float()
    b, a, h, w, _ = p.shape
    gx, gy = _grid(h, w, p)
    aw = anchors[:, 0].to(p).reshape(1, a, 1, 1)
    ah = anchors[:, 1].to(p).reshape(1, a, 1, 1)
    cx = (torch.sigmoid(p[..., 0]) + gx) * STRIDE
    cy = (torch.sigmoid(p[..., 1]) + gy) * STRIDE
    bw = aw * torch.exp(p[..., 2]) * STRIDE
    bh = ah * torch.exp(p[..., 3]) * STRIDE
    boxes = torch.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], -1)
    probs = torch.softmax(p[..., 5:5 + num_classes], dim=-1)
    cls_p, labels = probs.max(dim=-1)
    scores = torch.sigmoid(p[..., 4]) * cls_p
    if angle:
        s, c = p[..., 5 + num_classes], p[..., 6 + num_classes]
        ang = torch.remainder(torch.atan2(s, c) * (90.0 / math.pi), 180.0)
    else:
        ang = torch.zeros_like(scores)
    n = a * h * w
    return boxes.reshape(b, n, 4), scores.reshape(b, n), labels.reshape(b, n), ang.reshape(b, n)


def box_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise IoU of xyxy boxes.

    Shape: a ``(..., N, 4)``, b ``(..., M, 4)`` -> ``(..., N, M)``.
    """
    lt = torch.maximum(a[..., :, None, :2], b[..., None, :, :2])
    rb = torch.minimum(a[..., :, None, 2:], b[..., None, :, 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    area_a = (a[..., 2:] - a[..., :2]).clamp(min=0).prod(-1)
    area_b = (b[..., 2:] - b[..., :2]).clamp(min=0).prod(-1)
    return inter / (area_a[..., :, None] + area_b[..., None, :] - inter).clamp(min=1e-9)


def nms(boxes: torch.Tensor, scores: torch.Tensor, iou_threshold: float) -> torch.Tensor:
    """Greedy non-maximum suppression (what ``torchvision.ops.nms`` does), in torch.

    Args:
        boxes: ``(N, 4)`` xyxy. scores: ``(N,)``.
        iou_threshold: a box is dropped when its IoU with a kept, higher-scoring box is
            strictly greater than this.

    Returns:
        int64 indices of the kept boxes, by decreasing score (ties: lower index first).
    """
    if boxes.numel() == 0:
        return torch.zeros(0, dtype=torch.int64, device=boxes.device)
    order = torch.sort(scores, descending=True, stable=True).indices
    iou = box_iou(boxes[order], boxes[order])
    n = order.numel()
    keep = torch.ones(n, dtype=torch.bool, device=boxes.device)
    suppress = iou > iou_threshold
    for i in range(n):
        if keep[i]:
            keep[i + 1:] &= ~suppress[i, i + 1:]
    return order[keep]


def batched_nms(boxes: torch.Tensor, scores: torch.Tensor, labels: torch.Tensor,
                iou_threshold: float) -> torch.Tensor:
    """NMS done independently per label (boxes of different labels never suppress)."""
    if boxes.numel() == 0:
        return torch.zeros(0, dtype=torch.int64, device=boxes.device)
    offset = labels.to(boxes).unsqueeze(1) * (boxes.max() - boxes.min() + 1)
    return nms(boxes + offset, scores, iou_threshold)


def postprocess(boxes: torch.Tensor, scores: torch.Tensor, labels: torch.Tensor,
                angles: torch.Tensor, score_threshold: float = 0.25,
                iou_threshold: float = 0.45, max_det: int = 20) -> list[dict[str, torch.Tensor]]:
    """Threshold + per-class NMS for each image of a decoded batch.

    Returns:
        one dict per image with ``boxes (K, 4)``, ``scores (K,)``, ``labels (K,)``,
        ``angles (K,)``, best first.
    """
    out = []
    for i in range(boxes.shape[0]):
        sel = scores[i] > score_threshold
        b, s, lab, an = boxes[i][sel], scores[i][sel], labels[i][sel], angles[i][sel]
        keep = batched_nms(b, s, lab, iou_threshold)[:max_det]
        out.append({"boxes": b[keep], "scores": s[keep], "labels": lab[keep], "angles": an[keep]})
    return out


@dataclass(frozen=True)
class LossConfig:
    """YOLOv2 region-loss weights (darknet / lightnet defaults) plus the angle term.

    Args:
        coord_scale, object_scale, noobject_scale, class_scale: darknet's scales.
        angle_scale: weight of the (sin 2t, cos 2t) squared error at responsible anchors.
        ignore_threshold: predictions whose best IoU with any truth exceeds this pay no
            no-object loss.
        prior_images: during the first this-many training images, every non-responsible
            prediction is pulled toward its anchor (centre 0.5, tw = th = 0) with
            ``prior_scale``.
        rescore: objectness target is the IoU of the prediction with its truth (darknet's
            ``rescore=1``) instead of 1.
        giou_scale: weight of ``1 - GIoU`` between each responsible prediction and its truth
            (beyond darknet, 0 = off): the squared errors of offsets and log sizes weigh a
            few pixels across a thin box as little as along it, where IoU is far less
            sensitive; this term pays for what IoU loses.
    """

    coord_scale: float = 1.0
    object_scale: float = 5.0
    noobject_scale: float = 1.0
    class_scale: float = 1.0
    angle_scale: float = 1.0
    ignore_threshold: float = 0.6
    prior_images: int = 12800
    prior_scale: float = 0.01
    rescore: bool = True
    giou_scale: float = 0.0


def generalized_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Element-wise generalised IoU of xyxy boxes (IoU minus the share of the enclosing box
    that neither covers), differentiable; in [-1, 1].

    Shape: a, b ``(N, 4)`` -> ``(N,)``.
    """
    lt = torch.maximum(a[:, :2], b[:, :2])
    rb = torch.minimum(a[:, 2:], b[:, 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    area_a = (a[:, 2:] - a[:, :2]).clamp(min=0).prod(-1)
    area_b = (b[:, 2:] - b[:, :2]).clamp(min=0).prod(-1)
    union = (area_a + area_b - inter).clamp(min=1e-9)
    hull = (torch.maximum(a[:, 2:], b[:, 2:]) - torch.minimum(a[:, :2], b[:, :2])).prod(-1)
    return inter / union - (hull - union) / hull.clamp(min=1e-9)


def encode_targets(targets: torch.Tensor, anchors: torch.Tensor, grid_hw: tuple[int, int],
                   ) -> dict[str, torch.Tensor]:
    """Assign each truth box to its cell and best-shaped anchor (darknet's rule).

    Args:
        targets: ``(B, M, 6)`` rows ``(class, x1, y1, x2, y2, angle_deg)`` in input pixels;
            rows with class < 0 are padding.
        anchors: ``(A, 2)`` grid cells. grid_hw: output grid ``(H, W)``.

    Returns:
        dict of flat tensors over the K valid truths: ``b, a, j, i`` (int64 indices),
        ``txy (K, 2)`` offsets in the cell, ``twh (K, 2)`` log size ratios, ``box (K, 4)``
        grid-unit xyxy, ``cls (K,)``, ``sc (K, 2)`` (sin 2t, cos 2t), ``wh_frac (K,)``
        box area as a fraction of the image.
    """
    h, w = grid_hw
    valid = targets[..., 0] >= 0
    bi, mi = torch.nonzero(valid, as_tuple=True)
    t = targets[bi, mi].float()
    box = t[:, 1:5] / STRIDE
    cxy = (box[:, :2] + box[:, 2:]) / 2
    wh = (box[:, 2:] - box[:, :2]).clamp(min=1e-3)
    gi = cxy[:, 0].floor().clamp(0, w - 1)
    gj = cxy[:, 1].floor().clamp(0, h - 1)
    anc = anchors.to(t)
    inter = torch.minimum(wh[:, None, :], anc[None]).prod(-1)
    shape_iou = inter / (wh.prod(-1)[:, None] + anc.prod(-1)[None] - inter)
    ai = shape_iou.argmax(1)
    rad = torch.deg2rad(t[:, 5]) * 2
    return {
        "b": bi, "a": ai, "j": gj.long(), "i": gi.long(),
        "txy": cxy - torch.stack([gi, gj], -1), "twh": torch.log(wh / anc[ai]),
        "box": box, "cls": t[:, 0].long(), "sc": torch.stack([rad.sin(), rad.cos()], -1),
        "wh_frac": wh.prod(-1) / (h * w),
    }


def _pred_boxes(p: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    """Predicted xyxy boxes in grid units, ``(B, A, H, W, 4)``."""
    _, a, h, w, _ = p.shape
    gx, gy = _grid(h, w, p)
    cx = torch.sigmoid(p[..., 0]) + gx
    cy = torch.sigmoid(p[..., 1]) + gy
    bw = anchors[:, 0].to(p).reshape(1, a, 1, 1) * torch.exp(p[..., 2].clamp(max=8))
    bh = anchors[:, 1].to(p).reshape(1, a, 1, 1) * torch.exp(p[..., 3].clamp(max=8))
    return torch.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], -1)


def yolo_loss(raw: torch.Tensor, targets: torch.Tensor, anchors: torch.Tensor,
              num_classes: int, seen_images: int = 10**9, config: LossConfig = LossConfig(),
              angle: bool = True) -> tuple[torch.Tensor, dict[str, float]]:
    """The YOLOv2 region loss (sum of squared errors as darknet, mean over the batch).

    Terms: coordinates (sigmoid offsets and log sizes, weighted ``2 - w*h``; optionally
    ``1 - GIoU``, see :class:`LossConfig`) and objectness at the responsible anchor of each
    truth; no-object for predictions whose best IoU with
    every truth is <= ``ignore_threshold``; class (cross-entropy of the softmax, darknet's
    gradient); prior warm-up toward the anchors for the first ``prior_images``; the
    ledge-axis term (sin 2t, cos 2t).

    Args:
        raw: ``(B, A*(5+C+2), H, W)`` head output. targets: ``(B, M, 6)`` as in
            :func:`encode_targets`. anchors: ``(A, 2)``. num_classes: C.
        seen_images: images trained on so far (for the prior warm-up).

    Returns:
        ``(loss scalar, {term name: float})``.
    """
    p = _split(raw, anchors.shape[0]).float()
    bsz, _, h, w, _ = p.shape
    enc = encode_targets(targets, anchors, (h, w))
    conf = torch.sigmoid(p[..., 4])
    pboxes = _pred_boxes(p, anchors)
    gt = targets[..., 1:5].float() / STRIDE
    iou = box_iou(pboxes.detach().reshape(bsz, -1, 4), gt)            # (B, N, M)
    iou = iou.masked_fill((targets[..., 0] < 0)[:, None, :], 0.0)
    best = iou.max(-1).values.reshape(conf.shape) if iou.shape[-1] else torch.zeros_like(conf)
    resp = torch.zeros_like(conf, dtype=torch.bool)
    idx = (enc["b"], enc["a"], enc["j"], enc["i"])
    resp[idx] = True
    noobj = (best <= config.ignore_threshold) & ~resp
    terms = {"noobj": config.noobject_scale * (conf[noobj] ** 2).sum()}
    zero = conf.new_zeros(())
    terms["prior"] = zero
    if seen_images < config.prior_images:
        free = ~resp
        xy = torch.sigmoid(p[..., :2]) - 0.5
        prior = (xy ** 2).sum(-1) + (p[..., 2:4] ** 2).sum(-1)
        terms["prior"] = config.prior_scale * prior[free].sum()
    pr = p[idx]
    scale = config.coord_scale * (2.0 - enc["wh_frac"])
    d_xy = ((torch.sigmoid(pr[:, :2]) - enc["txy"]) ** 2).sum(-1)
    d_wh = ((pr[:, 2:4] - enc["twh"]) ** 2).sum(-1)
    terms["coord"] = (scale * (d_xy + d_wh)).sum()
    if config.rescore:
        target_obj = box_iou(pboxes[idx].detach()[:, None], enc["box"][:, None])[:, 0, 0]
    else:
        target_obj = torch.ones_like(conf[idx])
    terms["obj"] = config.object_scale * ((conf[idx] - target_obj) ** 2).sum()
    terms["giou"] = zero
    if config.giou_scale > 0 and pr.shape[0]:
        terms["giou"] = config.giou_scale * (1.0 - generalized_iou(pboxes[idx],
                                                                   enc["box"])).sum()
    if num_classes > 1 and pr.shape[0]:
        ce = F.cross_entropy(pr[:, 5:5 + num_classes], enc["cls"], reduction="sum")
        terms["cls"] = config.class_scale * ce
    else:
        terms["cls"] = zero
    if angle:
        sc = pr[:, 5 + num_classes:7 + num_classes]
        known = torch.isfinite(enc["sc"]).all(-1)  # labels without an angle are skipped
        d_sc = (sc[known] - enc["sc"][known]) ** 2
        terms["angle"] = config.angle_scale * d_sc.sum()
    total = sum(terms.values()) / bsz
    return total, {k: float(v.detach()) / bsz for k, v in terms.items()}


def angle_from_sc(s: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Axis angle in degrees [0, 180) from ``(sin 2t, cos 2t)``."""
    return torch.remainder(torch.atan2(s, c) * (90.0 / math.pi), 180.0)
