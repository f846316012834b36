"""Detection metrics: AP at IoU 0.5 (VOC all-point interpolation), recall, false positives per
negative frame, ledge-axis angle error. Boxes ``(x1, y1, x2, y2)`` pixels.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["box_iou_np", "match_image", "average_precision", "detection_metrics"]


def box_iou_np(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU, ``(N, 4)`` x ``(M, 4)`` -> ``(N, M)``."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(-1)
    area_a = np.clip(a[:, 2:] - a[:, :2], 0, None).prod(-1)
    area_b = np.clip(b[:, 2:] - b[:, :2], 0, None).prod(-1)
    return inter / np.maximum(area_a[:, None] + area_b[None] - inter, 1e-12)


def match_image(boxes: np.ndarray, scores: np.ndarray, gt: np.ndarray, iou_threshold: float = 0.5,
                ) -> tuple[np.ndarray, np.ndarray]:
    """Greedy VOC matching in score order: each truth is matched at most once.

    Returns:
        ``(tp (N,) bool per detection in the given order, matched_gt (N,) int, -1 if none)``.
    """
    n = len(scores)
    tp = np.zeros(n, bool)
    which = np.full(n, -1)
    if n == 0 or len(gt) == 0:
        return tp, which
    iou = box_iou_np(boxes, gt)
    used = np.zeros(len(gt), bool)
    for i in np.argsort(-np.asarray(scores), kind="stable"):
        j = int(np.argmax(iou[i]))
        if iou[i, j] >= iou_threshold and not used[j]:
            used[j] = True
            tp[i] = True
            which[i] = j
    return tp, which


def average_precision(scores: np.ndarray, tp: np.ndarray, n_gt: int) -> float:
    """Area under the precision envelope (VOC 2010+ all-point). 0 when there is no truth."""
    if n_gt == 0:
        return 0.0
    order = np.argsort(-np.asarray(scores), kind="stable")
    tp = np.asarray(tp, np.float64)[order]
    ctp, cfp = np.cumsum(tp), np.cumsum(1 - tp)
    recall = ctp / n_gt
    precision = ctp / np.maximum(ctp + cfp, 1e-12)
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = np.concatenate([[1.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    idx = np.flatnonzero(mrec[1:] != mrec[:-1])
    return float(((mrec[idx + 1] - mrec[idx]) * mpre[idx + 1]).sum())


def detection_metrics(preds: Sequence[dict], gts: Sequence[np.ndarray],
                      gt_angles: Sequence[np.ndarray] | None = None,
                      score_threshold: float = 0.25, iou_threshold: float = 0.5) -> dict:
    """Dataset metrics.

    Args:
        preds: per image ``{"boxes": (N, 4), "scores": (N,), "angles": (N,) optional,
            "kept": (N,) bool optional}`` (all detections, low threshold, after NMS;
            ``kept``: which of them the operating point keeps, instead of ``score >=
            score_threshold``, for a rule that is not one threshold).
        gts: per image ``(M, 4)`` truth boxes (``(0, 4)`` for a negative frame).
        gt_angles: per image ``(M,)`` truth axis angles (degrees) for the angle error.
        score_threshold: operating point for recall, precision and false positives.

    Returns:
        ``ap50``, ``recall`` and ``precision`` at the operating point, ``max_recall``,
        ``fp_per_negative`` (detections above threshold per negative frame), counts, and
        ``angle_err_median_deg`` / ``angle_err_p95_deg`` of matched detections.
    """
    all_s, all_tp, hits, fps, n_gt, n_neg, ang_err = [], [], 0, 0, 0, 0, []
    n_det_op = 0
    for k, (p, gt) in enumerate(zip(preds, gts, strict=True)):
        boxes, scores = np.asarray(p["boxes"]).reshape(-1, 4), np.asarray(p["scores"]).ravel()
        gt = np.asarray(gt, np.float64).reshape(-1, 4)
        tp, which = match_image(boxes, scores, gt, iou_threshold)
        all_s.append(scores)
        all_tp.append(tp)
        n_gt += len(gt)
        op = (np.asarray(p["kept"], bool).ravel() if "kept" in p
              else scores >= score_threshold)
        n_det_op += int(op.sum())
        hits += int((tp & op).sum())
        if len(gt) == 0:
            n_neg += 1
            fps += int(op.sum())
        if gt_angles is not None and "angles" in p:
            for i in np.flatnonzero(tp & op):
                d = abs(float(p["angles"][i]) - float(np.asarray(gt_angles[k])[which[i]])) % 180
                if np.isfinite(d):
                    ang_err.append(min(d, 180 - d))
    s, t = np.concatenate(all_s) if all_s else np.zeros(0), np.concatenate(all_tp) if all_tp \
        else np.zeros(0, bool)
    return {
        "ap50": average_precision(s, t, n_gt),
        "recall": hits / max(n_gt, 1),
        "precision": hits / max(n_det_op, 1),
        "max_recall": float(t.sum()) / max(n_gt, 1),
        "fp_per_negative": fps / max(n_neg, 1) if n_neg else float("nan"),
        "n_frames": len(gts), "n_gt": n_gt, "n_negative": n_neg,
        "angle_err_median_deg": float(np.median(ang_err)) if ang_err else float("nan"),
        "angle_err_p95_deg": float(np.percentile(ang_err, 95)) if ang_err else float("nan"),
    }
