"""Networks: DarkNet-19, YOLOv2 with the ledge-axis head (decode, NMS, loss), k-means anchors.

Served as ``ledgepose.models``; import it as ``ledgepose.models``, never ``models``.
"""

from __future__ import annotations

from ledgepose.models.anchors import kmeans_anchors, mean_best_iou, shape_iou
from ledgepose.models.darknet19 import DarkNet19, DarkNet19Config
from ledgepose.models.yolov2 import (
    DEFAULT_ANCHORS,
    DecodedYOLOv2,
    LossConfig,
    YOLOv2,
    YOLOv2Config,
    batched_nms,
    box_iou,
    decode,
    encode_targets,
    nms,
    postprocess,
    reorg,
    yolo_loss,
)

__all__ = [
    "DarkNet19", "DarkNet19Config", "YOLOv2", "YOLOv2Config", "DecodedYOLOv2", "LossConfig",
    "reorg", "decode", "nms", "batched_nms", "postprocess", "yolo_loss", "encode_targets",
    "box_iou", "kmeans_anchors", "mean_best_iou", "shape_iou", "DEFAULT_ANCHORS",
]
