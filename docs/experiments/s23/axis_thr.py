"""Estimator factories (`ledgepose bench pipeline --estimator axis_thr:NAME`,
PYTHONPATH=docs/experiments/s23): the detector keeps boxes near an image axis at a lower
score (every pose returned, min_score 0, so that the JSON's scores can be swept by
docs/experiments/s22/combine.py).

near_axis.py: the detector's right boxes within 5 deg of an image axis score a median 0.52
against 0.85 at 30-45 deg (darknet's rescore trains objectness to the IoU of a box, and a
thin box's IoU is low), and 8 of 38 such ledges get no box at the shipped 0.40.

shipped: the shipped estimator, every pose returned ($PVW: another verifier file). Since
this session the shipped detector has the rule itself (`DetectorConfig.axis_score_threshold`
0.25 within 10 deg, from the manifest): run after that, `shipped` is `low25_10` (the same
165 / 11 poses on the tuning frames); the comparisons in the README were run before.
low<T>_<A>: boxes whose predicted angle lies within A deg of an image axis are kept from
score T (the others from the shipped threshold); their scores are unchanged. (The numbers
in the README were measured with a wrapper of the detector that did this before the
package had the rule; the factories now set the rule itself, with the same poses: 165 / 11
for `low25_10` on the tuning frames either way.)
boost10: near-axis scores multiplied by up to 1.6 instead (linear from 1.6 at the axis to
1 at 10 deg), boxes kept from the shipped threshold on the boosted score.
detw: the detector of the training run weights $DETW in place of the shipped one, at
the shipped detector's thresholds.
"""

from __future__ import annotations

import os
from dataclasses import replace

from ledgepose.detector import shipped_score_threshold
from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig
from ledgepose.verifier import load_verifier


class _BoostDetector:
    """The shipped detector run at ``thr / boost``; near-axis scores multiplied by up to
    ``boost`` (linear from ``boost`` at the axis to 1 at ``axis_deg``), a box kept if its
    boosted score reaches the shipped threshold."""

    def __init__(self, det, axis_deg, boost):
        self.det, self.axis, self.boost = det, axis_deg, boost
        self.thr = shipped_score_threshold()
        det.config = replace(det.config, score_threshold=self.thr / boost,
                             axis_score_threshold=None)

    def _keep(self, dets):
        out = []
        for d in dets:
            a = d.angle_deg % 90.0 if d.angle_deg is not None else 45.0
            ax = min(a, 90.0 - a)
            s = d.score
            if ax < self.axis:
                s = min(1.0, s * (self.boost - (self.boost - 1.0) * ax / self.axis))
            if s >= self.thr:
                out.append(replace(d, score=s))
        return sorted(out, key=lambda d: -d.score)

    def __call__(self, frame):
        return self._keep(self.det(frame))

    def batch(self, frames):
        return [self._keep(d) for d in self.det.batch(frames)]

    def __getattr__(self, name):
        return getattr(self.det, name)


def shipped(runtime="onnx", threads=1):
    est = LedgePoseEstimator.from_pretrained(runtime=runtime, threads=threads,
                                             config=PipelineConfig(min_score=0.0))
    if os.environ.get("PVW"):
        est.verifier = load_verifier(os.environ["PVW"])
    return est


def _low(low, axis_deg, runtime="onnx", threads=1):
    """The detector's own near-axis rule (``DetectorConfig.axis_score_threshold``) at
    ``low`` within ``axis_deg`` deg."""
    est = shipped(runtime, threads)
    est.detector.config = replace(est.detector.config, axis_score_threshold=low,
                                  axis_window_deg=axis_deg)
    return est


def low25_10(runtime="onnx", threads=1):
    return _low(0.25, 10.0, runtime, threads)


def low30_10(runtime="onnx", threads=1):
    return _low(0.30, 10.0, runtime, threads)


def low25_5(runtime="onnx", threads=1):
    return _low(0.25, 5.0, runtime, threads)


def low20_10(runtime="onnx", threads=1):
    return _low(0.20, 10.0, runtime, threads)


def low25_15(runtime="onnx", threads=1):
    return _low(0.25, 15.0, runtime, threads)


def boost10(runtime="onnx", threads=1):
    est = shipped(runtime, threads)
    est.detector = _BoostDetector(est.detector, 10.0, 1.6)
    return est


def detw(runtime="onnx", threads=1):
    """The shipped estimator with the detector of the training run weights $DETW (e.g. the
    `--no-rescore` fine-tune) at the shipped detector's thresholds."""
    from ledgepose.detector import LedgeDetector

    est = shipped(runtime, threads)
    est.detector = LedgeDetector.from_weights(os.environ["DETW"], runtime="onnx",
                                              config=replace(est.detector.config,
                                                             threads=threads))
    return est
