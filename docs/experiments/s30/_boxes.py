"""Shared by this folder's scripts: box IoU and the bench's near-axis ledges."""

from __future__ import annotations

from collections.abc import Sequence

from ledgepose.train.det_metrics import box_iou_np


def iou(a: Sequence[float], b: Sequence[float]) -> float:
    """IoU of two ``(x1, y1, x2, y2)`` boxes (the package's pairwise ``box_iou_np``)."""
    return float(box_iou_np(a, b)[0, 0])


def near_axis_samples(n: int = 550) -> list:
    """The detector bench's main frames whose ledge lies within 5 deg of an image axis."""
    from ledgepose.bench.detector import axis_group, render_samples

    return [s for s in render_samples(n, 0, 0)
            if len(s.angles) and axis_group(s.angles[0]) == "axis:0-5"]
