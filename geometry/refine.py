"""Sub-pixel edge lines fitted to the image gradient (torch + kornia, differentiable).

LSD places a segment on the border of its line-support region, which sits up to about a
pixel off the gradient maximum of a blurred edge and differs between the two edges of a
strip (their gradients point opposite ways), so widths from LSD alone are biased. Here each
line is re-measured: the gradient (``kornia.filters.spatial_gradient``, Sobel) is sampled
along ``n_along`` stations of the line, on a short profile across it; on each profile the
edge sits at the centroid of the squared gradient component along the line normal, keeping
only the line's own polarity and values above ``floor_frac`` of the profile maximum (so the
opposite edge of a narrow strip does not pull it). A weighted total-least-squares line
through the stations, re-centred and repeated ``iterations`` times, with stations whose
residual exceeds ``outlier_k`` robust sigmas dropped (occluders, ledge ends), is the
refined edge.

Everything after the (piecewise constant) polarity, window and outlier choices is smooth in the
image values and the input endpoints, so the result is differentiable in both and passes
``torch.autograd.gradcheck`` in float64.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from kornia.filters import gaussian_blur2d, spatial_gradient

from ledgepose.checks import as_numpy_frame, describe

__all__ = ["RefineConfig", "refine_edges", "fit_lines", "correct_wall_edge"]


@dataclass(frozen=True)
class RefineConfig:
    """Settings of :func:`refine_edges`.

    Attributes:
        n_along: stations along each line.
        trim_frac: stations keep this fraction of the length away from each end.
        half_window_px: half-length of the profile across the line, per iteration.
        step_px: spacing of the profile samples.
        floor_frac: profile values below this fraction of the profile maximum are ignored.
        presmooth_sigma_px: Gaussian pre-smoothing before the gradient (0: none).
        outlier_k: stations farther than this many robust sigmas from the fit are dropped.
        min_sigma_px: floor of the per-station residual used for the uncertainty.
    """

    n_along: int = 24
    trim_frac: float = 0.04
    half_window_px: tuple[float, ...] = (2.5, 1.5)
    step_px: float = 0.25
    floor_frac: float = 0.25
    presmooth_sigma_px: float = 0.0
    outlier_k: float = 3.0
    min_sigma_px: float = 0.03


def _as_image_tensor(image: Any, dtype: torch.dtype) -> torch.Tensor:
    if isinstance(image, torch.Tensor):
        t = image
        if t.ndim == 2:
            t = t[None, None]
        elif t.ndim == 3 and t.shape[0] == 1:
            t = t[None]
        if t.ndim != 4 or t.shape[:2] != (1, 1):
            raise ValueError(f"image must have shape (H, W) or (1, 1, H, W), got {describe(image)}")
        if not t.is_floating_point():
            t = t.to(dtype)
        return t
    arr = as_numpy_frame(image, "image")
    if arr.ndim != 2:
        raise ValueError(f"image must be a single-channel (H, W) array, got shape {arr.shape}")
    return torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float64)).to(dtype)[None, None]


def _as_lines_tensor(lines: Any, dtype: torch.dtype) -> torch.Tensor:
    t = lines if isinstance(lines, torch.Tensor) else torch.as_tensor(
        np.asarray(lines, dtype=np.float64))
    if t.ndim == 1 and t.shape[0] == 4:
        t = t[None]
    if t.ndim != 2 or t.shape[1] != 4:
        raise ValueError(f"lines must have shape (M, 4), got {describe(lines)}")
    if not torch.isfinite(t).all():
        raise ValueError(f"lines must be finite, got {describe(lines)} with NaN/inf")
    return t.to(dtype) if not t.is_floating_point() or t.dtype != dtype else t


def _sample(field: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
    """Bilinear samples of ``field`` (1, C, H, W) at pixel coords ``xy`` (..., 2) -> (C, ...)."""
    h, w = field.shape[-2:]
    g = torch.stack([2.0 * xy[..., 0] / max(w - 1, 1) - 1.0,
                     2.0 * xy[..., 1] / max(h - 1, 1) - 1.0], dim=-1)
    out = F.grid_sample(field, g.reshape(1, 1, -1, 2), mode="bilinear",
                        padding_mode="zeros", align_corners=True)
    return out.reshape(field.shape[1], *xy.shape[:-1])


def fit_lines(points: torch.Tensor, weights: torch.Tensor, ends: torch.Tensor
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """Weighted total-least-squares lines through points.

    Args:
        points: ``(M, K, 2)`` stations.
        weights: ``(M, K)`` non-negative weights (0 drops a station).
        ends: ``(M, 2, 2)`` reference endpoints, projected onto the fitted lines.

    Returns:
        ``(lines (M, 4), endpoint_sigma_px (M,))``: the fitted segments, and the 1-sigma
        perpendicular uncertainty of a fitted endpoint, ``2 sigma_r / sqrt(K_eff)`` (the
        end of a least-squares line through ``K_eff`` evenly spread points with residual
        ``sigma_r``; the endpoints' errors are anti-correlated, which this ignores).
    """
    wsum = weights.sum(1).clamp_min(1e-12)
    m = (weights[..., None] * points).sum(1) / wsum[:, None]
    d = points - m[:, None]
    cxx = (weights * d[..., 0] ** 2).sum(1) / wsum
    cyy = (weights * d[..., 1] ** 2).sum(1) / wsum
    cxy = (weights * d[..., 0] * d[..., 1]).sum(1) / wsum
    th = 0.5 * torch.atan2(2.0 * cxy, cxx - cyy)
    t = torch.stack([torch.cos(th), torch.sin(th)], -1)
    nrm = torch.stack([-t[:, 1], t[:, 0]], -1)
    r = (d * nrm[:, None]).sum(-1)
    k_eff = wsum ** 2 / (weights ** 2).sum(1).clamp_min(1e-12)
    var_r = (weights * r ** 2).sum(1) / wsum * k_eff / (k_eff - 2.0).clamp_min(1.0)
    sigma_end = 2.0 * var_r.clamp_min(1e-12).sqrt() / k_eff.clamp_min(1.0).sqrt()
    s = ((ends - m[:, None]) * t[:, None]).sum(-1)                                  # (M, 2)
    p = m[:, None] + s[..., None] * t[:, None]
    return p.reshape(-1, 4), sigma_end


def _stations(lines: torch.Tensor, cfg: RefineConfig) -> tuple[torch.Tensor, torch.Tensor]:
    p1, p2 = lines[:, :2], lines[:, 2:]
    d = p2 - p1
    t = d / d.norm(dim=1, keepdim=True).clamp_min(1e-12)
    nrm = torch.stack([-t[:, 1], t[:, 0]], -1)
    f = torch.linspace(cfg.trim_frac, 1.0 - cfg.trim_frac, cfg.n_along, dtype=lines.dtype)
    return p1[:, None] + f[None, :, None] * d[:, None], nrm


def _edge_offsets(grad: torch.Tensor, base: torch.Tensor, nrm: torch.Tensor, half: float,
                  cfg: RefineConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Signed offsets of the gradient centroid along ``nrm`` at each station, and strengths."""
    n_s = int(round(2 * half / cfg.step_px)) + 1
    o = torch.linspace(-half, half, n_s, dtype=base.dtype)
    q = base[:, :, None] + o[None, None, :, None] * nrm[:, None, None]               # M,K,S,2
    g = _sample(grad, q)                                                              # 2,M,K,S
    gn = g[0] * nrm[:, None, None, 0] + g[1] * nrm[:, None, None, 1]
    pol = torch.sign(gn.detach().sum(dim=(1, 2)))
    pol = torch.where(pol == 0, torch.ones_like(pol), pol)
    v = gn * pol[:, None, None]
    floor = cfg.floor_frac * v.amax(-1, keepdim=True)
    w = torch.relu(v - floor) ** 2
    strength = w.sum(-1)
    off = (w * o).sum(-1) / strength.clamp_min(1e-12)
    return off, strength


def refine_edges(image: Any, lines: Any, config: RefineConfig | None = None, *,
                 return_details: bool = False) -> Any:
    """Move each line onto the sub-pixel gradient maximum of its edge.

    Args:
        image: ``(H, W)`` image (numpy or torch; any scale, the gradient is scale-free for
            the fit) in the same pixel frame as ``lines``.
        lines: ``(M, 4)`` lines ``(x1, y1, x2, y2)`` near edges (numpy or torch).
        config: :class:`RefineConfig`.
        return_details: also return the stations and weights (for an undistorted refit
            with :func:`fit_lines`) and the endpoint uncertainty.

    Returns:
        ``(M, 4)`` torch tensor (dtype of a tensor input, else float64), endpoints moved
        along the normal; with ``return_details`` a tuple ``(lines, details)`` where
        ``details`` holds ``points (M, K, 2)``, ``weights (M, K)``, ``ends (M, 2, 2)`` and
        ``endpoint_sigma_px (M,)``.

    Shape:
        image ``(H, W)``, lines ``(M, 4)`` -> ``(M, 4)``.
    """
    cfg = config or RefineConfig()
    dtype = image.dtype if isinstance(image, torch.Tensor) and image.is_floating_point() \
        else (lines.dtype if isinstance(lines, torch.Tensor) and lines.is_floating_point()
              else torch.float64)
    img = _as_image_tensor(image, dtype)
    cur = _as_lines_tensor(lines, dtype)
    # the gradient is only needed in a band around the lines (crops can be large)
    pad = max(cfg.half_window_px) + 3.0 + 3.0 * cfg.presmooth_sigma_px
    xy = cur.detach().reshape(-1, 2)
    h, w = img.shape[-2:]
    x0 = int(max(0, np.floor(float(xy[:, 0].min()) - pad)))
    y0 = int(max(0, np.floor(float(xy[:, 1].min()) - pad)))
    x1 = int(min(w, np.ceil(float(xy[:, 0].max()) + pad) + 1))
    y1 = int(min(h, np.ceil(float(xy[:, 1].max()) + pad) + 1))
    if x1 - x0 < 3 or y1 - y0 < 3:
        x0, y0, x1, y1 = 0, 0, w, h
    shift = torch.tensor([x0, y0, x0, y0], dtype=dtype)
    lines_out, det = _refine(img[..., y0:y1, x0:x1], cur - shift, cfg)
    det["points"] = det["points"] + shift[:2]
    det["ends"] = det["ends"] + shift[:2]
    lines_out = lines_out + shift
    return (lines_out, det) if return_details else lines_out


def _refine(img: torch.Tensor, cur: torch.Tensor, cfg: RefineConfig
            ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The iterations of :func:`refine_edges` on a (1, 1, H, W) tensor."""
    if cfg.presmooth_sigma_px > 0:
        k = 2 * int(np.ceil(3 * cfg.presmooth_sigma_px)) + 1
        img = gaussian_blur2d(img, k, (cfg.presmooth_sigma_px, cfg.presmooth_sigma_px))
    grad = spatial_gradient(img, mode="sobel", normalized=True)[:, 0]               # 1,2,H,W
    ends = cur.reshape(-1, 2, 2)
    pts = wts = sig = None
    for it, half in enumerate(cfg.half_window_px):
        base, nrm = _stations(cur, cfg)
        off, strength = _edge_offsets(grad, base, nrm, half, cfg)
        pts = base + off[..., None] * nrm[:, None]
        keep = (strength.detach() > 0.1 * strength.detach().median(1, keepdim=True).values)
        keep &= off.detach().abs() < half - cfg.step_px
        wts = strength * keep
        if it == len(cfg.half_window_px) - 1 and it > 0:
            wts = wts * _inliers(pts, wts, cfg)
        cur, sig = fit_lines(pts, wts, ends)
        ends = cur.reshape(-1, 2, 2)
    sig = sig.clamp_min(cfg.min_sigma_px)
    return cur, {"points": pts, "weights": wts, "ends": ends, "endpoint_sigma_px": sig}


def _inliers(pts: torch.Tensor, wts: torch.Tensor, cfg: RefineConfig) -> torch.Tensor:
    """0/1 mask (detached) of stations within ``outlier_k`` robust sigmas of a quick fit."""
    with torch.no_grad():
        ends = torch.stack([pts[:, 0], pts[:, -1]], 1)
        line, _ = fit_lines(pts, wts, ends)
        p1, p2 = line[:, :2], line[:, 2:]
        t = (p2 - p1) / (p2 - p1).norm(dim=1, keepdim=True).clamp_min(1e-12)
        nrm = torch.stack([-t[:, 1], t[:, 0]], -1)
        r = ((pts - p1[:, None]) * nrm[:, None]).sum(-1)
        r = torch.where(wts > 0, r, torch.full_like(r, float("nan")))
        med = r.nanmedian(1, keepdim=True).values
        mad = (r - med).abs().nanmedian(1, keepdim=True).values
        lim = cfg.outlier_k * (1.4826 * mad).clamp_min(0.05)
        return ((r - med).abs() <= lim).to(pts.dtype)


def _crossings(f: np.ndarray, r: np.ndarray, levels: tuple[float, ...]) -> list[float]:
    """First positions (from the inside, r ascending) where ``f`` reaches each level."""
    out = []
    for lev in levels:
        idx = np.nonzero(f >= lev)[0]
        if len(idx) == 0 or idx[0] == 0:
            out.append(float("nan"))
            continue
        q = idx[0]
        a, b = f[q - 1], f[q]
        out.append(float(r[q - 1] + (lev - a) / (b - a + 1e-12) * (r[q] - r[q - 1])))
    return out


def _edge_profile(img: np.ndarray, line: np.ndarray, outward: np.ndarray, r: np.ndarray,
                  n_along: int) -> np.ndarray:
    import cv2

    f = (np.arange(n_along) + 0.5) / n_along
    base = line[:2][None] + f[:, None] * (line[2:] - line[:2])[None]
    pts = base[:, None] + r[None, :, None] * outward[None, None]
    v = cv2.remap(np.ascontiguousarray(img, np.float32), pts[..., 0].astype(np.float32),
                  pts[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_REPLICATE)
    return np.median(v, axis=0)


def correct_wall_edge(image: Any, lines: Any, nadir_px: Any, max_shift_px: float = 4.0,
                      min_broadening_px: float = 0.75, dip_frac: float = 0.05,
                      n_along: int = 48) -> np.ndarray:
    """Move the nadir-side edge to the top/wall corner when a wall broadens its step.

    In a nadir view the wall below a ledge edge is visible only on the side facing the
    image centre; a narrow wall at a temperature between the top's and the neighbour's
    turns that edge into two steps closer than the blur, and the gradient maximum lands
    between them. A wall colder (or warmer) than both makes the near-side profile first dip
    the wrong way (by more than ``dip_frac`` of the step): the corner is put where that dip
    reaches half its depth. Otherwise the far edge, which has no wall, gives the blur: when
    the near-side 10-90 % rise is wider than the far side's by more than
    ``min_broadening_px``, the near edge is put where a single step of the far edge's shape
    starting at the near side's 10 % point would have its middle. Not differentiable (a
    decision on top of :func:`refine_edges`); numpy in, numpy out.

    Args:
        image: ``(H, W)`` image, same pixel frame as ``lines``.
        lines: ``(2, 4)`` the two refined edges.
        nadir_px: ``(u, v)`` where the plane normal through the camera meets the image.

    Returns:
        ``(2, 4)`` float64 edges (a copy; unchanged when no correction applies).
    """
    img = np.asarray(image, np.float32)
    e = np.array(lines, np.float64).reshape(2, 4)
    t = e[0, 2:] - e[0, :2]
    t /= max(np.linalg.norm(t), 1e-12)
    nrm = np.array([-t[1], t[0]])
    rho = [float((0.5 * (x[:2] + x[2:])) @ nrm) for x in e]
    rn = float(np.asarray(nadir_px, np.float64) @ nrm)
    if min(rho) <= rn <= max(rho):
        return e
    near = int(np.argmin([abs(x - rn) for x in rho]))
    far = 1 - near
    w = abs(rho[1] - rho[0])
    inner = min(6.0, 0.5 * w)
    r = np.arange(-inner, 8.0 + 1e-9, 0.25)
    res, fnear = [], None
    for k in (far, near):
        out_dir = nrm * np.sign(rho[k] - rho[1 - k])
        p = _edge_profile(img, e[k], out_dir, r, n_along)
        lo = np.median(p[r <= -0.6 * inner]) if inner >= 2 else p[0]
        hi = np.median(p[r >= 5.0])
        if abs(hi - lo) < 1e-3:
            return e
        f = (p - lo) / (hi - lo)
        res.append(_crossings(f, r, (0.1, 0.5, 0.9)))
        fnear = f
    (f10, f50, f90), (n10, n50, n90) = res
    if not np.isfinite([f10, f50, f90, n10, n50, n90]).all():
        return e
    shift = None
    # a wall colder (or hotter) than both the top and the neighbour: the profile first
    # dips the wrong way; the corner is where that dip reaches half its depth
    before = r < n50
    q = int(np.argmin(np.where(before, fnear, np.inf)))
    if fnear[q] < -dip_frac:
        inside = np.nonzero((r < r[q]) & (fnear > 0.5 * fnear[q]))[0]
        if len(inside):
            shift = float(r[inside[-1]])
    elif (n90 - n10) - (f90 - f10) >= min_broadening_px:
        shift = n10 + (f50 - f10)  # a wall between the two temperatures: a broadened step
    if shift is None or not (-max_shift_px <= shift <= 0.0):
        return e
    out_dir = nrm * np.sign(rho[near] - rho[far])
    e[near] += np.tile(out_dir * shift, 2)
    return e
