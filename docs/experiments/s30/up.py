"""Estimator factories for `ledgepose bench pipeline --estimator up:NAME`
(PYTHONPATH=docs/experiments/s30).

cubic / linear: frames narrower than $UP_BELOW px (default 320) upscaled by the integer $UP_S
(default 2) with that interpolation before the shipped estimator, the camera scaled with
them (`Camera.scaled`); shipped: the shipped estimator; shipped_p1 / detw_p1: the shipped
estimator / with the detector of the weights file $DETW (a `train ledge` run's best.pt, at
its own input size and the shipped thresholds) measuring each box's best pair only
(`PipelineConfig.pair_alternatives=1`).
"""

from __future__ import annotations

import os
from dataclasses import replace

import cv2

from ledgepose.batch import default_estimator


class Upscaled:
    """The estimator on frames upscaled by ``s`` where they are narrower than ``below`` px."""

    def __init__(self, est, below: int, s: int, interp: int) -> None:
        self.est, self.below, self.s, self.interp = est, below, s, interp

    @property
    def config(self):
        return self.est.config

    @config.setter
    def config(self, c) -> None:
        self.est.config = c

    @property
    def last_timings(self):
        return self.est.last_timings

    def __call__(self, frame, camera=None, altitude_m=None, **kw):
        h, w = frame.shape[:2]
        if w < self.below:
            frame = cv2.resize(frame, (w * self.s, h * self.s), interpolation=self.interp)
            if camera is not None:
                camera = camera.scaled(w * self.s, h * self.s)
        return self.est(frame, camera=camera, altitude_m=altitude_m, **kw)


def _upscaled(interp: int, runtime: str, threads: int) -> Upscaled:
    return Upscaled(default_estimator(runtime=runtime, threads=threads),
                    int(os.environ.get("UP_BELOW", "320")), int(os.environ.get("UP_S", "2")),
                    interp)


def cubic(runtime="onnx", threads=1):
    return _upscaled(cv2.INTER_CUBIC, runtime, threads)


def linear(runtime="onnx", threads=1):
    return _upscaled(cv2.INTER_LINEAR, runtime, threads)


def shipped(runtime="onnx", threads=1):
    return default_estimator(runtime=runtime, threads=threads)


def shipped_p1(runtime="onnx", threads=1):
    est = default_estimator(runtime=runtime, threads=threads)
    est.config = replace(est.config, pair_alternatives=1)
    return est


def detw_p1(runtime="onnx", threads=1):
    from ledgepose.detector import LedgeDetector

    est = shipped_p1(runtime, threads)
    est.detector = LedgeDetector.from_weights(
        os.environ["DETW"], runtime="onnx", config=replace(est.detector.config, threads=threads))
    return est
