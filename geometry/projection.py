"""Back-projection of the two ledge edges onto the ledge-top plane (torch, differentiable),
with first-order uncertainties from the autograd Jacobian.

Conventions: pixels u right, v down; camera frame X right, Y down, Z along the optical
axis, metres. ``altitude_m`` is the distance from the camera centre to the ledge-top plane
along the optical axis (a downward laser or sonar reading), so the optical axis meets the
plane at ``O = (0, 0, altitude_m)``. Without ``attitude_deg`` the camera looks straight
down (plane normal = +Z). ``attitude_deg = (roll, pitch)`` is the aircraft attitude (ZYX
Euler angles of an FRD body, yaw irrelevant) for a camera mounted looking down with the
image top toward the nose (camera X = body right, camera Y = body backward, camera Z =
body down); the plane normal in the camera frame is then
``n = (sin(roll) cos(pitch), sin(pitch), cos(roll) cos(pitch))``.

The paper says only that orientation and position "could be calculated from camera
matrix"; this is the ray-plane reading of that sentence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from ledgepose.checks import check_positive, describe

__all__ = ["BackProjection", "back_project", "back_project_many", "plane_normal",
           "undistort_pixels"]


@dataclass(frozen=True)
class BackProjection:
    """Result of :func:`back_project` (0-d tensors unless noted; differentiable in the lines).

    Attributes:
        orientation_deg: long-axis angle in undistorted pixels, ``atan2(dv, du) mod 180``.
        width_px: perpendicular separation in undistorted pixels, at the overlap middle.
        yaw_deg: the axis on the plane, ``atan2(dY, dX) mod 180``.
        width_m: perpendicular distance between the edges on the plane.
        center_m: ``(3,)`` point of the centre line nearest to where the optical axis meets
            the plane.
        edges_undistorted: ``(2, 4)`` the edges in undistorted pixels.
        edges_m: ``(2, 2, 3)`` the edge endpoints on the plane.
        sigma_orientation_deg, sigma_width_m: 1-sigma from ``J Sigma J^T`` (``None`` when no
            pixel noise was given).
        reference_sigmas: ``(sigma_orientation_deg, sigma_width_m)`` under a second noise
            model, the endpoint noise ``reference_sigma_px`` alone (:func:`back_project_many`);
            ``None`` when none was asked for.
    """

    orientation_deg: torch.Tensor
    width_px: torch.Tensor
    yaw_deg: torch.Tensor
    width_m: torch.Tensor
    center_m: torch.Tensor
    edges_undistorted: torch.Tensor
    edges_m: torch.Tensor
    sigma_orientation_deg: float | None = None
    sigma_width_m: float | None = None
    reference_sigmas: tuple[float, float] | None = None


def plane_normal(attitude_deg: Any, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """Unit normal of the level plane in the camera frame for ``(roll, pitch)`` degrees."""
    if attitude_deg is None:
        return torch.tensor([0.0, 0.0, 1.0], dtype=dtype)
    try:
        roll, pitch = (float(a) for a in attitude_deg)
    except (TypeError, ValueError):
        raise TypeError(f"attitude_deg must be (roll, pitch) in degrees, got "
                        f"{describe(attitude_deg)}") from None
    if not (math.isfinite(roll) and math.isfinite(pitch)) or max(abs(roll), abs(pitch)) >= 80:
        raise ValueError(f"attitude_deg must be finite with |roll|, |pitch| < 80, got "
                         f"({roll}, {pitch})")
    r, p = math.radians(roll), math.radians(pitch)
    return torch.tensor([math.sin(r) * math.cos(p), math.sin(p), math.cos(r) * math.cos(p)],
                        dtype=dtype)


def _lines_tensor(lines: Any, batched: bool = False) -> torch.Tensor:
    t = lines if isinstance(lines, torch.Tensor) else torch.as_tensor(
        np.asarray(lines, dtype=np.float64))
    if batched and (t.ndim != 3 or t.shape[1:] != (2, 4) or t.shape[0] == 0):
        raise ValueError(f"lines must have shape (K, 2, 4) with K >= 1 (K poses' two edges), "
                         f"got {describe(lines)}")
    if not batched and t.shape != (2, 4):
        raise ValueError(f"lines must have shape (2, 4) (the two edges), got {describe(lines)}")
    if not t.is_floating_point():
        t = t.double()
    if not torch.isfinite(t).all():
        raise ValueError("lines must be finite, got NaN/inf")
    return t


def _geometry(und: torch.Tensor, camera: Any, altitude_m: float, normal: torch.Tensor
              ) -> dict[str, torch.Tensor]:
    """Everything from undistorted pixel endpoints ``und`` ``(..., 2, 4)`` (any leading
    batch shape: each pose on its own; the outputs have that leading shape)."""
    p = und.reshape(*und.shape[:-2], 2, 2, 2)                       # (..., edge, end, uv)
    d2 = p[..., 1, :] - p[..., 0, :]                                            # (..., 2, 2)
    sgn = torch.where((d2[..., 0, :] * d2[..., 1, :]).sum(-1) < 0, -1.0, 1.0).to(und.dtype)
    t2 = (d2[..., 0, :] / d2[..., 0, :].norm(dim=-1, keepdim=True)
          + sgn[..., None] * d2[..., 1, :] / d2[..., 1, :].norm(dim=-1, keepdim=True))
    orient = torch.rad2deg(torch.atan2(t2[..., 1], t2[..., 0])) % 180.0
    t2 = t2 / t2.norm(dim=-1, keepdim=True)
    n2 = torch.stack([-t2[..., 1], t2[..., 0]], -1)
    mid = p.mean(dim=-2)                                                        # (..., 2, 2)
    width_px = _sep(p, t2, n2, mid.mean(-2))
    rays = torch.cat([(p[..., 0:1] - camera.cx) / camera.fx, (p[..., 1:2] - camera.cy) / camera.fy,
                      torch.ones_like(p[..., :1])], dim=-1)                     # (..., 2, 2, 3)
    depth = altitude_m * normal[2] / (rays * normal).sum(-1, keepdim=True)
    pts = rays * depth                                                          # (..., 2, 2, 3)
    d3 = pts[..., 1, :] - pts[..., 0, :]
    t3 = (d3[..., 0, :] / d3[..., 0, :].norm(dim=-1, keepdim=True)
          + sgn[..., None] * d3[..., 1, :] / d3[..., 1, :].norm(dim=-1, keepdim=True))
    t3 = t3 / t3.norm(dim=-1, keepdim=True)
    m3 = torch.linalg.cross(normal.expand_as(t3), t3, dim=-1)
    c0 = pts.mean(dim=(-3, -2))
    q = _at_station(pts, t3, c0)                                                # (..., 2, 3)
    width_m = ((q[..., 1, :] - q[..., 0, :]) * m3).sum(-1).abs()
    qc = q.mean(-2)
    o = torch.tensor([0.0, 0.0, altitude_m], dtype=und.dtype)
    center = qc + t3 * ((o - qc) * t3).sum(-1, keepdim=True)
    yaw = torch.rad2deg(torch.atan2(t3[..., 1], t3[..., 0])) % 180.0
    return {"orientation_deg": orient, "width_px": width_px, "yaw_deg": yaw, "width_m": width_m,
            "center_m": center, "edges_m": pts}


def _at_station(pts: torch.Tensor, t: torch.Tensor, c0: torch.Tensor) -> torch.Tensor:
    """Where each edge line (``pts (..., 2 edges, 2 ends, D)``) crosses the plane through
    ``c0 (..., D)`` perpendicular to ``t (..., D)``: ``(..., 2, D)``."""
    d = pts[..., 1, :] - pts[..., 0, :]
    s = ((c0[..., None, :] - pts[..., 0, :]) * t[..., None, :]).sum(-1) \
        / (d * t[..., None, :]).sum(-1)
    return pts[..., 0, :] + s[..., None] * d


def _sep(p: torch.Tensor, t: torch.Tensor, n: torch.Tensor, c0: torch.Tensor) -> torch.Tensor:
    q = _at_station(p, t, c0)
    return ((q[..., 1, :] - q[..., 0, :]) * n).sum(-1).abs()


class _Undistort(torch.autograd.Function):
    """Distorted -> ideal pixels with OpenCV's iterative solver; the backward pass uses the
    analytic Jacobian of the distortion model (implicit function theorem), so it is exact
    to first order and far cheaper than unrolling an iterative solver in torch."""

    @staticmethod
    def forward(ctx: Any, uv: torch.Tensor, camera: Any) -> torch.Tensor:  # type: ignore[override]
        import cv2

        pts = uv.detach().cpu().double().numpy().reshape(-1, 1, 2)
        dist = np.asarray(camera.dist, np.float64)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 60, 1e-13)
        und = cv2.undistortPoints(pts, camera.K, dist, None, None, camera.K, crit).reshape(-1, 2)
        ctx.jac = _distortion_jacobian(und, camera)                                 # (N, 2, 2)
        return torch.as_tensor(und, dtype=uv.dtype)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, None]:  # type: ignore[override]
        jinv_t = np.linalg.inv(ctx.jac).transpose(0, 2, 1)
        g = np.einsum("nij,nj->ni", jinv_t, grad.detach().double().numpy())
        return torch.as_tensor(g, dtype=grad.dtype), None


def _distortion_jacobian(und: np.ndarray, camera: Any) -> np.ndarray:
    """d(distorted px) / d(ideal px) of the OpenCV model (k1, k2, p1, p2, k3, k4, k5, k6)."""
    d = np.zeros(8)
    d[: len(camera.dist)] = camera.dist
    k1, k2, p1, p2, k3, k4, k5, k6 = d
    x = (und[:, 0] - camera.cx) / camera.fx
    y = (und[:, 1] - camera.cy) / camera.fy
    r2 = x * x + y * y
    num = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    den = 1 + k4 * r2 + k5 * r2 ** 2 + k6 * r2 ** 3
    rad = num / den
    g = ((k1 + 2 * k2 * r2 + 3 * k3 * r2 ** 2) * den
         - num * (k4 + 2 * k5 * r2 + 3 * k6 * r2 ** 2)) / den ** 2
    j = np.empty((len(x), 2, 2))
    j[:, 0, 0] = rad + 2 * g * x * x + 2 * p1 * y + 6 * p2 * x
    j[:, 0, 1] = 2 * g * x * y + 2 * p1 * x + 2 * p2 * y
    j[:, 1, 0] = 2 * g * x * y + 2 * p1 * x + 2 * p2 * y
    j[:, 1, 1] = rad + 2 * g * y * y + 6 * p1 * y + 2 * p2 * x
    j[:, 0, 1] *= camera.fx / camera.fy
    j[:, 1, 0] *= camera.fy / camera.fx
    return j


def undistort_pixels(uv: torch.Tensor, camera: Any) -> torch.Tensor:
    """Distorted pixels ``(N, 2)`` -> ideal pixels, differentiable (see :class:`_Undistort`).

    A camera without distortion returns ``uv`` itself (no copy, graph kept).
    """
    if not camera.has_distortion or uv.shape[0] == 0:
        return uv
    return _Undistort.apply(uv, camera)


def back_project(lines: Any, camera: Any, altitude_m: float | None = None,
                 attitude_deg: Any = None, *, undistorted: bool = False,
                 sigma_px: Any = None, offset_sigma_px: Any = None) -> BackProjection:
    """Ledge pose from its two edge lines.

    Args:
        lines: ``(2, 4)`` the two edges ``(u1, v1, u2, v2)`` (numpy or torch; gradients flow
            to a tensor input), raw (distorted) pixels unless ``undistorted``.
        camera: :class:`ledgepose.Camera` (intrinsics + distortion).
        altitude_m: camera-to-plane distance along the optical axis (see module doc).
        attitude_deg: optional ``(roll, pitch)`` degrees; default: looking straight down.
        undistorted: the lines are already in undistorted pixels.
        sigma_px: 1-sigma perpendicular noise of each edge endpoint, pixels: a scalar or one
            value per edge ``(2,)``; the endpoints are taken as independent. Enables
            ``sigma_orientation_deg`` and ``sigma_width_m`` (``J Sigma J^T`` with the
            autograd Jacobian of the outputs w.r.t. the 8 endpoint coordinates).
        offset_sigma_px: 1-sigma of each edge's position along its normal, shared by its two
            endpoints (a bias of the edge as a whole: blur, a wall, roughness), pixels: a
            scalar or ``(2,)``; added to ``sigma_px``'s independent noise (either enables the
            sigmas). It moves the width, not the orientation (a translated edge keeps its
            direction; in raw pixels of a distorted camera it turns the edge a little in
            undistorted ones, where the orientation is measured).

    Returns:
        :class:`BackProjection`.

    Example:
        >>> from ledgepose.camera import Camera
        >>> cam = Camera(fx=300.0, fy=300.0, cx=100.0, cy=100.0, width=201, height=201)
        >>> bp = back_project([[0, 90, 200, 90], [0, 110, 200, 110]], cam, altitude_m=3.0)
        >>> round(float(bp.width_m), 6), round(float(bp.orientation_deg), 6)
        (0.2, 0.0)
        >>> # 0.5 px of noise in each edge's position: sqrt(2) * 0.5 px * 3 m / 300 px
        >>> bp = back_project([[0, 90, 200, 90], [0, 110, 200, 110]], cam, altitude_m=3.0,
        ...                   offset_sigma_px=0.5)
        >>> round(bp.sigma_width_m, 5), round(bp.sigma_orientation_deg, 5)
        (0.00707, 0.0)
    """
    h = check_positive(altitude_m, "altitude_m")
    t = _lines_tensor(lines)
    return _back_project(t[None], camera, h, attitude_deg, undistorted,
                         _noises(sigma_px, offset_sigma_px, None))[0]


def back_project_many(lines: Any, camera: Any, altitude_m: float | None = None,
                      attitude_deg: Any = None, *, undistorted: bool = False,
                      sigma_px: Any = None, offset_sigma_px: Any = None,
                      reference_sigma_px: Any = None) -> list[BackProjection]:
    """:func:`back_project` of ``K`` poses at once (one forward pass and, with ``sigma_px``,
    two backward passes for all of them instead of ``K`` and ``2 K``; the pair search's
    alternatives of one crop are measured so: 0.85 against 2.46 ms for three poses with
    sigmas on one core, ``docs/experiments/s27/projection_cost.py``).

    Args:
        lines: ``(K, 2, 4)`` the two edges of each pose (numpy or torch), ``K >= 1``.
        camera, altitude_m, attitude_deg, undistorted: as :func:`back_project`, shared.
        sigma_px: 1-sigma perpendicular endpoint noise, pixels: ``(K, 2)`` (per pose and
            edge) or anything that broadcasts to it (a scalar, ``(2,)`` per edge).
        offset_sigma_px: 1-sigma of each edge's position, shared by its endpoints, as
            :func:`back_project`; broadcasts to ``(K, 2)``.
        reference_sigma_px: a second endpoint noise, propagated alone (no offset noise) from
            the same Jacobians into each result's ``reference_sigmas``; broadcasts to
            ``(K, 2)``. Needs ``sigma_px`` or ``offset_sigma_px``.

    Returns:
        ``K`` :class:`BackProjection`, each what :func:`back_project` gives for that pose
        (its tensors are views of batched ones; gradients flow to a tensor input).
    """
    h = check_positive(altitude_m, "altitude_m")
    return _back_project(_lines_tensor(lines, batched=True), camera, h, attitude_deg,
                         undistorted, _noises(sigma_px, offset_sigma_px, reference_sigma_px))


_Noise = tuple[np.ndarray, np.ndarray]  # (endpoint sigma, offset sigma), pixels


def _noises(sigma_px: Any, offset_sigma_px: Any, reference_sigma_px: Any) -> list[_Noise]:
    """The noise models to propagate: none, the given one, or it and the reference."""
    if sigma_px is None and offset_sigma_px is None:
        if reference_sigma_px is not None:
            raise ValueError("reference_sigma_px needs sigma_px or offset_sigma_px")
        return []

    def arr(v: Any, name: str) -> np.ndarray:
        try:
            a = np.asarray(0.0 if v is None else v, np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a number or an array of them, got "
                            f"{describe(v)}") from None
        if not (np.isfinite(a).all() and (a >= 0).all()):
            raise ValueError(f"{name} must be finite and >= 0 (pixels), got {describe(v)}")
        return a

    out = [(arr(sigma_px, "sigma_px"), arr(offset_sigma_px, "offset_sigma_px"))]
    if reference_sigma_px is not None:
        out.append((arr(reference_sigma_px, "reference_sigma_px"), np.zeros(())))
    return out


def _back_project(t: torch.Tensor, camera: Any, h: float, attitude_deg: Any,
                  undistorted: bool, noises: list[_Noise]) -> list[BackProjection]:
    """The poses of checked ``(K, 2, 4)`` lines at checked altitude ``h``; sigmas under
    ``noises[0]`` and, when given, reference sigmas under ``noises[1]``."""
    normal = plane_normal(attitude_deg, t.dtype)
    want_sigma = bool(noises)
    x = t if (t.requires_grad or not want_sigma) else t.detach().clone().requires_grad_(True)
    grad_mode = torch.enable_grad() if (want_sigma or t.requires_grad) else torch.no_grad()
    k = t.shape[0]
    with grad_mode:
        und = x if undistorted else undistort_pixels(x.reshape(-1, 2), camera).reshape(k, 2, 4)
        out = _geometry(und, camera, h, normal)
        sig = [([None] * k, [None] * k)]
        if want_sigma:
            sig = _sigmas(x, out, noises)
    ref = [None] * k if len(sig) < 2 else list(zip(*sig[1], strict=True))
    return [BackProjection(out["orientation_deg"][i], out["width_px"][i], out["yaw_deg"][i],
                           out["width_m"][i], out["center_m"][i], und[i], out["edges_m"][i],
                           sig[0][0][i], sig[0][1][i], ref[i]) for i in range(k)]


def _per_edge(v: np.ndarray, k: int, name: str) -> torch.Tensor:
    try:
        return torch.as_tensor(np.broadcast_to(v, (k, 2)).copy())
    except ValueError:
        raise ValueError(f"{name} must broadcast to ({k}, 2) (per pose and edge), got shape "
                         f"{v.shape}") from None


def _sigmas(x: torch.Tensor, out: dict[str, torch.Tensor], noises: list[_Noise]
            ) -> list[tuple[list[float], list[float]]]:
    """First-order propagation of pixel noise to each pose's orientation and width
    (``x (K, 2, 4)``; the poses are independent, so the gradient of the sum over poses
    holds each pose's own Jacobian), for each noise model: ``(orientation, width)`` lists."""
    k = x.shape[0]
    models = [(_per_edge(s, k, "sigma_px"), _per_edge(o, k, "offset_sigma_px"))
              for s, o in noises]
    jo, = torch.autograd.grad(out["orientation_deg"].sum(), x, retain_graph=True)
    jw, = torch.autograd.grad(out["width_m"].sum(), x, retain_graph=True)
    p = x.detach().double().reshape(k, 2, 2, 2)
    d = p[:, :, 1] - p[:, :, 0]
    nrm = torch.stack([-d[..., 1], d[..., 0]], -1) / d.norm(dim=-1, keepdim=True)  # (K, 2, 2)
    # each Jacobian along the edges' normals: (K, edge, end)
    proj = [(j.double().reshape(k, 2, 2, 2) * nrm[:, :, None]).sum(-1) for j in (jo, jw)]

    # independent endpoint noise: sum_e,end sigma_e^2 (J . n)^2; an edge's offset moves both
    # its endpoints: sum_e offset_e^2 (sum_end J . n)^2
    def std(q: torch.Tensor, sig: torch.Tensor, off: torch.Tensor) -> list[float]:
        var = ((q ** 2) * (sig[:, :, None] ** 2)).sum((1, 2)) + ((q.sum(2) * off) ** 2).sum(1)
        return var.sqrt().tolist()

    return [(std(proj[0], s, o), std(proj[1], s, o)) for s, o in models]
