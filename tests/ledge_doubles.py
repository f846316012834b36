"""Test doubles for the pipeline and batch machinery (a helper module, not a test file).

``OracleDetector`` stands in for the trained detector where a test is about the machinery
(ordering, resume, bad files, composition), not about detection quality: it returns the
*true* box and axis angle of a frame, looked up by a hash of the frame's pixels in a table
the test writes from the renderer's ground truth. Frames not in the table get no detection.

For ``ledgepose batch`` run as a subprocess: ``--estimator ledge_doubles:oracle_estimator``
with this folder on ``PYTHONPATH``, the table's path in ``LEDGEPOSE_ORACLE`` and an optional
per-frame delay in ``LEDGEPOSE_ORACLE_DELAY_S`` (so a test can kill a run mid-way).
The geometry stage behind it is the real one.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig, default_geometry_config
from ledgepose.types import Detection


def frame_key(frame: np.ndarray) -> str:
    """Hash of a frame's pixels, shape and dtype."""
    a = np.ascontiguousarray(frame)
    h = hashlib.sha1(a.tobytes())
    h.update(f"{a.shape}{a.dtype}".encode())
    return h.hexdigest()


class OracleDetector:
    """Returns the true box (score ``score``, angle = true orientation) of known frames."""

    def __init__(self, table: dict[str, dict[str, Any]], delay_s: float = 0.0,
                 score: float = 1.0) -> None:
        self.table = table
        self.delay_s = delay_s
        self.score = score
        self.calls = 0
        self.batch_calls = 0

    @classmethod
    def from_env(cls) -> OracleDetector:
        table = json.loads(Path(os.environ["LEDGEPOSE_ORACLE"]).read_text())
        return cls(table, float(os.environ.get("LEDGEPOSE_ORACLE_DELAY_S", "0")))

    def __call__(self, frame: np.ndarray) -> list[Detection]:
        self.calls += 1
        if self.delay_s:
            time.sleep(self.delay_s)
        entry = self.table.get(frame_key(frame))
        if entry is None:
            return []
        return [Detection(box=tuple(entry["box"]), score=self.score, label="ledge",
                          angle_deg=entry.get("angle_deg"))]

    def batch(self, frames: list[np.ndarray]) -> list[list[Detection]]:
        self.batch_calls += 1
        return [self(f) for f in frames]


def oracle_entry(scene: Any) -> dict[str, Any]:
    """Table entry for a rendered scene with a ledge."""
    return {"box": [float(v) for v in scene.ledge.box],
            "angle_deg": float(scene.ledge.orientation_deg)}


def sample_scenes() -> list[Any]:
    """The bundled sample frames with their truth (``Scene`` with the frame filled in)."""
    from ledgepose.batch import list_frames, sample_dir
    from ledgepose.io import read_frame
    from ledgepose.synth.thermal import Scene

    out = []
    for rel in list_frames(sample_dir()):
        truth = json.loads((sample_dir() / rel).with_suffix(".json").read_text())
        out.append(Scene.from_dict(truth, frame=read_frame(sample_dir() / rel)))
    return out


def oracle_pipeline(detector: OracleDetector) -> LedgePoseEstimator:
    """The estimator the batch tests run: ``detector`` + the real geometry stage, with the
    crop margin's floor at 10 px and LSD at 0.8 of the resolution (the pipeline's settings
    before the seventeenth and eighteenth sessions). The oracle's boxes are true boxes,
    which need neither the wider margin nor the coarser LSD of large detector boxes, and
    which of the sample frames give a pose without a camera was set with them, at the
    unverified threshold of then (0.05; the shipped one is
    :data:`ledgepose.pipeline.UNVERIFIED_MIN_SCORE`)."""
    gcfg = default_geometry_config(margin_px=10.0, lsd_scale=0.8)
    return LedgePoseEstimator(detector, geometry_config=gcfg,
                              config=PipelineConfig(min_score=0.05))


def oracle_estimator(runtime: str = "onnx", threads: int | None = None) -> LedgePoseEstimator:
    """Factory for ``ledgepose batch --estimator``: :func:`oracle_pipeline` on the table in
    ``LEDGEPOSE_ORACLE``."""
    return oracle_pipeline(OracleDetector.from_env())


TINY_INPUT_HW = (64, 96)


def ship_tiny_detector(folder: Path) -> tuple[Path, object]:
    """A tiny random-weights YOLOv2 (width 0.125, two anchors, a few confident boxes so that
    detections exist), trained-checkpoint ``best.pt`` and shipped as ``tiny`` into ``folder``
    (its own manifest). Returns ``(shipped weights path, model)``."""
    import torch
    from ledgepose.models.yolov2 import YOLOv2, YOLOv2Config

    from ledgepose.detector import write_shipped_weights
    from ledgepose.train.ledge import TrainConfig, export_weights

    torch.manual_seed(0)
    model = YOLOv2(YOLOv2Config(width=0.125, anchors=((1.0, 2.0), (2.0, 1.0))))
    with torch.no_grad():
        model.head.bias[4::8] += 4.0
    export_weights(model.eval(), folder / "best.pt", TrainConfig(input_hw=TINY_INPUT_HW),
                   {"ap50": 0.5})
    path = write_shipped_weights(folder / "best.pt", "tiny", {"epochs": 0}, {"ap50": 0.5},
                                 out_dir=folder)
    return path, model
