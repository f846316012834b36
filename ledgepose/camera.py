"""Pinhole camera with OpenCV (Brown-Conrady) distortion: presets, calibration files, and
point mapping through kornia.

Conventions: pixels u right, v down, pixel centres at integer coordinates (OpenCV); camera
frame X right, Y down, Z along the optical axis, metres. Distortion coefficients in OpenCV
order ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ledgepose.checks import describe

__all__ = ["Camera", "PRESETS"]

# name: (width, height, horizontal FOV deg, vertical FOV deg). Nominal intrinsics from the lens
# FOV (datasheet values, rounded); no distortion. Calibrate the lens at hand for real flights.
PRESETS: dict[str, tuple[int, int, float, float]] = {
    "optris-pi450-o29": (382, 288, 29.0, 22.0),
    "optris-pi450-o53": (382, 288, 53.0, 38.0),
    "optris-pi450-o80": (382, 288, 80.0, 54.0),
    "flir-lepton-3.5": (160, 120, 57.0, 44.0),
    "flir-boson-640": (640, 512, 50.0, 40.0),
}


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics plus OpenCV distortion.

    Args:
        fx, fy: focal lengths in pixels.
        cx, cy: principal point in pixels (pixel centres at integers).
        width, height: image size in pixels.
        dist: OpenCV distortion coefficients (4, 5 or 8 values), default none.

    Example:
        >>> cam = Camera.preset("optris-pi450-o53")
        >>> cam.width, cam.height
        (382, 288)
        >>> uv = cam.project(np.array([[0.0, 0.0, 3.0]]))
        >>> np.allclose(uv, [[cam.cx, cam.cy]])
        True
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    dist: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))
    name: str | None = None

    def __post_init__(self) -> None:
        for key in ("fx", "fy"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"Camera.{key} must be a finite number > 0, got {v!r}")
        for key in ("cx", "cy"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"Camera.{key} must be a finite number, got {v!r}")
        for key in ("width", "height"):
            v = getattr(self, key)
            if not (isinstance(v, (int, np.integer)) and v > 0):
                raise ValueError(f"Camera.{key} must be a positive integer, got {v!r}")
        dist = tuple(float(d) for d in self.dist)
        if len(dist) not in (4, 5, 8) or not all(math.isfinite(d) for d in dist):
            raise ValueError(f"Camera.dist must hold 4, 5 or 8 finite values, got {len(dist)}")
        object.__setattr__(self, "dist", dist)

    # ----------------------------------------------------------------- construction
    @staticmethod
    def presets() -> list[str]:
        """Names accepted by :meth:`preset`."""
        return sorted(PRESETS)

    @classmethod
    def preset(cls, name: str) -> Camera:
        """Nominal camera from a lens field of view (square-ish pixels, centred, no distortion)."""
        if name not in PRESETS:
            raise ValueError(f"unknown camera preset {name!r}; choose one of {cls.presets()}")
        w, h, hfov, vfov = PRESETS[name]
        fx = (w / 2) / math.tan(math.radians(hfov) / 2)
        fy = (h / 2) / math.tan(math.radians(vfov) / 2)
        return cls(fx, fy, (w - 1) / 2, (h - 1) / 2, w, h, name=name)

    @classmethod
    def from_matrix(cls, K: Any, width: int, height: int, dist: Any = None) -> Camera:
        """Camera from a 3x3 intrinsic matrix and optional OpenCV distortion vector."""
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3):
            raise ValueError(f"camera matrix must be 3x3, got shape {K.shape}")
        d = (0.0,) * 5 if dist is None else tuple(np.asarray(dist, np.float64).ravel())
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                   int(width), int(height), d)

    @classmethod
    def from_file(cls, path: str | Path) -> Camera:
        """Read an OpenCV calibration file (YAML/XML via ``cv2.FileStorage``, or JSON).

        Keys: ``camera_matrix`` (3x3, an ``opencv-matrix`` or nested list / ``{"rows", "cols",
        "data"}`` in JSON), ``distortion_coefficients`` (optional), ``image_width``,
        ``image_height``.

        Raises:
            ValueError: missing file, unreadable file, or a missing / malformed key (named).
        """
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"calibration file not found: {path}")
        if path.suffix.lower() == ".json":
            try:
                data = json.loads(path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise ValueError(f"calibration file {path} is not valid JSON: {exc}") from None
            if not isinstance(data, dict):
                raise ValueError(f"calibration file {path}: expected a JSON object at the top")
            get = data.get
        else:
            get = _read_opencv_storage(path)
        K = _matrix(get("camera_matrix"), "camera_matrix", path)
        dist = get("distortion_coefficients")
        dist = None if dist is None else _matrix(dist, "distortion_coefficients", path).ravel()
        size = []
        for key in ("image_width", "image_height"):
            v = get(key)
            if v is None:
                raise ValueError(f"calibration file {path} has no {key}")
            size.append(int(v))
        if K.shape != (3, 3):
            raise ValueError(f"calibration file {path}: camera_matrix must be 3x3, got {K.shape}")
        try:
            return cls.from_matrix(K, size[0], size[1], dist)
        except ValueError as exc:
            raise ValueError(f"calibration file {path}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (round-trips through ``Camera(**d)``)."""
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "width": self.width, "height": self.height, "dist": list(self.dist),
                "name": self.name}

    def scaled(self, width: int, height: int) -> Camera:
        """The same lens seen at another resolution (intrinsics scaled, centres kept aligned)."""
        sx, sy = width / self.width, height / self.height
        return replace(self, fx=self.fx * sx, fy=self.fy * sy, cx=(self.cx + 0.5) * sx - 0.5,
                       cy=(self.cy + 0.5) * sy - 0.5, width=int(width), height=int(height))

    # ----------------------------------------------------------------- tensors
    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix (float64)."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], np.float64)

    @property
    def has_distortion(self) -> bool:
        return any(d != 0.0 for d in self.dist)

    def K_tensor(self, dtype: torch.dtype = torch.float64) -> torch.Tensor:
        return torch.tensor(self.K, dtype=dtype)

    def dist_tensor(self, dtype: torch.dtype = torch.float64) -> torch.Tensor:
        d = list(self.dist)
        d += [0.0] * ((5 if len(d) <= 5 else 8) - len(d))
        return torch.tensor(d, dtype=dtype)

    # ----------------------------------------------------------------- point maps
    def undistort_points(self, uv: Any) -> Any:
        """Distorted pixels -> ideal pinhole pixels (same K). Shape ``(N, 2)`` -> ``(N, 2)``.

        numpy in, numpy out; a torch tensor stays a tensor (differentiable, through kornia).
        """
        return self._map(uv, inverse=True)

    def distort_points(self, uv: Any) -> Any:
        """Ideal pinhole pixels -> distorted pixels (same K). Shape ``(N, 2)`` -> ``(N, 2)``."""
        return self._map(uv, inverse=False)

    def _map(self, uv: Any, inverse: bool) -> Any:
        from kornia.geometry.calibration import distort_points, undistort_points

        is_np = not isinstance(uv, torch.Tensor)
        t = torch.as_tensor(np.asarray(uv, np.float64) if is_np else uv)
        if t.ndim != 2 or t.shape[-1] != 2:
            raise ValueError(f"points must have shape (N, 2), got {describe(t)}")
        if not self.has_distortion or t.shape[0] == 0:
            out = t.clone()
        else:
            K, d = self.K_tensor(t.dtype), self.dist_tensor(t.dtype)
            fn = undistort_points if inverse else distort_points
            kwargs = {"num_iters": 20} if inverse else {}
            out = fn(t[None], K[None], d[None], **kwargs)[0]
        return out.numpy() if is_np else out

    def project(self, points_cam: Any) -> Any:
        """Camera-frame points ``(N, 3)`` metres -> distorted pixels ``(N, 2)``."""
        is_np = not isinstance(points_cam, torch.Tensor)
        p = torch.as_tensor(np.asarray(points_cam, np.float64) if is_np else points_cam)
        if p.ndim != 2 or p.shape[-1] != 3:
            raise ValueError(f"points_cam must have shape (N, 3), got {describe(p)}")
        uv = torch.stack([self.fx * p[:, 0] / p[:, 2] + self.cx,
                          self.fy * p[:, 1] / p[:, 2] + self.cy], dim=-1)
        uv = self.distort_points(uv)
        return uv.numpy() if is_np else uv

    def unproject(self, uv: Any, depth: Any = 1.0) -> Any:
        """Distorted pixels ``(N, 2)``, depth along Z (scalar or ``(N,)``) -> points ``(N, 3)``."""
        is_np = not isinstance(uv, torch.Tensor)
        t = torch.as_tensor(np.asarray(uv, np.float64) if is_np else uv)
        und = self.undistort_points(t)
        z = torch.as_tensor(depth, dtype=und.dtype).expand(und.shape[0])
        xyz = torch.stack([(und[:, 0] - self.cx) / self.fx * z,
                           (und[:, 1] - self.cy) / self.fy * z, z], dim=-1)
        return xyz.numpy() if is_np else xyz


