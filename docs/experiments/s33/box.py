"""Factories for `ledgepose bench pipeline --estimator box:NAME` (PYTHONPATH=docs/experiments/s33):
the shipped estimator with every pose returned, its detector boxes moved towards the truth
(an oracle, to measure what a better box is worth through the pipeline and the shipped
verifier), or refined by a box refiner file.

mix: each detector box with IoU >= 0.1 to the frame's true box moves a fraction $MIX of the
     way to it (the truth re-rendered from $ORACLE_SEED, $ORACLE_N ledge frames, the three
     382 x 288 lenses, as the pipeline bench renders them); other boxes as they are.
refiner: the box refiner checkpoint $REFINER (``best.pt`` of ``train ledge-refiner``).
"""

from __future__ import annotations

import hashlib
import os

import numpy as np

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig

PRESETS = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80")


def _iou(a, b):
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - iw * ih
    return iw * ih / max(u, 1e-9)


class OracleMix:
    """``refine(frame, boxes)`` moving boxes a fraction of the way to the true box."""

    def __init__(self, seed: int, n: int, frac: float) -> None:
        from ledgepose.synth.thermal import render_scene

        self.frac = frac
        self.truth = {}
        for i in range(n):
            sc = render_scene(seed + i, preset=PRESETS[i % 3], negative=False)
            self.truth[hashlib.sha1(sc.frame.tobytes()).hexdigest()] = np.array(sc.ledge.box)

    def refine(self, frame, boxes):
        b = np.asarray(boxes, np.float64).reshape(-1, 4).copy()
        t = self.truth.get(hashlib.sha1(np.ascontiguousarray(frame).tobytes()).hexdigest())
        if t is not None:
            for k in range(len(b)):
                if _iou(b[k], t) >= 0.1:
                    b[k] += self.frac * (t - b[k])
        return b, np.ones(len(b))


def _est(runtime, threads, refiner=None):
    est = LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                             config=PipelineConfig(min_score=0.0))
    est.box_refiner = refiner
    return est


def mix(runtime="onnx", threads=1):
    return _est(runtime, threads, OracleMix(int(os.environ["ORACLE_SEED"]),
                                            int(os.environ.get("ORACLE_N", "300")),
                                            float(os.environ["MIX"])))


def refiner(runtime="onnx", threads=1):
    import torch
    from ledgepose.models.ledge_refiner import LedgeRefiner

    payload = torch.load(os.environ["REFINER"], map_location="cpu", weights_only=True)
    return _est(runtime, threads, LedgeRefiner.from_payload(payload))


def refiner_geometry_only(runtime="onnx", threads=1):
    """As ``refiner``, but the verifier reads the detector's own box (its size feature), not
    the refined one: the refined box feeds the geometry stage only."""
    est = refiner(runtime, threads)
    geometry, final = est._geometry, est._final_score
    original = []

    def recording_geometry(frame, detections, *a, **k):
        original[:] = list(detections)
        return geometry(frame, detections, *a, **k)

    def final_score(pose, det, gdebug, rank, frame, camera):
        src = original[rank] if rank < len(original) else det
        return final(pose, src, gdebug, rank, frame, camera)

    est._geometry, est._final_score = recording_geometry, final_score
    return est


class _PartStep:
    """The refiner's box moved only ``step`` of the way from the detector's box."""

    def __init__(self, refiner, step):
        self.refiner, self.step = refiner, step

    def refine(self, frame, boxes):
        b = np.asarray(boxes, np.float64).reshape(-1, 4)
        new, prob = self.refiner.refine(frame, b)
        return b + self.step * (new - b), prob


def refiner_step(runtime="onnx", threads=1):
    """As ``refiner``, the box moved a fraction $STEP of the refiner's correction."""
    est = refiner(runtime, threads)
    est.box_refiner = _PartStep(est.box_refiner, float(os.environ["STEP"]))
    return est


class _FlipTTA:
    """The shipped patch verifier, its probability averaged (in logits, $TTA_MODE "logit", or
    probabilities, "prob") over each pose's patches as they are and reversed along the
    ledge (the columns): a mirrored scene is as likely as the scene."""

    def __init__(self, ver, mode):
        self.ver, self.mode = ver, mode
        self.needs_patch = True
        self.threshold = ver.threshold

    def patch(self, *a):
        return self.ver.patch(*a)

    def __call__(self, x, p):
        p = np.asarray(p)
        a = np.asarray(self.ver(x, p), np.float64)
        b = np.asarray(self.ver(x, np.ascontiguousarray(p[..., ::-1])), np.float64)
        if self.mode == "prob":
            return 0.5 * (a + b)
        la, lb = (np.log(np.clip(v, 1e-9, 1 - 1e-9) / np.clip(1 - v, 1e-9, 1)) for v in (a, b))
        return 1.0 / (1.0 + np.exp(-0.5 * (la + lb)))


def flip_tta(runtime="onnx", threads=1):
    """The shipped estimator, every pose returned, its verifier averaged over flipped patches."""
    est = _est(runtime, threads)
    est.verifier = _FlipTTA(est.verifier, os.environ.get("TTA_MODE", "logit"))
    return est
