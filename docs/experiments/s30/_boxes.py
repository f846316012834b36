"""Shared by this folder's scripts: box IoU and the bench's near-axis ledges."""

from __future__ import annotations

from collections.abc import Sequence


def iou(a: Sequence[float], b: Sequence[float]) -> float:
    """IoU of two ``(x1, y1, x2, y2)`` boxes (0 for an empty union)."""
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - ix * iy
    return ix * iy / union if union > 0 else 0.0


def near_axis_samples(n: int = 550) -> list:
    """The detector bench's main frames whose ledge lies within 5 deg of an image axis."""
    from ledgepose.bench.detector import axis_group, render_samples

    return [s for s in render_samples(n, 0, 0)
            if len(s.angles) and axis_group(s.angles[0]) == "axis:0-5"]
