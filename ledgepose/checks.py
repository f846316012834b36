"""Input checks in one place: every error names the argument and what was received.

Never prints the array itself (frames are large); only type, shape and dtype.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["as_numpy_frame", "check_finite_any", "describe", "check_positive", "check_points"]

_FRAME_DTYPES = (np.uint8, np.uint16, np.int16, np.int32, np.float16, np.float32, np.float64)


def describe(x: Any) -> str:
    """Short description of ``x`` for error messages: type, shape and dtype, never the values."""
    shape = getattr(x, "shape", None)
    dtype = getattr(x, "dtype", None)
    if shape is not None:
        return f"{type(x).__name__} of shape {tuple(shape)} and dtype {dtype}"
    return f"{type(x).__name__}"


def as_numpy_frame(frame: Any, name: str = "frame") -> np.ndarray:
    """Validate a thermal or RGB frame and return it as a numpy array (no copy when possible).

    Accepts numpy arrays and torch tensors of shape ``(H, W)``, ``(H, W, 1)`` or ``(H, W, 3)``
    (``(1, H, W)`` / ``(3, H, W)`` tensors are transposed), dtype uint8, uint16, int16/32 or float.

    Raises:
        TypeError: not an array or tensor, or an unsupported dtype.
        ValueError: wrong number of dimensions or channels, empty, or no finite value.
    """
    try:
        import torch

        if isinstance(frame, torch.Tensor):
            t = frame.detach().cpu()
            if t.ndim == 3 and t.shape[0] in (1, 3) and t.shape[-1] not in (1, 3):
                t = t.permute(1, 2, 0)
            if t.dtype == torch.bfloat16:
                t = t.float()
            frame = t.numpy()
    except ImportError:  # pragma: no cover - torch is a hard dependency
        pass
    if not isinstance(frame, np.ndarray):
        raise TypeError(f"{name} must be a numpy array or torch tensor, got {describe(frame)}")
    if frame.dtype == np.bool_ or not any(frame.dtype == d for d in _FRAME_DTYPES):
        raise TypeError(
            f"{name} has unsupported dtype {frame.dtype} (shape {frame.shape}); expected uint8, "
            "uint16, int16, int32 or float"
        )
    if frame.ndim == 3 and frame.shape[2] == 1:
        frame = frame[..., 0]
    if frame.ndim not in (2, 3) or (frame.ndim == 3 and frame.shape[2] != 3):
        raise ValueError(
            f"{name} must have shape (H, W) or (H, W, 3), got shape {frame.shape} "
            f"(dtype {frame.dtype})"
        )
    if frame.size == 0 or min(frame.shape[:2]) < 2:
        raise ValueError(f"{name} is empty or degenerate: shape {frame.shape}")
    if frame.dtype.kind == "f":
        check_finite_any(frame, name)
    return frame


def check_finite_any(x: np.ndarray, name: str) -> None:
    """Raise ``ValueError`` when ``x`` holds no finite value at all (NaN/inf-only)."""
    if not np.isfinite(x).any():
        raise ValueError(f"{name} has no finite values (all NaN/inf), shape {x.shape}")


def check_positive(value: Any, name: str, allow_none: bool = False) -> float | None:
    """Return ``value`` as a float after checking it is a finite number > 0."""
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a positive number, got {describe(value)}") from None
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {v}")
    return v


def check_points(points: Any, name: str, last_dim: int = 2) -> np.ndarray:
    """Return ``points`` as a float64 ``(N, last_dim)`` array, or raise naming the shape."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1 and arr.size == last_dim:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != last_dim:
        raise ValueError(f"{name} must have shape (N, {last_dim}), got shape {arr.shape}")
    return arr
