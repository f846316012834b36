from __future__ import annotations

import math
import socket

import numpy as np
import pytest

from ledgepose.camera import Camera
from ledgepose.landing import (
    MAV_FRAME_BODY_FRD,
    LandingTargetSender,
    LandingTargetTracker,
    angular_offsets,
    encode_landing_target,
    paper_angular_offsets,
)

CAM = Camera(fx=500.0, fy=480.0, cx=319.5, cy=239.5, width=640, height=480)


# ----------------------------------------------------------------------------- angles
def test_angles_at_axis_and_known_pixels():
    assert angular_offsets(CAM.cx, CAM.cy, CAM) == (0.0, 0.0)
    ax, ay = angular_offsets(CAM.cx + 500.0, CAM.cy - 480.0, CAM)
    assert ax == pytest.approx(math.pi / 4) and ay == pytest.approx(-math.pi / 4)


def test_angles_match_ray_of_a_projected_point():
    pts = np.array([[0.3, -0.2, 2.0], [-1.0, 0.5, 4.0], [0.0, 0.0, 1.0]])
    uv = CAM.project(pts)
    ax, ay = angular_offsets(uv[:, 0], uv[:, 1], CAM)
    assert np.allclose(ax, np.arctan2(pts[:, 0], pts[:, 2]), atol=1e-9)
    assert np.allclose(ay, np.arctan2(pts[:, 1], pts[:, 2]), atol=1e-9)


def test_angles_undistort():
    cam = Camera(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480,
                 dist=(-0.25, 0.07, 0.0, 0.0, 0.0))
    pt = np.array([[0.5, 0.3, 1.0]])
    uv = cam.project(pt)  # distorted pixel
    ax, ay = angular_offsets(uv[0, 0], uv[0, 1], cam)
    assert ax == pytest.approx(math.atan(0.5), abs=1e-6)
    assert ay == pytest.approx(math.atan(0.3), abs=1e-6)
    # ignoring the distortion would be wrong by far more
    ax_naive = math.atan((uv[0, 0] - cam.cx) / cam.fx)
    assert abs(ax_naive - math.atan(0.5)) > 1e-2


def test_paper_linear_formula_differs_between_centre_and_edge():
    hfov = 2 * math.degrees(math.atan(320 / 500))
    cam = Camera(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)
    # equal at the image edge, short half-way
    edge_true = angular_offsets(640.0, 240.0, cam)[0]
    edge_paper = paper_angular_offsets(640.0, 240.0, 640, 480, hfov, 40.0)[0]
    assert edge_true == pytest.approx(edge_paper)
    mid_true = angular_offsets(480.0, 240.0, cam)[0]
    mid_paper = paper_angular_offsets(480.0, 240.0, 640, 480, hfov, 40.0)[0]
    assert mid_paper < mid_true - math.radians(0.5)


def test_angles_bad_inputs():
    with pytest.raises(TypeError, match="camera"):
        angular_offsets(1.0, 2.0, "cam")
    with pytest.raises(ValueError, match="same shape"):
        angular_offsets([1.0, 2.0], [1.0], CAM)
    with pytest.raises(ValueError, match="finite"):
        angular_offsets(float("nan"), 1.0, CAM)


# ----------------------------------------------------------------------------- tracker
def _sequence(seed: int = 0):
    rng = np.random.default_rng(seed)
    ts = np.arange(0, 6, 0.05)
    truth = np.stack([0.2 - 0.03 * ts, -0.1 + 0.02 * ts], -1)
    meas = truth + rng.normal(0, 0.01, truth.shape)
    missing = (ts > 2.0) & (ts < 2.6)
    return ts, truth, [None if m else z for z, m in zip(meas, missing, strict=True)]


def test_tracker_matches_filterpy():
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import KalmanFilter

    ts, _, meas = _sequence()
    q, r = 0.02, 0.01
    ours = LandingTargetTracker(process_noise=q, measurement_noise=r, initial_velocity_std=0.5)
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    kf.R = np.eye(2) * r**2
    t_prev = None
    for t, z in zip(ts, meas, strict=True):
        st = ours.update(t, z)
        if t_prev is None:
            kf.x = np.array([z[0], z[1], 0.0, 0.0])
            kf.P = np.diag([r**2, r**2, 0.25, 0.25])
        else:
            dt = t - t_prev
            kf.F = LandingTargetTracker.transition(dt)
            kf.Q = Q_continuous_white_noise(2, dt, q, block_size=2, order_by_dim=False)
            kf.predict()
            if z is not None:
                kf.update(np.asarray(z))
        t_prev = t
        assert np.allclose([st.x, st.y, st.vx, st.vy], kf.x.ravel(), atol=1e-10)
        assert np.allclose(st.covariance, kf.P, atol=1e-12)
        assert st.measured == (z is not None)


