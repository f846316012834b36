"""Batched pre-processing for the detector (kornia): robust percentile normalisation and
letterbox to the network size, with the inverse map for boxes.

Conventions: pixel centres at integer coordinates, so scaling by ``s`` maps
``u -> (u + 0.5) * s - 0.5`` (what ``align_corners=False`` resampling does); the letterbox
then adds the pad offset. Boxes are ``(x1, y1, x2, y2)`` float pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import kornia
import numpy as np
import torch
import torch.nn.functional as F

from ledgepose.checks import describe
from ledgepose.io import percentiles, to_scalar

__all__ = [
    "PreprocessConfig", "normalize_batch", "letterbox", "letterbox_params", "boxes_to_network",
    "boxes_from_network", "frames_to_tensor", "preprocess_frames",
]


@dataclass(frozen=True)
class PreprocessConfig:
    """Args:
    input_hw: network input ``(height, width)`` in pixels, multiples of 32.
    lo_pct, hi_pct: percentiles mapped to 0 and 1.
    pad_value: letterbox fill in the normalised [0, 1] range.
    """

    input_hw: tuple[int, int] = (288, 384)
    lo_pct: float = 1.0
    hi_pct: float = 99.0
    pad_value: float = 0.5


def _percentiles(img: np.ndarray, lo_pct: float, hi_pct: float) -> tuple[float, float]:
    """Percentiles of the finite pixels of one image, on a regular subsample of at most
    ~65k pixels (:func:`ledgepose.io.percentiles`, linear); full-frame sorting
    (``torch.quantile``) measured ~25x slower on this CPU and changes the values by well
    under one count."""
    step = max(1, int(np.ceil(np.sqrt(img.size / 65536.0))))
    sub = img[::step, ::step]
    vals = sub[np.isfinite(sub)]
    if vals.size == 0:
        vals = img[np.isfinite(img)]
    if vals.size == 0:
        return 0.0, 0.0
    lo, hi = percentiles(vals, (lo_pct, hi_pct))
    if hi - lo < 1e-6:
        lo, hi = float(vals.min()), float(vals.max())
    return float(lo), float(hi)


def normalize_batch(x: torch.Tensor, lo_pct: float = 1.0, hi_pct: float = 99.0) -> torch.Tensor:
    """Per-image percentile normalisation to [0, 1]; non-finite pixels become 0.

    A flat image maps to zeros. Shape: ``(B, 1, H, W)`` -> ``(B, 1, H, W)`` float32.
    """
    if x.ndim != 4:
        raise ValueError(f"x must have shape (B, 1, H, W), got {describe(x)}")
    x = x.float()
    arr = x.detach().cpu().numpy()
    bounds = [_percentiles(arr[b].reshape(arr.shape[-2:]) if arr.shape[1] == 1 else arr[b],
                           lo_pct, hi_pct) for b in range(arr.shape[0])]
    lo = torch.tensor([b[0] for b in bounds], dtype=x.dtype, device=x.device)
    hi = torch.tensor([b[1] for b in bounds], dtype=x.dtype, device=x.device)
    flat_img = ((hi - lo) < 1e-6).reshape(-1, 1, 1, 1)
    span = (hi - lo).clamp(min=1e-6).reshape(-1, 1, 1, 1)
    out = ((x - lo.reshape(-1, 1, 1, 1)) / span).clamp(0.0, 1.0)
    if not flat_img.any() and np.isfinite(arr).all():  # the usual frame: nothing to zero
        return out  # (NumPy's test costs ~1/20 of torch.isfinite's on a 382x288 frame)
    keep = torch.isfinite(x) & ~flat_img
    return torch.where(keep, out, torch.zeros_like(out))


def letterbox_params(src_hw: tuple[int, int], out_hw: tuple[int, int],
                     ) -> tuple[float, float, float]:
    """``(scale, pad_x, pad_y)``: the image is scaled by ``scale`` (aspect kept) and placed at
    ``(pad_x, pad_y)`` inside the ``out_hw`` canvas, centred (pads rounded down)."""
    (h, w), (oh, ow) = src_hw, out_hw
    s = min(oh / h, ow / w)
    nh, nw = int(round(h * s)), int(round(w * s))
    return s, float((ow - nw) // 2), float((oh - nh) // 2)


def letterbox(x: torch.Tensor, out_hw: tuple[int, int], pad_value: float = 0.5,
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """Resize (aspect kept, antialiased when shrinking) and pad to ``out_hw``.

    Returns:
        ``(out (B, C, oh, ow), params (B, 3))`` with rows ``(scale, pad_x, pad_y)``, the same
        for the whole batch (all images share the input size).
    """
    if x.ndim != 4:
        raise ValueError(f"x must have shape (B, C, H, W), got {describe(x)}")
    h, w = x.shape[-2:]
    s, px, py = letterbox_params((h, w), out_hw)
    nh, nw = int(round(h * s)), int(round(w * s))
    if (nh, nw) != (h, w) and s < 1.0:
        # torch's native antialiased bilinear: kornia's Gaussian-prefilter antialias measured
        # ~6x slower (17 ms vs 2.8 ms for 382x288 -> 255x192 on one core).
        x = F.interpolate(x, size=(nh, nw), mode="bilinear", align_corners=False,
                          antialias=True)
    elif (nh, nw) != (h, w):
        x = kornia.geometry.transform.resize(x, (nh, nw), interpolation="bilinear",
                                             align_corners=False)
    oh, ow = out_hw
    pads = (int(px), ow - nw - int(px), int(py), oh - nh - int(py))
    out = F.pad(x, pads, value=pad_value)
    params = torch.tensor([[s, px, py]], dtype=torch.float32).expand(x.shape[0], 3).clone()
    return out, params


def _as_params(params: Any) -> torch.Tensor:
    p = torch.as_tensor(params, dtype=torch.float32)
    return p.reshape(-1, 3) if p.ndim == 1 else p


def boxes_to_network(boxes: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
    """Frame-pixel boxes -> network-input pixels. Shape: ``(B, N, 4)``, params ``(B, 3)``."""
    p = _as_params(params).to(boxes)
    s, pad = p[:, None, :1], p[:, None, 1:].repeat(1, 1, 2)
    return (boxes + 0.5) * s - 0.5 + pad


def boxes_from_network(boxes: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
    """Network-input boxes -> frame pixels (inverse of :func:`boxes_to_network`).

    Shape: ``(B, N, 4)``, params ``(B, 3)``.
    """
    p = _as_params(params).to(boxes)
    s, pad = p[:, None, :1], p[:, None, 1:].repeat(1, 1, 2)
    return (boxes - pad + 0.5) / s - 0.5


def frames_to_tensor(frame: Any, name: str = "frame") -> torch.Tensor:
    """One accepted frame (uint16 counts, uint8, float, palette RGB) -> ``(1, 1, H, W)`` float32
    of its scalar values (not normalised). Errors name ``name`` and the shape/dtype."""
    scalar = to_scalar(frame, name)
    return torch.from_numpy(np.ascontiguousarray(scalar, dtype=np.float32))[None, None]


def preprocess_frames(frames: Sequence[Any], config: PreprocessConfig = PreprocessConfig(),
                      ) -> tuple[torch.Tensor, torch.Tensor]:
    """Frames of any accepted kind and size -> one network batch.

    Args:
        frames: sequence of frames (numpy/tensor, ``(H, W)`` or ``(H, W, 3)`` palette RGB).

    Returns:
        ``(x (B, 1, oh, ow) float32 in [0, 1], params (B, 3))`` for :func:`boxes_from_network`.

    Raises:
        ValueError / TypeError: an empty sequence or a bad frame (names its index).
    """
    if len(frames) == 0:
        raise ValueError("frames is empty; expected at least one frame")
    outs, params = [], []
    for i, frame in enumerate(frames):
        t = normalize_batch(frames_to_tensor(frame, f"frames[{i}]"), config.lo_pct, config.hi_pct)
        o, p = letterbox(t, config.input_hw, config.pad_value)
        outs.append(o)
        params.append(p)
    return torch.cat(outs), torch.cat(params)