def _read_opencv_storage(path: Path):
    import cv2

    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        ok = fs.isOpened()
    except Exception as exc:  # cv2.error, or SystemError from the parser on binary junk
        raise ValueError(f"calibration file {path} could not be parsed: {exc}") from None
    if not ok:
        raise ValueError(f"calibration file {path} could not be opened by cv2.FileStorage")

    def get(key: str):
        node = fs.getNode(key)
        if node.empty() or node.isNone():
            return None
        if node.isMap() or node.isSeq():
            m = node.mat()
            if m is None and node.isSeq():
                m = np.array([node.at(i).real() for i in range(node.size())])
            return m
        return node.real()

    return get


def _matrix(value: Any, key: str, path: Path) -> np.ndarray:
    if value is None:
        raise ValueError(f"calibration file {path} has no {key}")
    if isinstance(value, dict):
        try:
            arr = np.asarray(value["data"], np.float64).reshape(value["rows"], value["cols"])
        except (KeyError, ValueError, TypeError) as exc:
            raise ValueError(f"calibration file {path}: malformed {key} ({exc})") from None
    else:
        try:
            arr = np.asarray(value, np.float64)
        except (ValueError, TypeError):
            raise ValueError(f"calibration file {path}: {key} is not numeric") from None
    if not np.isfinite(arr).all():
        raise ValueError(f"calibration file {path}: {key} holds non-finite values")
    return arr