def test_tracker_follows_truth_and_predicts_through_misses():
    ts, truth, meas = _sequence(1)
    tr = LandingTargetTracker(process_noise=0.01, measurement_noise=0.01)
    errs = []
    for t, z, gt in zip(ts, meas, truth, strict=True):
        st = tr.update(t, z)
        assert st is not None
        if t > 1.0:
            errs.append(np.hypot(st.x - gt[0], st.y - gt[1]))
        if z is None:
            assert not st.measured and st.age_s > 0
    assert np.mean(errs) < 0.006  # better than one raw measurement (sigma 0.01 per axis)
    assert st.vx == pytest.approx(-0.03, abs=0.01) and st.vy == pytest.approx(0.02, abs=0.01)


def test_tracker_timeout_and_restart():
    tr = LandingTargetTracker(timeout_s=2.0)
    assert tr.update(0.0, None) is None  # nothing yet
    assert tr.update(0.1, (0.1, 0.2)) is not None
    assert tr.update(1.5, None) is not None  # predicting
    assert tr.update(2.1, None) is not None  # 2.0 s without a measurement: still held
    assert tr.update(2.2, None) is None  # dropped after 2 s
    st = tr.update(2.3, (0.5, 0.5))  # a new track starts at the measurement
    assert (st.x, st.y, st.vx, st.vy) == (0.5, 0.5, 0.0, 0.0)


def test_tracker_bad_inputs():
    tr = LandingTargetTracker()
    tr.update(1.0, (0.0, 0.0))
    with pytest.raises(ValueError, match="decrease"):
        tr.update(0.5, (0.0, 0.0))
    with pytest.raises(ValueError, match="two finite numbers"):
        tr.update(2.0, (0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="two finite numbers"):
        tr.update(2.0, (np.nan, 0.0))
    with pytest.raises(ValueError, match="process_noise"):
        LandingTargetTracker(process_noise=-1.0)


# ----------------------------------------------------------------------------- MAVLink
def _parse(data: bytes):
    from pymavlink.dialects.v20 import common as mavlink2

    msgs = mavlink2.MAVLink(None).parse_buffer(data)
    assert msgs is not None and len(msgs) == 1
    return msgs[0]


def test_encode_is_mavlink2_landing_target():
    data = encode_landing_target(0.1, -0.05, 3.5, 0.02, 0.03, 123456789, target_num=2, seq=7)
    assert data[0] == 0xFD  # MAVLink 2 magic
    msg = _parse(data)
    assert msg.get_type() == "LANDING_TARGET" and msg.get_msgId() == 149
    assert msg.frame == MAV_FRAME_BODY_FRD == 12
    assert msg.time_usec == 123456789 and msg.target_num == 2 and msg.position_valid == 0
    assert msg.get_seq() == 7
    for name, val in (("angle_x", 0.1), ("angle_y", -0.05), ("distance", 3.5),
                      ("size_x", 0.02), ("size_y", 0.03)):
        assert getattr(msg, name) == pytest.approx(val, rel=1e-6)


def test_udp_send_receive_parse():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(5.0)
    port = rx.getsockname()[1]
    sent = [(0.01 * i, -0.02 * i, 4.0 - i, 0.1, 0.12, 1_000_000 + i) for i in range(3)]
    try:
        with LandingTargetSender("127.0.0.1", port, system_id=3, component_id=191) as tx:
            for args in sent:
                tx.send(*args)
        for i, (ax, ay, dist, sx, sy, tus) in enumerate(sent):
            data, _ = rx.recvfrom(1024)
            msg = _parse(data)
            assert msg.get_srcSystem() == 3 and msg.get_seq() == i
            assert np.allclose([msg.angle_x, msg.angle_y, msg.distance, msg.size_x, msg.size_y],
                               [ax, ay, dist, sx, sy], rtol=1e-6, atol=1e-7)
            assert msg.time_usec == tus
    finally:
        rx.close()


def test_encode_bad_inputs():
    with pytest.raises(ValueError, match="angle_x"):
        encode_landing_target(float("nan"), 0.0, 1.0, 0.0, 0.0, 0)
    with pytest.raises(ValueError, match="distance_m"):
        encode_landing_target(0.0, 0.0, -1.0, 0.0, 0.0, 0)
    with pytest.raises(ValueError, match="angle_y"):
        encode_landing_target(0.0, "x", 1.0, 0.0, 0.0, 0)
    with pytest.raises(ValueError, match="port"):
        LandingTargetSender("127.0.0.1", 0)
