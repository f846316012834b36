"""Landing guidance from a detected landmark: angular offsets, a Kalman tracker, and MAVLink
``LANDING_TARGET`` messages for ArduPilot / PX4 precision landing.

Angles: ``angle_x`` is the angle of the landmark from the optical axis along the image's u axis
(right positive), ``angle_y`` along v (down positive), in radians, as MAVLink defines them
("angular offset of the target from the centre of the image"). Rotating them into the vehicle
body follows the camera mounting and is the autopilot's setting (ArduPilot ``PLND_ORIENT``,
``PLND_YAW_ALIGN``).

The landmark paper converts a pixel to angles linearly, ``angle = (u - W / 2) * FOV / W``. That
is exact only at the centre and the image edge: the true angle is ``atan((u - cx) / fx)``; for
a 60 deg lens the linear formula is about 1.1 deg short half-way out, and it ignores lens
distortion and an off-centre principal point. :func:`angular_offsets` undistorts the pixel
with the camera's OpenCV model and uses the intrinsics; :func:`paper_angular_offsets` keeps the
paper's formula for comparison.
"""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass
from typing import Any

import numpy as np

from ledgepose.camera import Camera
from ledgepose.checks import check_positive, describe

__all__ = [
    "angular_offsets", "paper_angular_offsets", "TrackState", "LandingTargetTracker",
    "encode_landing_target", "LandingTargetSender", "MAV_FRAME_BODY_FRD",
]

MAV_FRAME_BODY_FRD = 12
_LANDING_TARGET_TYPE_VISION_OTHER = 3


def _uv(u: Any, v: Any) -> tuple[np.ndarray, bool]:
    uu, vv = np.asarray(u, np.float64), np.asarray(v, np.float64)
    if uu.shape != vv.shape:
        raise ValueError(f"u and v must have the same shape, got {uu.shape} and {vv.shape}")
    if not (np.isfinite(uu).all() and np.isfinite(vv).all()):
        raise ValueError("u and v must be finite")
    return np.stack([uu.ravel(), vv.ravel()], axis=-1), uu.ndim == 0


def angular_offsets(u: Any, v: Any, camera: Camera) -> tuple[Any, Any]:
    """Angles of pixel(s) from the optical axis, undistorted, from the intrinsics.

    Args:
        u, v: pixel coordinates of the raw (distorted) frame, scalars or arrays of one shape
            (u right, v down, pixel centres at integers).
        camera: the :class:`ledgepose.Camera` of that frame.

    Returns:
        ``(angle_x, angle_y)`` radians, ``atan((u' - cx) / fx)`` and ``atan((v' - cy) / fy)``
        of the undistorted pixel ``(u', v')``; floats for scalar input, else arrays of the
        input shape.

    Example:
        >>> cam = Camera(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)
        >>> ax, ay = angular_offsets(820.0, 240.0, cam)
        >>> round(math.degrees(ax), 6), ay
        (45.0, 0.0)
    """
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a ledgepose.Camera, got {describe(camera)}")
    uv, scalar = _uv(u, v)
    und = camera.undistort_points(uv)
    ax = np.arctan((und[:, 0] - camera.cx) / camera.fx)
    ay = np.arctan((und[:, 1] - camera.cy) / camera.fy)
    if scalar:
        return float(ax[0]), float(ay[0])
    shape = np.shape(u)
    return ax.reshape(shape), ay.reshape(shape)


def paper_angular_offsets(u: Any, v: Any, width: int, height: int, hfov_deg: float,
                          vfov_deg: float) -> tuple[Any, Any]:
    """The landmark paper's linear formula ``((u - W/2) * HFOV / W, (v - H/2) * VFOV / H)``,
    radians. Kept for comparison only; see the module docstring."""
    uv, scalar = _uv(u, v)
    ax = (uv[:, 0] - width / 2) * math.radians(hfov_deg) / width
    ay = (uv[:, 1] - height / 2) * math.radians(vfov_deg) / height
    if scalar:
        return float(ax[0]), float(ay[0])
    return ax.reshape(np.shape(u)), ay.reshape(np.shape(u))


