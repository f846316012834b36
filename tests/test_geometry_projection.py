"""back_project: known geometry, invariances (rotation, altitude), distortion, attitude,
autograd uncertainties, gradcheck in float64, bad inputs; back_project_many against it."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from ledgepose.geometry import back_project, back_project_many, undistort_pixels
from ledgepose.geometry.projection import plane_normal

from ledgepose.camera import Camera

CAM = Camera(fx=300.0, fy=300.0, cx=100.0, cy=80.0, width=201, height=161)
DIST = Camera(fx=300.0, fy=300.0, cx=100.0, cy=80.0, width=201, height=161,
              dist=(-0.2, 0.05, 0.001, -0.001, 0.0))


def _edges_on_plane(yaw_deg: float, width_m: float, h: float, cam: Camera,
                    offset_m: tuple[float, float] = (0.05, -0.03), half_len_m: float = 0.3
                    ) -> np.ndarray:
    """Project the two edges of a strip lying on the plane Z = h to (distorted) pixels."""
    a = math.radians(yaw_deg)
    d = np.array([math.cos(a), math.sin(a), 0.0])
    n = np.array([-math.sin(a), math.cos(a), 0.0])
    c = np.array([offset_m[0], offset_m[1], h])
    out = []
    for s in (-width_m / 2, width_m / 2):
        p = np.stack([c + s * n - half_len_m * d, c + s * n + half_len_m * d])
        out.append(np.asarray(cam.project(p)).reshape(4))
    return np.array(out)


@pytest.mark.parametrize("cam", [CAM, DIST], ids=["pinhole", "distorted"])
@pytest.mark.parametrize("yaw", [0.0, 30.0, 90.0, 145.0])
def test_recovers_width_yaw_and_centre(cam: Camera, yaw: float) -> None:
    lines = _edges_on_plane(yaw, 0.25, 3.0, cam)
    bp = back_project(lines, cam, 3.0)
    assert float(bp.width_m) == pytest.approx(0.25, abs=1e-6)
    dyaw = (float(bp.yaw_deg) - yaw + 90) % 180 - 90
    assert abs(dyaw) < 1e-4
    # the centre line passes through (0.05, -0.03); the nearest point to the axis hit (0, 0, 3)
    a = math.radians(yaw)
    d = np.array([math.cos(a), math.sin(a)])
    p0 = np.array([0.05, -0.03])
    expect = p0 + d * ((np.zeros(2) - p0) @ d)
    np.testing.assert_allclose(bp.center_m.numpy(), [*expect, 3.0], atol=1e-6)
    # nadir, no distortion: pixel angle == plane yaw
    if cam is CAM:
        assert abs((float(bp.orientation_deg) - yaw + 90) % 180 - 90) < 1e-6


def test_rotating_the_scene_rotates_orientation() -> None:
    base = back_project(_edges_on_plane(20.0, 0.2, 3.0, CAM, (0, 0)), CAM, 3.0)
    for t in (15.0, 70.0, 130.0):
        bp = back_project(_edges_on_plane(20.0 + t, 0.2, 3.0, CAM, (0, 0)), CAM, 3.0)
        d = (float(bp.orientation_deg) - float(base.orientation_deg) - t + 90) % 180 - 90
        assert abs(d) < 1e-6
        assert float(bp.width_m) == pytest.approx(float(base.width_m), rel=1e-9)


def test_doubling_altitude_doubles_width_for_same_pixels() -> None:
    lines = _edges_on_plane(40.0, 0.2, 3.0, CAM)
    w3 = float(back_project(lines, CAM, 3.0).width_m)
    w6 = float(back_project(lines, CAM, 6.0).width_m)
    assert w6 == pytest.approx(2 * w3, rel=1e-9)
    assert float(back_project(lines, CAM, 6.0).width_px) == pytest.approx(
        float(back_project(lines, CAM, 3.0).width_px))


def test_flipping_the_image_mirrors_orientation() -> None:
    lines = _edges_on_plane(25.0, 0.2, 3.0, CAM, (0, 0))
    flipped = lines.copy()
    flipped[:, [0, 2]] = 2 * CAM.cx - lines[:, [0, 2]]  # mirror about the principal point
    a = float(back_project(lines, CAM, 3.0).orientation_deg)
    b = float(back_project(flipped, CAM, 3.0).orientation_deg)
    assert abs(((a + b) % 180 + 90) % 180 - 90) < 1e-6
    assert float(back_project(flipped, CAM, 3.0).width_m) == pytest.approx(0.2, abs=1e-9)


def test_attitude_tilted_camera() -> None:
    roll, pitch = 8.0, -5.0
    n = plane_normal((roll, pitch)).numpy()
    # build a strip on the tilted plane n . X = h * n_z, then project (camera frame)
    h = 4.0
    d = np.cross(n, [1.0, 0.0, 0.0])
    d /= np.linalg.norm(d)
    m = np.cross(n, d)
    c = np.array([0.0, 0.0, h]) + 0.2 * m
    pts = [np.stack([c + s * m - 0.3 * d, c + s * m + 0.3 * d]) for s in (-0.1, 0.1)]
    lines = np.array([np.asarray(CAM.project(p)).reshape(4) for p in pts])
    bp = back_project(lines, CAM, h, attitude_deg=(roll, pitch))
    assert float(bp.width_m) == pytest.approx(0.2, abs=1e-6)
    wrong = back_project(lines, CAM, h)
    assert abs(float(wrong.width_m) - 0.2) > 1e-4


def test_undistort_pixels_matches_camera_and_has_exact_gradient() -> None:
    uv = torch.tensor([[10.0, 12.0], [180.0, 150.0], [100.0, 80.0]], dtype=torch.float64,
                      requires_grad=True)
    und = undistort_pixels(uv, DIST)
    np.testing.assert_allclose(DIST.distort_points(und.detach()).numpy(), uv.detach().numpy(),
                               atol=1e-8)
    assert torch.autograd.gradcheck(lambda x: undistort_pixels(x, DIST), (uv,))


@pytest.mark.parametrize("cam", [CAM, DIST], ids=["pinhole", "distorted"])
def test_gradcheck_float64(cam: Camera) -> None:
    lines = torch.tensor(_edges_on_plane(35.0, 0.22, 3.0, cam), dtype=torch.float64,
                         requires_grad=True)

    def f(x: torch.Tensor) -> torch.Tensor:
        bp = back_project(x, cam, 3.0, attitude_deg=(3.0, -2.0))
        return torch.cat([bp.width_m[None], bp.orientation_deg[None], bp.yaw_deg[None],
                          bp.center_m, bp.width_px[None]])

    assert torch.autograd.gradcheck(f, (lines,))


def test_sigmas_scale_with_pixel_noise_and_altitude() -> None:
    lines = _edges_on_plane(10.0, 0.2, 3.0, CAM)
    a = back_project(lines, CAM, 3.0, sigma_px=0.1)
    b = back_project(lines, CAM, 3.0, sigma_px=0.2)
    c = back_project(lines, CAM, 6.0, sigma_px=0.1)
    assert a.sigma_width_m > 0 and a.sigma_orientation_deg > 0
    assert b.sigma_width_m == pytest.approx(2 * a.sigma_width_m, rel=1e-9)
    assert c.sigma_width_m == pytest.approx(2 * a.sigma_width_m, rel=1e-6)
    # independent endpoint noise on two edges: sigma_w = sqrt(4 * 0.5^2) * s * h / f
    assert a.sigma_width_m == pytest.approx(0.1 * 3.0 / 300.0, rel=0.02)
    assert back_project(lines, CAM, 3.0).sigma_width_m is None


@pytest.mark.parametrize("yaw, width, h, s, o, seed", [
    (50.0, 0.3, 5.0, 0.3, 0.0, 0),    # independent endpoint noise alone
    (35.0, 0.25, 4.0, 0.2, 0.4, 1),   # plus each edge's offset, shared by its endpoints
])
def test_sigma_matches_monte_carlo(yaw: float, width: float, h: float, s: float, o: float,
                                   seed: int) -> None:
    rng = np.random.default_rng(seed)
    lines = _edges_on_plane(yaw, width, h, DIST)
    bp = back_project(lines, DIST, h, sigma_px=s, offset_sigma_px=o)
    d = lines[:, 2:] - lines[:, :2]
    n = np.stack([-d[:, 1], d[:, 0]], 1) / np.linalg.norm(d, axis=1, keepdims=True)
    ws, os_ = [], []
    for _ in range(400):
        noisy = lines.copy()
        for e in range(2):
            shift = rng.normal(0, o) if o > 0 else 0.0
            noisy[e, :2] += (shift + rng.normal(0, s)) * n[e]
            noisy[e, 2:] += (shift + rng.normal(0, s)) * n[e]
        b = back_project(noisy, DIST, h)
        ws.append(float(b.width_m))
        os_.append(float(b.orientation_deg))
    assert np.std(ws) == pytest.approx(bp.sigma_width_m, rel=0.15)
    assert np.std(os_) == pytest.approx(bp.sigma_orientation_deg, rel=0.15)


def test_offset_noise_moves_the_width_not_the_orientation() -> None:
    # two parallel edges at nadir, 20 px apart at 3 m: each edge's shared offset o moves the
    # width by o * h / f per edge, the two independently: sigma_w = sqrt(2) o h / f
    lines = np.array([[0.0, 90.0, 200.0, 90.0], [0.0, 110.0, 200.0, 110.0]])
    off = back_project(lines, CAM, 3.0, offset_sigma_px=0.5)
    assert off.sigma_width_m == pytest.approx(math.sqrt(2) * 0.5 * 3.0 / 300.0, rel=1e-9)
    assert off.sigma_orientation_deg == pytest.approx(0.0, abs=1e-12)
    ends = back_project(lines, CAM, 3.0, sigma_px=0.3)
    both = back_project(lines, CAM, 3.0, sigma_px=0.3, offset_sigma_px=0.5)
    assert both.sigma_width_m ** 2 == pytest.approx(
        ends.sigma_width_m ** 2 + off.sigma_width_m ** 2, rel=1e-9)
    assert both.sigma_orientation_deg == pytest.approx(ends.sigma_orientation_deg, rel=1e-9)
    assert both.reference_sigmas is None


def test_reference_sigmas_are_the_reference_noise_alone() -> None:
    lines = np.stack([_edges_on_plane(y, 0.2, 3.0, DIST) for y in (20.0, 140.0)])
    ref = np.array([[0.1, 0.2], [0.3, 0.05]])
    many = back_project_many(lines, DIST, 3.0, sigma_px=2.0 * ref, offset_sigma_px=0.15,
                             reference_sigma_px=ref)
    for k in range(2):
        alone = back_project(lines[k], DIST, 3.0, sigma_px=ref[k])
        assert many[k].reference_sigmas == pytest.approx(
            (alone.sigma_orientation_deg, alone.sigma_width_m), rel=1e-12)
        assert many[k].sigma_width_m > alone.sigma_width_m
    with pytest.raises(ValueError, match="reference_sigma_px"):
        back_project_many(lines, DIST, 3.0, reference_sigma_px=ref)
    with pytest.raises(ValueError, match="offset_sigma_px"):
        back_project_many(lines, DIST, 3.0, sigma_px=0.1, offset_sigma_px=np.ones(3))


@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 180.0), st.floats(0.1, 0.5), st.floats(1.0, 10.0),
       st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.1, 4.0))
def test_noise_models_add_in_quadrature_and_scale(yaw: float, width: float, h: float,
                                                  s: float, o: float, c: float) -> None:
    """The two noises are independent: their variances add; both scaled by c, the sigmas
    scale by c; in undistorted pixels the offset noise never moves the orientation (with a
    distorted camera a shift in raw pixels turns an edge a little in undistorted ones)."""
    lines = _edges_on_plane(yaw, width, h, DIST)
    both = back_project(lines, DIST, h, sigma_px=s, offset_sigma_px=o)
    ends = back_project(lines, DIST, h, sigma_px=s)
    off = back_project(lines, DIST, h, offset_sigma_px=o)
    assert both.sigma_width_m ** 2 == pytest.approx(
        ends.sigma_width_m ** 2 + off.sigma_width_m ** 2, rel=1e-9, abs=1e-18)
    assert both.sigma_orientation_deg ** 2 == pytest.approx(
        ends.sigma_orientation_deg ** 2 + off.sigma_orientation_deg ** 2, rel=1e-9, abs=1e-18)
    und = back_project(_edges_on_plane(yaw, width, h, CAM), CAM, h, undistorted=True,
                       offset_sigma_px=o)
    assert und.sigma_orientation_deg == pytest.approx(0.0, abs=1e-9)
    big = back_project(lines, DIST, h, sigma_px=c * s, offset_sigma_px=c * o)
    assert big.sigma_width_m == pytest.approx(c * both.sigma_width_m, rel=1e-9, abs=1e-15)
    assert big.sigma_orientation_deg == pytest.approx(c * both.sigma_orientation_deg,
                                                      rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("kwargs, exc, word", [
    ({"sigma_px": -0.1}, ValueError, "sigma_px"),
    ({"sigma_px": np.nan}, ValueError, "sigma_px"),
    ({"offset_sigma_px": -1.0}, ValueError, "offset_sigma_px"),
    ({"offset_sigma_px": "wide"}, TypeError, "offset_sigma_px"),
    ({"sigma_px": 0.1, "reference_sigma_px": [np.inf, 0.1]}, ValueError, "reference_sigma_px"),
])
def test_bad_noise_is_named(kwargs: dict, exc: type, word: str) -> None:
    lines = _edges_on_plane(10.0, 0.2, 3.0, CAM)[None]
    with pytest.raises(exc, match=word):
        back_project_many(lines, CAM, 3.0, **kwargs)


@pytest.mark.parametrize("kwargs, exc, word", [
    ({"lines": np.zeros((3, 4))}, ValueError, "lines"),
    ({"lines": np.full((2, 4), np.nan)}, ValueError, "lines"),
    ({"altitude_m": -1.0}, ValueError, "altitude_m"),
    ({"altitude_m": "high"}, TypeError, "altitude_m"),
    ({"altitude_m": None}, TypeError, "altitude_m"),
    ({"attitude_deg": (1.0,)}, TypeError, "attitude_deg"),
    ({"attitude_deg": (95.0, 0.0)}, ValueError, "attitude_deg"),
])
def test_bad_inputs(kwargs: dict, exc: type, word: str) -> None:
    args = {"lines": _edges_on_plane(0.0, 0.2, 3.0, CAM), "camera": CAM, "altitude_m": 3.0}
    args.update(kwargs)
    with pytest.raises(exc, match=word):
        back_project(**args)


_FIELDS = ("orientation_deg", "width_px", "yaw_deg", "width_m", "center_m", "edges_m",
           "edges_undistorted")


@pytest.mark.parametrize("cam, undistorted", [(CAM, True), (DIST, False), (DIST, True)],
                         ids=["pinhole", "distorted", "distorted-given-undistorted"])
def test_back_project_many_is_back_project_of_each(cam: Camera, undistorted: bool) -> None:
    lines = np.stack([_edges_on_plane(y, w, 3.0, cam, (ox, 0.02))
                      for y, w, ox in ((10.0, 0.2, 0.05), (95.0, 0.35, -0.1), (170.0, 0.12, 0.0))])
    sig = np.array([[0.1, 0.3], [0.2, 0.2], [0.5, 0.05]])
    many = back_project_many(lines, cam, 3.0, (2.0, -1.5), undistorted=undistorted,
                             sigma_px=sig)
    assert len(many) == 3
    for k in range(3):
        one = back_project(lines[k], cam, 3.0, (2.0, -1.5), undistorted=undistorted,
                           sigma_px=sig[k])
        for f in _FIELDS:
            torch.testing.assert_close(getattr(many[k], f), getattr(one, f), rtol=1e-12,
                                       atol=1e-12)
        assert many[k].sigma_width_m == pytest.approx(one.sigma_width_m, rel=1e-12)
        assert many[k].sigma_orientation_deg == pytest.approx(one.sigma_orientation_deg,
                                                              rel=1e-12)
    # a scalar sigma is every pose's and edge's; no sigma, no uncertainties
    flat = back_project_many(lines, cam, 3.0, undistorted=undistorted, sigma_px=0.2)
    assert flat[1].sigma_width_m == pytest.approx(
        back_project(lines[1], cam, 3.0, undistorted=undistorted, sigma_px=0.2).sigma_width_m)
    assert back_project_many(lines, cam, 3.0)[2].sigma_width_m is None


def test_back_project_many_gradients_reach_each_pose() -> None:
    x = torch.tensor(np.stack([_edges_on_plane(30.0, 0.2, 3.0, CAM),
                               _edges_on_plane(120.0, 0.3, 3.0, CAM)]), requires_grad=True)
    many = back_project_many(x, CAM, 3.0)
    g, = torch.autograd.grad(many[1].width_m, x)
    assert float(g[0].abs().max()) == 0.0 and float(g[1].abs().max()) > 0.0


@pytest.mark.parametrize("kwargs, exc, word", [
    ({"lines": np.zeros((2, 4))}, ValueError, r"\(K, 2, 4\)"),
    ({"lines": np.zeros((0, 2, 4))}, ValueError, "K >= 1"),
    ({"lines": np.zeros((3, 3, 4))}, ValueError, "lines"),
    ({"sigma_px": np.ones(3)}, ValueError, "sigma_px"),
    ({"altitude_m": 0.0}, ValueError, "altitude_m"),
])
def test_back_project_many_bad_inputs(kwargs: dict, exc: type, word: str) -> None:
    args = {"lines": np.stack([_edges_on_plane(0.0, 0.2, 3.0, CAM)] * 2), "camera": CAM,
            "altitude_m": 3.0}
    args.update(kwargs)
    with pytest.raises(exc, match=word):
        back_project_many(**args)
