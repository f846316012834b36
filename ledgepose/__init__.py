"""ledgepose: roof-ledge pose from one thermal frame, and RGB landing-landmark guidance.

Public API (see DESIGN.md)::

    import ledgepose as lp
    cam = lp.Camera.preset("optris-pi450-o53")
    pose = lp.geometry.estimate(frame, box=(x1, y1, x2, y2), camera=cam, altitude_m=3.0)
"""

from __future__ import annotations

import importlib
from typing import Any

from ledgepose.camera import Camera
from ledgepose.io import read_frame
from ledgepose.types import LANDMARK_CLASSES, Detection, Landmark, LedgePose

__version__ = "0.1.0"

# Heavier parts load on first use so that `import ledgepose` stays fast.
_LAZY = {
    "geometry": ("ledgepose.geometry", None),
    "models": ("ledgepose.models", None),
    "synth": ("ledgepose.synth", None),
    "LedgeDetector": ("ledgepose.detector", "LedgeDetector"),
    "LedgePoseEstimator": ("ledgepose.pipeline", "LedgePoseEstimator"),
    "LandmarkDetector": ("ledgepose.landmarks", "LandmarkDetector"),
    "LedgeTracker": ("ledgepose.track", "LedgeTracker"),
    "landing": ("ledgepose.landing", None),
}

__all__ = [
    "Camera", "read_frame", "LedgePose", "Detection", "Landmark", "LANDMARK_CLASSES",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attr = _LAZY[name]
        mod = importlib.import_module(module)
        value = mod if attr is None else getattr(mod, attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ledgepose' has no attribute {name!r}")