# ----------------------------------------------------------------------------- tracking
@dataclass(frozen=True)
class TrackState:
    """Tracker output at one time.

    Attributes:
        t_s: time of the estimate, seconds.
        x, y: position (units of the measurements, e.g. radians or metres).
        vx, vy: velocity, units per second.
        covariance: ``(4, 4)`` covariance of ``(x, y, vx, vy)``.
        measured: whether this update used a measurement (else a prediction).
        age_s: seconds since the last measurement.
    """

    t_s: float
    x: float
    y: float
    vx: float
    vy: float
    covariance: np.ndarray
    measured: bool
    age_s: float


class LandingTargetTracker:
    """Constant-velocity Kalman filter on ``(x, y, vx, vy)``, predicting through missed frames.

    The process model is continuous white acceleration: per axis
    ``Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]`` (filterpy's ``Q_continuous_white_noise``); the
    covariance update uses the Joseph form.

    Args:
        process_noise: ``q``, spectral density of the acceleration, units^2 / s^3.
        measurement_noise: standard deviation of one position measurement, units.
        timeout_s: with no measurement for longer than this, the track is dropped and
            :meth:`update` returns ``None`` (ArduPilot drops a target after about 2 s).
        initial_velocity_std: standard deviation of the velocity at track start, units / s.
    """

    def __init__(self, process_noise: float = 0.05, measurement_noise: float = 0.01,
                 timeout_s: float = 2.0, initial_velocity_std: float = 0.5) -> None:
        self.q = check_positive(process_noise, "process_noise")
        self.r = check_positive(measurement_noise, "measurement_noise")
        self.timeout_s = check_positive(timeout_s, "timeout_s")
        self.v0 = check_positive(initial_velocity_std, "initial_velocity_std")
        self.reset()

    def reset(self) -> None:
        """Forget the track."""
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.t: float | None = None
        self.t_meas: float | None = None

    @staticmethod
    def transition(dt: float) -> np.ndarray:
        """State transition ``F(dt)`` for ``(x, y, vx, vy)``."""
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        return F

    def process_covariance(self, dt: float) -> np.ndarray:
        """``Q(dt)`` of the white-acceleration model, ordered ``(x, y, vx, vy)``."""
        Q = np.zeros((4, 4))
        for i in (0, 1):
            Q[i, i] = dt**3 / 3
            Q[i, i + 2] = Q[i + 2, i] = dt**2 / 2
            Q[i + 2, i + 2] = dt
        return Q * self.q

    def _predict(self, t_s: float) -> None:
        dt = t_s - self.t
        if dt > 0:
            F = self.transition(dt)
            self.x = F @ self.x
            self.P = F @ self.P @ F.T + self.process_covariance(dt)
        self.t = t_s

    def _correct(self, z: np.ndarray) -> None:
        H = np.zeros((2, 4))
        H[0, 0] = H[1, 1] = 1.0
        R = np.eye(2) * self.r**2
        S = H @ self.P @ H.T + R
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (z - H @ self.x)
        I_KH = np.eye(4) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T

    def update(self, t_s: float, xy_or_none: Any) -> TrackState | None:
        """Advance to ``t_s`` and fold in a measurement ``(x, y)``, or predict on ``None``.

        Args:
            t_s: time in seconds, non-decreasing between calls.
            xy_or_none: ``(x, y)`` measurement, or ``None`` for a frame without a detection.

        Returns:
            the :class:`TrackState`, or ``None`` when there is no track (no measurement yet,
            or none for more than ``timeout_s``).

        Raises:
            ValueError: time going backwards, non-finite values, or a measurement that is not
                two numbers.
        """
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s}")
        if self.t is not None and t_s < self.t:
            raise ValueError(f"t_s must not decrease: got {t_s} after {self.t}")
        z = None
        if xy_or_none is not None:
            z = np.asarray(xy_or_none, np.float64).ravel()
            if z.shape != (2,) or not np.isfinite(z).all():
                raise ValueError(f"xy_or_none must be two finite numbers or None, got "
                                 f"{describe(np.asarray(xy_or_none))}")
        if self.x is None:
            if z is None:
                return None
            self.x = np.array([z[0], z[1], 0.0, 0.0])
            self.P = np.diag([self.r**2, self.r**2, self.v0**2, self.v0**2])
            self.t = self.t_meas = t_s
            return self._state(True)
        if z is None and t_s - self.t_meas > self.timeout_s:
            self.reset()
            return None
        self._predict(t_s)
        if z is not None:
            self._correct(z)
            self.t_meas = t_s
        return self._state(z is not None)

    def _state(self, measured: bool) -> TrackState:
        x, y, vx, vy = (float(v) for v in self.x)
        return TrackState(self.t, x, y, vx, vy, self.P.copy(), measured, self.t - self.t_meas)


