"""Result types returned at the public API: :class:`LedgePose`, :class:`Detection`,
:class:`Landmark`. All frozen dataclasses with a JSON-ready ``to_dict()``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["Detection", "LedgePose", "Landmark", "LANDMARK_CLASSES", "RUNTIMES"]

#: ledge detector runtimes: torch eager, onnxruntime float32, onnxruntime on the static INT8
#: model (:func:`ledgepose.export.quantize_int8`)
RUNTIMES: tuple[str, ...] = ("torch", "onnx", "onnx-int8")

LANDMARK_CLASSES: tuple[str, ...] = (
    "t_shape", "h_shape", "eight_squares", "concentric_circles", "h_in_circles",
)

Box = tuple[float, float, float, float]
Segment = tuple[float, float, float, float]


def _plain(value: Any) -> Any:
    """numpy scalars / arrays / tuples -> plain Python for JSON."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


@dataclass(frozen=True)
class Detection:
    """One detector output.

    Attributes:
        box: ``(x1, y1, x2, y2)`` float pixels of the raw (distorted) frame.
        score: objectness x class probability in [0, 1].
        label: class name (``"ledge"`` for the ledge detector).
        angle_deg: predicted long-axis angle in [0, 180) (``atan2(dv, du) mod 180``), or
            ``None`` when the head has no angle output.
    """

    box: Box
    score: float
    label: str = "ledge"
    angle_deg: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return _plain(asdict(self))


@dataclass(frozen=True)
class LedgePose:
    """The ledge seen in one frame.

    Attributes:
        box: ``(x1, y1, x2, y2)`` pixels of the raw frame (the region searched).
        score: confidence in [0, 1]: from :class:`ledgepose.LedgePoseEstimator` with a
            camera and an altitude, the pose verifier's probability that the pose is right
            (:mod:`ledgepose.verifier`); otherwise detector score x geometry score (the
            geometry stage alone: its pair score).
        edges: the two edge segments ``((u1, v1, u2, v2), (u1, v1, u2, v2))`` in undistorted
            pixels.
        orientation_deg: long-axis angle, ``atan2(dv, du) mod 180``, undistorted pixels.
        width_px: perpendicular distance between the edges, undistorted pixels.
        width_m: perpendicular distance between the edges on the ledge plane, metres.
        yaw_deg: the ledge axis on the plane, ``atan2(dY, dX) mod 180`` (camera X right, Y down).
        center_m: ``(X, Y, Z)`` metres, camera frame: the point of the centre line nearest to
            where the optical axis meets the plane.
        sigma_orientation_deg, sigma_width_m: 1-sigma uncertainties of a right pose (degrees,
            metres): the edge fit's endpoint noise, scaled, plus a noise of each edge's
            position, through the back-projection's Jacobian; calibrated on rendered scenes
            (``GeometryConfig.sigma_endpoint_scale`` / ``sigma_offset_px``): about 60 % of
            right poses' errors lie within 1 sigma and 81-86 % within 2 (heavier tails than
            a Gaussian). They do not tell a wrong pose (another pair of lines): ``score`` does.

    Metric fields are ``None`` when no camera or no altitude was given.
    """

    box: Box
    score: float
    edges: tuple[Segment, Segment]
    orientation_deg: float
    width_px: float
    width_m: float | None = None
    yaw_deg: float | None = None
    center_m: tuple[float, float, float] | None = None
    sigma_orientation_deg: float | None = None
    sigma_width_m: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (plain floats and lists)."""
        return _plain(asdict(self))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LedgePose:
        """Inverse of :meth:`to_dict` (e.g. a ``ledgepose batch`` row's ``pose``).

        Raises:
            ValueError: not a dict of a pose's fields (the message names what is wrong).
        """
        if not isinstance(d, dict):
            raise ValueError(f"a pose must be a dict of its fields, got {type(d).__name__}")
        try:
            f = dict(d)
            f["box"] = tuple(float(v) for v in f["box"])
            f["edges"] = tuple(tuple(float(v) for v in e) for e in f["edges"])
            if f.get("center_m") is not None:
                f["center_m"] = tuple(float(v) for v in f["center_m"])
            return cls(**f)
        except (TypeError, KeyError, ValueError) as exc:
            raise ValueError(f"not a ledgepose pose ({type(exc).__name__}: {exc})") from None


@dataclass(frozen=True)
class Landmark:
    """One landing landmark.

    Attributes:
        label: one of :data:`LANDMARK_CLASSES`.
        box: ``(x1, y1, x2, y2)`` pixels of the input image.
        score: class score = P(class | object) x confidence.
        class_scores: score per class name.
        center_px: ``(u, v)`` box centre, pixels.
    """

    label: str
    box: Box
    score: float
    class_scores: dict[str, float]
    center_px: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        return _plain(asdict(self))
