"""Anchor priors by k-means over training box sizes with the ``1 - IoU`` distance (YOLO9000).

Boxes are compared by shape only (both centred at the origin), so the distance does not
favour large boxes the way Euclidean distance on ``(w, h)`` does.
"""

from __future__ import annotations

import numpy as np

__all__ = ["shape_iou", "kmeans_anchors", "mean_best_iou"]


def shape_iou(wh: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """IoU of centred boxes.

    Shape: wh ``(N, 2)``, centroids ``(K, 2)`` -> ``(N, K)``.
    """
    inter = np.minimum(wh[:, None, 0], centroids[None, :, 0]) * np.minimum(
        wh[:, None, 1], centroids[None, :, 1])
    union = wh[:, None].prod(-1) + centroids[None].prod(-1) - inter
    return inter / np.maximum(union, 1e-12)


def kmeans_anchors(wh: np.ndarray, k: int = 5, seed: int = 0, iters: int = 300,
                   ) -> np.ndarray:
    """k-means on box sizes with distance ``1 - IoU``; centroids are the cluster medians.

    Args:
        wh: ``(N, 2)`` box widths and heights (any unit; the result is in the same unit).
        k: number of anchors. seed: for the initial choice (k-means++ on ``1 - IoU``).

    Returns:
        ``(k, 2)`` anchors sorted by area.

    Raises:
        ValueError: ``wh`` not ``(N, 2)`` with N >= k, or non-positive sizes.
    """
    wh = np.asarray(wh, np.float64)
    if wh.ndim != 2 or wh.shape[1] != 2 or len(wh) < k:
        raise ValueError(f"wh must have shape (N, 2) with N >= k={k}, got {wh.shape}")
    if not (np.isfinite(wh).all() and (wh > 0).all()):
        raise ValueError("wh must hold finite sizes > 0")
    rng = np.random.default_rng(seed)
    cent = wh[rng.integers(len(wh))][None]
    while len(cent) < k:
        d = (1 - shape_iou(wh, cent)).min(1) ** 2
        cent = np.vstack([cent, wh[rng.choice(len(wh), p=d / d.sum()) if d.sum() > 0
                                   else rng.integers(len(wh))]])
    assign = None
    for _ in range(iters):
        new = np.argmax(shape_iou(wh, cent), axis=1)
        if assign is not None and np.array_equal(new, assign):
            break
        assign = new
        for j in range(k):
            if (assign == j).any():
                cent[j] = np.median(wh[assign == j], axis=0)
    return cent[np.argsort(cent.prod(1))]


def mean_best_iou(wh: np.ndarray, anchors: np.ndarray) -> float:
    """Average over boxes of the best shape IoU with any anchor (the paper's "Avg IOU")."""
    return float(shape_iou(np.asarray(wh, np.float64), np.asarray(anchors, np.float64))
                 .max(1).mean())