# ----------------------------------------------------------------------------- MAVLink
def encode_landing_target(angle_x: float, angle_y: float, distance_m: float, size_x: float,
                          size_y: float, time_usec: int, target_num: int = 0,
                          system_id: int = 1, component_id: int = 191, seq: int = 0) -> bytes:
    """One MAVLink 2 ``LANDING_TARGET`` (#149) message in ``MAV_FRAME_BODY_FRD``.

    Args:
        angle_x, angle_y: angular offsets of the target from the image centre, radians.
        distance_m: distance to the target, metres (0 when unknown).
        size_x, size_y: angular size of the target, radians.
        time_usec: timestamp, microseconds.
        target_num: target id.
        system_id, component_id: sender ids (191: MAV_COMP_ID_ONBOARD_COMPUTER).
        seq: packet sequence number (0-255).

    Returns:
        the packed bytes (``position_valid = 0``: only the angles are meaningful;
        type ``LANDING_TARGET_TYPE_VISION_OTHER``).
    """
    from pymavlink.dialects.v20 import common as mavlink2

    values = {"angle_x": angle_x, "angle_y": angle_y, "distance_m": distance_m,
              "size_x": size_x, "size_y": size_y}
    for key, val in values.items():
        if not isinstance(val, (int, float, np.floating, np.integer)) or not math.isfinite(val):
            raise ValueError(f"{key} must be a finite number, got {describe(val)}")
    if distance_m < 0:
        raise ValueError(f"distance_m must be >= 0, got {distance_m}")
    if int(time_usec) < 0:
        raise ValueError(f"time_usec must be >= 0, got {time_usec}")
    mav = mavlink2.MAVLink(None, srcSystem=int(system_id), srcComponent=int(component_id))
    mav.seq = int(seq) % 256
    msg = mav.landing_target_encode(
        int(time_usec), int(target_num), MAV_FRAME_BODY_FRD, float(angle_x), float(angle_y),
        float(distance_m), float(size_x), float(size_y), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
        _LANDING_TARGET_TYPE_VISION_OTHER, 0)
    return bytes(msg.pack(mav))


class LandingTargetSender:
    """Send ``LANDING_TARGET`` messages over UDP (e.g. to a MAVLink router or SITL).

    Args:
        host, port: destination.
        system_id, component_id: sender ids.

    Example:
        >>> with LandingTargetSender("127.0.0.1", 14550) as tx:  # doctest: +SKIP
        ...     tx.send(0.01, -0.02, 3.0, 0.1, 0.1, time_usec=0)
    """

    def __init__(self, host: str, port: int, system_id: int = 1,
                 component_id: int = 191) -> None:
        if not 0 < int(port) < 65536:
            raise ValueError(f"port must be in 1..65535, got {port}")
        self.address = (str(host), int(port))
        self.system_id, self.component_id = int(system_id), int(component_id)
        self.seq = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, angle_x: float, angle_y: float, distance_m: float, size_x: float,
             size_y: float, time_usec: int, target_num: int = 0) -> bytes:
        """Encode and send one message; returns the bytes sent."""
        data = encode_landing_target(angle_x, angle_y, distance_m, size_x, size_y, time_usec,
                                     target_num, self.system_id, self.component_id, self.seq)
        self.sock.sendto(data, self.address)
        self.seq = (self.seq + 1) % 256
        return data

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> LandingTargetSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
