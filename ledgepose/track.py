"""A ledge tracker: the estimator's per-frame poses of one ledge fused over a flight
sequence (beyond the paper, which measures each frame alone).

A UAV approaching a ledge sees it in many frames. Per frame the estimator is right about
two times in three and returns a wrong pose (another pair of lines: a wall, a pipe, a band
inside the ledge) in about one in ten; a wrong pose is far from the right one, not noise
around it. :class:`LedgeTracker` keeps a few hypotheses (tracks), each one ledge, folds
each pose into the track it agrees with, and reports the best-supported track:

- orientation ``orientation_deg`` and its rate (the UAV yaws): a constant-velocity Kalman
  filter on the circle of axes (innovations wrapped to +-90 deg), white-acceleration process
  noise as :class:`ledgepose.landing.LandingTargetTracker`;
- width ``width_m``: constant (it is the same ledge), a random walk with a small process
  noise;
- centre ``center_m`` ``(X, Y, Z)``: constant velocity per axis (the UAV moves).

Each pose's own calibrated sigmas (``sigma_orientation_deg``, ``sigma_width_m``, floored and
scaled by :attr:`TrackerConfig.sigma_scale`) are its measurement noise. A pose agrees with a
track when its orientation and width innovations together lie within
:attr:`TrackerConfig.gate` (normalised innovation); it goes to the nearest such track, or
starts a new one. A track's evidence is the sum of its poses' log-odds
``log(score / (1 - score))`` (``score`` is the pose verifier's probability that the pose is
right), decaying with :attr:`TrackerConfig.evidence_tau_s`: poses the verifier doubts weigh
against a track, so a wrong ledge seen again and again at low scores is not reported. The
reported track is the one with the most evidence among those with at least
:attr:`TrackerConfig.confirm_hits` poses and :attr:`TrackerConfig.min_evidence`; another
replaces it only with :attr:`TrackerConfig.switch_margin` more evidence, or once it has had
no pose for :attr:`TrackerConfig.timeout_s` and is dropped. On frames without an agreeing
pose the reported state is the track's prediction (``measured`` False).

Measured on rendered flight sequences (``ledgepose bench track``: 40 sequences of 40
frames, each one building seen at 4 frames/s while the UAV descends and yaws; the
settings were chosen on two other sets of 40): frames with a right estimate 60.4 -> 70.8 %,
wrong 19.3 -> 15.9 %, none 20.2 -> 13.3 % against the estimator alone at its threshold,
and over 20 sequences of roofs without a ledge frames given a ledge 1.1 -> 0.6 %; on
20 sequences of the FLIR Boson 640, 47.0 / 7.8 % -> 57.8 / 0.4 % (right / wrong). On the FLIR
Lepton 3.5 it loses (34.9 / 24.0 % -> 28.1 / 28.6 %): its poses there are mostly near misses
scored about 0.5, which build no evidence, their widths scattered beyond 10 % (a ledge only
4-8 px wide), which the fused estimate averages.

The filters are written here (one and two states; filterpy, a test dependency, checks them
in the tests): the orientation's innovation must be wrapped on the circle of axes, and the
gating and the hypotheses are the tracker's own.

Frames of one scene share an error (its edges, its wall), so the fused sigmas, which treat
each frame's error as independent, are optimistic: with
:attr:`TrackerConfig.floor_by_frames` (default) the reported sigmas are floored by the
smallest single pose's that the track has folded in.

Example:
    >>> import ledgepose as lp
    >>> tr = lp.LedgeTracker()
    >>> for t, frame in frames:                                  # doctest: +SKIP
    ...     state = tr.update(t, est(frame, camera=cam, altitude_m=alt))
    ...     # state: TrackedLedge, or None while no track is confirmed
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ledgepose.checks import check_positive, describe
from ledgepose.types import LedgePose

__all__ = ["TrackerConfig", "TrackedLedge", "LedgeTracker", "track_poses", "track_rows",
           "plot_track", "TRACK_CSV_COLUMNS", "cli"]

#: Columns of ``ledgepose track --csv`` (empty cells where a frame has no track).
TRACK_CSV_COLUMNS = ("path", "t_s", "orientation_deg", "orientation_rate_deg_s", "width_m",
                     "center_x_m", "center_y_m", "center_z_m", "sigma_orientation_deg",
                     "sigma_width_m", "measured", "age_s", "hits", "evidence")


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of :class:`LedgeTracker` (defaults chosen on rendered flight sequences,
    ``docs/experiments/s37``).

    Attributes:
        min_score: poses scored below this are ignored (the estimator's ``score``; 0 takes
            every pose the estimator returns).
        gate: the largest normalised innovation ``sqrt(d_t^2 + d_w^2)`` (orientation and
            width, each over its innovation sigma) of a pose folded into a track.
        confirm_hits: poses that must agree (the first included) before a track is reported.
        timeout_s: a track with no agreeing pose for longer than this is dropped.
        max_tracks: hypotheses kept at once (the least-supported are dropped).
        evidence_tau_s: time constant of the evidence's decay, seconds.
        min_evidence: least evidence (summed log-odds of the track's poses' scores) of a
            reported track.
        switch_margin: evidence by which another track must beat the reported one to
            replace it.
        max_logit: each pose's log-odds clipped to +-this.
        sigma_scale: factor on each pose's sigmas (their tails are heavier than a
            Gaussian's).
        sigma_floor_deg, sigma_floor_frac: least orientation sigma (deg) and width sigma
            (fraction of the width) of one pose.
        orientation_accel: spectral density of the orientation's acceleration, deg^2 / s^3.
        initial_rate_sd_deg_s: sigma of the orientation's rate when a track starts (the
            UAV's yaw rate), deg / s; a second pose of a track is gated with it.
        width_drift: spectral density of the width's random walk, (fraction of the
            width)^2 / s.
        center_accel: spectral density of the centre's acceleration per axis, m^2 / s^3.
        center_sigma_frac: measurement sigma of the centre per axis, fraction of its depth
            ``Z`` (poses carry no centre sigma; a right pose's centre is within a few mm on
            rendered frames: with 0.02 the filter lagged the moving centre by 4 mm, with
            0.005 2 mm, against 1 mm per frame; ``docs/experiments/s37``).
        floor_by_frames: report the width and orientation sigmas no smaller than the
            smallest single pose's (see the module docstring).
    """

    min_score: float = 0.35
    gate: float = 4.0
    confirm_hits: int = 2
    timeout_s: float = 2.5
    max_tracks: int = 4
    evidence_tau_s: float = 6.0
    min_evidence: float = 1.0
    switch_margin: float = 1.0
    max_logit: float = 4.0
    sigma_scale: float = 1.5
    sigma_floor_deg: float = 0.1
    sigma_floor_frac: float = 0.005
    orientation_accel: float = 20.0
    initial_rate_sd_deg_s: float = 30.0
    width_drift: float = 1e-5
    center_accel: float = 0.05
    center_sigma_frac: float = 0.005
    floor_by_frames: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.min_score, (int, float)) and 0.0 <= self.min_score <= 1.0):
            raise ValueError(f"min_score must lie in [0, 1], got {self.min_score!r}")
        if not (isinstance(self.confirm_hits, int) and self.confirm_hits >= 1):
            raise ValueError(f"confirm_hits must be an integer >= 1, got {self.confirm_hits!r}")
        if not (isinstance(self.max_tracks, int) and self.max_tracks >= 1):
            raise ValueError(f"max_tracks must be an integer >= 1, got {self.max_tracks!r}")
        for key in ("gate", "timeout_s", "sigma_scale", "sigma_floor_deg", "sigma_floor_frac",
                    "orientation_accel", "initial_rate_sd_deg_s", "width_drift",
                    "center_accel", "center_sigma_frac", "evidence_tau_s", "max_logit"):
            check_positive(getattr(self, key), key)
        for key, least in (("min_evidence", -math.inf), ("switch_margin", 0.0)):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= least):
                raise ValueError(f"{key} must be a finite number"
                                 f"{'' if least == -math.inf else f' >= {least:g}'}, got {v!r}")


@dataclass(frozen=True)
class TrackedLedge:
    """The tracked ledge at one time.

    Attributes:
        t_s: time of the estimate, seconds.
        orientation_deg: long-axis angle ``atan2(dv, du) mod 180``, undistorted pixels.
        orientation_rate_deg_s: its rate of change, deg / s.
        width_m: ledge width, metres.
        center_m: ``(X, Y, Z)`` camera frame, metres (as :attr:`LedgePose.center_m`).
        sigma_orientation_deg, sigma_width_m: 1-sigma uncertainties of the fused estimate.
        measured: whether a pose of this frame was folded in (else a prediction).
        age_s: seconds since a pose last agreed with the track.
        hits: poses folded into the track so far.
        evidence: the track's evidence, the decayed sum of its poses' score log-odds (see
            the module docstring): higher is surer.
        pose: the frame's pose that was folded in, or ``None``.
    """

    t_s: float
    orientation_deg: float
    orientation_rate_deg_s: float
    width_m: float
    center_m: tuple[float, float, float]
    sigma_orientation_deg: float
    sigma_width_m: float
    measured: bool
    age_s: float
    hits: int
    evidence: float = 0.0
    pose: LedgePose | None = None


def _tracked_dict(st: TrackedLedge) -> dict[str, Any]:
    """JSON-ready fields of a state (the folded-in pose left out: the batch row holds it)."""
    return {"t_s": st.t_s, "orientation_deg": st.orientation_deg,
            "orientation_rate_deg_s": st.orientation_rate_deg_s, "width_m": st.width_m,
            "center_m": list(st.center_m), "sigma_orientation_deg": st.sigma_orientation_deg,
            "sigma_width_m": st.sigma_width_m, "measured": st.measured, "age_s": st.age_s,
            "hits": st.hits, "evidence": st.evidence}


def _logit(p: float, cap: float) -> float:
    """``log(p / (1 - p))`` clipped to +-``cap``."""
    p = min(max(float(p), 1e-9), 1.0 - 1e-9)
    return max(-cap, min(cap, math.log(p / (1.0 - p))))


def _wrap90(d: float) -> float:
    """An axis-angle difference in degrees wrapped to [-90, 90)."""
    return (d + 90.0) % 180.0 - 90.0


def _cv(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition and white-acceleration process covariance of a (value, rate) state."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = q * np.array([[dt ** 3 / 3.0, dt ** 2 / 2.0], [dt ** 2 / 2.0, dt]])
    return F, Q


@dataclass(eq=False)
class _Track:
    """One track's filters: orientation (value, rate), width, centre (X, Y, Z, vX, vY, vZ)."""

    t: float
    theta: np.ndarray
    P_theta: np.ndarray
    w: float
    P_w: float
    c: np.ndarray
    P_c: np.ndarray
    t_hit: float
    hits: int = 1
    evidence: float = 0.0
    min_sigma: tuple[float, float] = (math.inf, math.inf)

    def predict(self, t: float, cfg: TrackerConfig) -> None:
        dt = t - self.t
        if dt > 0:
            self.evidence *= math.exp(-dt / cfg.evidence_tau_s)
            F, Q = _cv(dt, cfg.orientation_accel)
            self.theta = F @ self.theta
            self.theta[0] %= 180.0
            self.P_theta = F @ self.P_theta @ F.T + Q
            self.P_w += cfg.width_drift * self.w ** 2 * dt
            Fc, Qc = _cv(dt, cfg.center_accel)
            F6, Q6 = np.kron(Fc, np.eye(3)), np.kron(Qc, np.eye(3))
            self.c = F6 @ self.c
            self.P_c = F6 @ self.P_c @ F6.T + Q6
        self.t = t

    def distance(self, z: tuple[float, float, float, float]) -> float:
        """Normalised innovation of a measurement ``(theta, sigma_theta, w, sigma_w)``."""
        th, s_th, w, s_w = z
        d_t = _wrap90(th - self.theta[0]) ** 2 / (self.P_theta[0, 0] + s_th ** 2)
        d_w = (w - self.w) ** 2 / (self.P_w + s_w ** 2)
        return math.sqrt(d_t + d_w)

    def correct(self, z: tuple[float, float, float, float], center: np.ndarray, s_c: float,
                score: float, raw_sigmas: tuple[float, float], cfg: TrackerConfig) -> None:
        th, s_th, w, s_w = z
        self.evidence += _logit(score, cfg.max_logit)
        S = float(self.P_theta[0, 0]) + s_th ** 2
        K = self.P_theta[:, 0] / S
        self.theta = self.theta + K * _wrap90(th - self.theta[0])
        self.theta[0] %= 180.0
        I_KH = np.eye(2) - np.outer(K, [1.0, 0.0])
        self.P_theta = I_KH @ self.P_theta @ I_KH.T + s_th ** 2 * np.outer(K, K)
        k_w = self.P_w / (self.P_w + s_w ** 2)
        self.w += k_w * (w - self.w)
        self.P_w *= 1.0 - k_w
        Hc = np.hstack([np.eye(3), np.zeros((3, 3))])
        R = np.eye(3) * s_c ** 2
        Sc = Hc @ self.P_c @ Hc.T + R
        Kc = self.P_c @ Hc.T @ np.linalg.inv(Sc)
        self.c = self.c + Kc @ (center - Hc @ self.c)
        I_KHc = np.eye(6) - Kc @ Hc
        self.P_c = I_KHc @ self.P_c @ I_KHc.T + Kc @ R @ Kc.T
        self.t_hit = self.t
        self.hits += 1
        self.min_sigma = (min(self.min_sigma[0], raw_sigmas[0]),
                          min(self.min_sigma[1], raw_sigmas[1]))


class LedgeTracker:
    """Fuse one ledge's per-frame poses over a sequence (see the module docstring).

    Args:
        config: :class:`TrackerConfig`.

    Call :meth:`update` once per frame, in time order, with the estimator's pose of that
    frame (``None`` where it returned none); poses need the metric fields (an estimator
    called with a camera and an altitude).
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        cfg = config or TrackerConfig()
        if not isinstance(cfg, TrackerConfig):
            raise TypeError(f"config must be a TrackerConfig or None, got {describe(cfg)}")
        self.config = cfg
        self.reset()

    def reset(self) -> None:
        """Forget every track."""
        self.tracks: list[_Track] = []      # the hypotheses, each one ledge
        self.reported: _Track | None = None  # the one last reported
        self.t: float | None = None

    def _measurement(self, pose: LedgePose) -> tuple[tuple[float, float, float, float],
                                                      np.ndarray, float, tuple[float, float]]:
        cfg = self.config
        if pose.width_m is None or pose.center_m is None:
            raise ValueError("pose has no metric fields (width_m / center_m are None): call "
                             "the estimator with a camera and an altitude")
        w = float(pose.width_m)
        s_th0 = float(pose.sigma_orientation_deg or 0.0)
        s_w0 = float(pose.sigma_width_m or 0.0)
        s_th = max(cfg.sigma_scale * s_th0, cfg.sigma_floor_deg)
        s_w = max(cfg.sigma_scale * s_w0, cfg.sigma_floor_frac * w)
        c = np.asarray(pose.center_m, np.float64)
        s_c = cfg.center_sigma_frac * max(abs(float(c[2])), 1e-3)
        vals = (float(pose.orientation_deg), w, *c)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"pose has non-finite fields: orientation_deg, width_m, center_m "
                             f"= {vals}")
        return (float(pose.orientation_deg) % 180.0, s_th, w, s_w), c, s_c, (
            max(s_th0, cfg.sigma_floor_deg), max(s_w0, cfg.sigma_floor_frac * w))

    @staticmethod
    def _new(t: float, z: tuple[float, float, float, float], c: np.ndarray, s_c: float,
             score: float, raw: tuple[float, float], cfg: TrackerConfig) -> _Track:
        th, s_th, w, s_w = z
        rate_sd = cfg.initial_rate_sd_deg_s
        return _Track(t, np.array([th, 0.0]), np.diag([s_th ** 2, rate_sd ** 2]), w, s_w ** 2,
                      np.concatenate([c, np.zeros(3)]),
                      np.diag([s_c ** 2] * 3 + [0.5 ** 2] * 3), t, 1,
                      _logit(score, cfg.max_logit), raw)

    def update(self, t_s: float, pose: LedgePose | None) -> TrackedLedge | None:
        """Advance to ``t_s`` and fold in ``pose`` where it agrees with the track.

        Args:
            t_s: time in seconds, non-decreasing between calls.
            pose: the estimator's pose of this frame, or ``None``.

        Returns:
            the confirmed track's :class:`TrackedLedge`, or ``None`` while there is none.

        Raises:
            ValueError: time going backwards or not finite, a pose without metric fields
                or with non-finite ones.
            TypeError: ``pose`` neither a :class:`LedgePose` nor ``None``.
        """
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s}")
        if self.t is not None and t_s < self.t:
            raise ValueError(f"t_s must not decrease: got {t_s} after {self.t}")
        if pose is not None and not isinstance(pose, LedgePose):
            raise TypeError(f"pose must be a LedgePose or None, got {describe(pose)}")
        cfg = self.config
        self.t = t_s
        meas = None if pose is None else self._measurement(pose)  # checks every pose
        if pose is not None and pose.score < cfg.min_score:
            meas = None
        for tr in self.tracks:
            tr.predict(t_s, cfg)
        used: _Track | None = None
        if meas is not None:
            z, c, s_c, raw = meas
            dist = [tr.distance(z) for tr in self.tracks]
            if dist and min(dist) <= cfg.gate:
                used = self.tracks[int(np.argmin(dist))]
                used.correct(z, c, s_c, pose.score, raw, cfg)
            else:  # nothing agrees: this pose starts a new hypothesis
                self.tracks.append(self._new(t_s, z, c, s_c, pose.score, raw, cfg))
        self._prune_and_report(t_s)
        if self.reported is None:
            return None
        measured = used is self.reported and used is not None
        return self._state(self.reported, measured, pose if measured else None)

    def _prune_and_report(self, t_s: float) -> None:
        """Drop the tracks unseen for longer than the timeout (and the weakest beyond
        ``max_tracks``), then choose the reported track: the best-supported confirmed one,
        which replaces the current only by ``switch_margin`` more evidence."""
        cfg = self.config
        self.tracks = [tr for tr in self.tracks if t_s - tr.t_hit <= cfg.timeout_s]
        if len(self.tracks) > cfg.max_tracks:
            self.tracks = sorted(self.tracks, key=lambda tr: -tr.evidence)[:cfg.max_tracks]
        ok = [tr for tr in self.tracks
              if tr.hits >= cfg.confirm_hits and tr.evidence >= cfg.min_evidence]
        if self.reported is not None and self.reported not in ok:
            self.reported = None
        if ok:
            best = max(ok, key=lambda tr: tr.evidence)
            if self.reported is None or best.evidence > self.reported.evidence + cfg.switch_margin:
                self.reported = best

    def _state(self, tr: _Track, measured: bool, pose: LedgePose | None) -> TrackedLedge:
        s_th = math.sqrt(max(float(tr.P_theta[0, 0]), 0.0))
        s_w = math.sqrt(max(tr.P_w, 0.0))
        if self.config.floor_by_frames:
            s_th, s_w = max(s_th, tr.min_sigma[0]), max(s_w, tr.min_sigma[1])
        return TrackedLedge(tr.t, float(tr.theta[0]) % 180.0, float(tr.theta[1]), float(tr.w),
                            tuple(float(v) for v in tr.c[:3]), s_th, s_w, measured,
                            tr.t - tr.t_hit, tr.hits, tr.evidence, pose)


def track_poses(times_s: Any, poses: list[LedgePose | None],
                config: TrackerConfig | None = None) -> list[TrackedLedge | None]:
    """:class:`LedgeTracker` over a whole sequence: one state (or ``None``) per frame."""
    times = np.asarray(times_s, np.float64).ravel()
    if len(times) != len(poses):
        raise ValueError(f"times_s has {len(times)} entries but poses {len(poses)}")
    tr = LedgeTracker(config)
    return [tr.update(float(t), p) for t, p in zip(times, poses, strict=True)]


def _pose_from_row(row: dict[str, Any], where: str) -> LedgePose | None:
    d = row.get("pose")
    if row.get("error") or d is None:
        return None
    try:
        return LedgePose.from_dict(d)
    except ValueError as exc:
        raise ValueError(f"{where}: 'pose' is {exc}") from None


def track_rows(rows: list[dict[str, Any]], fps: float | None = None,
               config: TrackerConfig | None = None, *, times: dict[str, float] | None = None
               ) -> list[dict[str, Any]]:
    """``ledgepose batch`` rows (one frame each) -> one row per frame, ``{"path", "t_s",
    "track"}`` (``track`` the :class:`TrackedLedge`'s fields or ``None``), in time order.
    Error rows and rows without a pose are frames without one.

    Args:
        rows: the batch's rows.
        fps: frames evenly spaced: in the order of their ``path``, frame ``k`` at ``k / fps``
            seconds.
        config: :class:`TrackerConfig` (default the shipped settings).
        times: instead of ``fps``, each frame's time in seconds (a flight log's, with its
            gaps and dropped frames), keyed by the row's ``path`` or its bare file name
            (:func:`ledgepose.batch.read_times_file`); frames in time order, ties by path.

    Raises:
        ValueError: a row without ``path``, a pose without metric fields (the batch ran
            without ``--camera`` and an altitude), ``fps`` not > 0, neither or both of
            ``fps`` and ``times``, frames that ``times`` does not list (named), a time that
            is not finite.
    """
    if (fps is None) == (times is None):
        raise ValueError("give exactly one of fps (frames evenly spaced) and times (each "
                         "frame's time)")
    for i, r in enumerate(rows):
        if not isinstance(r, dict) or not isinstance(r.get("path"), str):
            raise ValueError(f"row {i + 1}: not a ledgepose batch row (no 'path')")
    ordered = sorted(rows, key=lambda r: r["path"])
    if times is None:
        fps = float(check_positive(fps, "fps"))
        stamps = [k / fps for k in range(len(ordered))]
    else:
        from ledgepose.batch import value_for

        found = [value_for(r["path"], times) for r in ordered]
        missing = [r["path"] for r, t in zip(ordered, found, strict=True) if t is None]
        if missing:
            more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
            raise ValueError(f"{len(missing)} frame(s) have no time in the times table: "
                             f"{', '.join(missing[:5])}{more}")
        bad = [(r["path"], t) for r, t in zip(ordered, found, strict=True)
               if not math.isfinite(float(t))]
        if bad:
            raise ValueError(f"the time of {bad[0][0]!r} must be finite, got {bad[0][1]}")
        order = sorted(range(len(ordered)), key=lambda k: (float(found[k]), ordered[k]["path"]))
        ordered = [ordered[k] for k in order]
        stamps = [float(found[k]) for k in order]
    tr = LedgeTracker(config)
    out = []
    for row, t_s in zip(ordered, stamps, strict=True):
        pose = _pose_from_row(row, f"row of {row['path']!r}")
        if pose is not None and (pose.width_m is None or pose.center_m is None):
            raise ValueError(f"row of {row['path']!r}: the pose has no width_m / center_m; run "
                             "'ledgepose batch' with --camera and --altitude (or "
                             "--altitude-file) so that poses are metric")
        st = tr.update(t_s, pose)
        out.append({"path": row["path"], "t_s": t_s,
                    "track": None if st is None else _tracked_dict(st)})
    return out


def _near(angle: float, ref: float) -> float:
    """``angle`` (deg, an axis: mod 180) moved by a multiple of 180 to lie nearest ``ref``."""
    return ref + _wrap90(angle - ref)


def plot_track(times_s: Any, poses: list[LedgePose | None], states: list[Any], path: Any,
               *, min_score: float | None = None, title: str | None = None) -> Any:
    """A picture of a tracked flight, written as a PNG: the orientation and the width over
    time (since the first frame), each frame's pose (dot, colour its score; grey under the
    tracker's ``min_score``, which it ignores) and the reported track (line where a pose was
    folded in, dotted where predicted; the width with its 1-sigma band).

    Args:
        times_s: ``(N,)`` frame times, seconds.
        poses: ``N`` poses (or ``None``) the tracker was fed.
        states: ``N`` tracker outputs: :class:`TrackedLedge`, its dict (``track_rows``'
            ``track``), or ``None``.
        path: the PNG to write.
        min_score: the tracker's ``min_score`` (default :class:`TrackerConfig`'s).
        title: the figure's title.

    Returns:
        the written path (:class:`pathlib.Path`).

    Raises:
        ValueError: ``times_s``, ``poses`` and ``states`` of different lengths, or empty.
    """
    from pathlib import Path

    from matplotlib.figure import Figure  # no pyplot: leaves the caller's backend alone

    t = np.asarray(times_s, np.float64).ravel()
    if not (len(t) == len(poses) == len(states)) or len(t) == 0:
        raise ValueError(f"times_s, poses and states must have one entry per frame, got "
                         f"{len(t)}, {len(poses)} and {len(states)}")
    floor = TrackerConfig().min_score if min_score is None else float(min_score)
    t = t - t[0]  # a flight log's clock (epoch seconds) would crowd the axis

    def field(st: Any, key: str) -> Any:
        return None if st is None else (st.get(key) if isinstance(st, dict)
                                         else getattr(st, key))

    # the track's orientation unwrapped, and each pose's put nearest to it (or to the last
    # value seen) so that an axis crossing 0 / 180 deg does not jump across the plot
    th_tr = np.full(len(t), np.nan)
    th_pose = np.full(len(t), np.nan)
    ref = None
    for k, (p, st) in enumerate(zip(poses, states, strict=True)):
        o = field(st, "orientation_deg")
        if o is not None:
            ref = float(o) if ref is None else _near(float(o), ref)
            th_tr[k] = ref
        if p is not None:
            ref = float(p.orientation_deg) if ref is None else ref
            th_pose[k] = _near(float(p.orientation_deg), ref)
    def series(key: str) -> np.ndarray:
        """The states' ``key`` as floats, NaN where there is no track."""
        return np.array([np.nan if (v := field(st, key)) is None else v for st in states],
                        np.float64)

    w_tr, s_w = series("width_m"), series("sigma_width_m")
    measured = np.array([bool(field(st, "measured")) for st in states])
    has = np.array([p is not None and p.width_m is not None for p in poses])
    score = np.array([p.score if p is not None else np.nan for p in poses], np.float64)
    w_pose = np.array([p.width_m if p is not None and p.width_m is not None else np.nan
                       for p in poses], np.float64)
    used = has & (score >= floor)

    fig = Figure(figsize=(9, 6))
    axes = fig.subplots(2, 1, sharex=True)
    sc = None
    for ax, y_tr, y_pose, label in ((axes[0], th_tr, th_pose, "orientation (deg, unwrapped)"),
                                    (axes[1], w_tr, w_pose, "width (m)")):
        ax.scatter(t[has & ~used], y_pose[has & ~used], s=14, color="0.7",
                   label=f"pose under min_score {floor:g} (ignored)")
        sc = ax.scatter(t[used], y_pose[used], c=score[used], cmap="viridis", vmin=0, vmax=1,
                        s=22, label="pose (colour: score)")
        ax.plot(t, y_tr, ":", color="tab:orange", lw=1.5)
        ax.plot(t, np.where(measured, y_tr, np.nan), "-", color="tab:orange", lw=2.5,
                label="track (dotted: predicted)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[1].fill_between(t, w_tr - s_w, w_tr + s_w, color="tab:orange", alpha=0.2, lw=0,
                         label="track 1-sigma")
    axes[1].set_xlabel("time since the first frame (s)")
    axes[0].legend(loc="best", fontsize=8)
    n_tr = int(np.isfinite(w_tr).sum())
    fig.suptitle(title or f"{len(t)} frames: a pose in {int(has.sum())}, a track in {n_tr}",
                 fontsize=10)
    if sc is not None:
        fig.colorbar(sc, ax=axes, shrink=0.8, label="pose score")
    out = Path(path)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    return out


def cli(argv: list[str]) -> int:
    """``ledgepose track RESULTS.jsonl (--fps F | --times T.csv) --out TRACKED.jsonl``: the
    tracker over a ``ledgepose batch`` results file (frames in the order of their paths,
    ``--fps`` apart, or at the times of a ``file name, t_s`` CSV). Exit status 0, or 2 on a
    usage error (a missing or unreadable file, rows that are not batch rows, poses without
    metric fields, frames without a time, an existing ``--out`` without ``--overwrite``)."""
    import argparse
    import json
    import sys
    from dataclasses import replace
    from pathlib import Path

    from ledgepose.batch import UsageError, load_rows, read_times_file

    ap = argparse.ArgumentParser(
        prog="ledgepose track",
        description="Fuse the poses of a 'ledgepose batch' results file over time (run the "
                    "batch with --min-score 0 so that the tracker sees every pose).")
    ap.add_argument("results", metavar="RESULTS.jsonl", help="'ledgepose batch' output")
    when = ap.add_mutually_exclusive_group(required=True)
    when.add_argument("--fps", type=float,
                      help="frame rate of the sequence (frames in the order of their paths)")
    when.add_argument("--times", metavar="T.csv",
                      help="each frame's time: CSV rows 'file name, t_s' in seconds (a "
                           "header allowed; names as in 'ledgepose batch --altitude-file'); "
                           "for frames not evenly spaced")
    ap.add_argument("--out", required=True, metavar="TRACKED.jsonl",
                    help="one row per frame: path, t_s, track (null while no track)")
    ap.add_argument("--csv", metavar="F.csv", help="also write the rows as CSV")
    ap.add_argument("--plot", metavar="F.png",
                    help="also draw the orientation and width over time (poses and track)")
    ap.add_argument("--min-score", type=float, default=None, metavar="S",
                    help=f"the tracker's min_score (default {TrackerConfig().min_score})")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    a = ap.parse_args(argv)

    def fail(msg: str) -> int:
        print(f"ledgepose track: {msg}", file=sys.stderr)
        return 2

    src, dst = Path(a.results), Path(a.out)
    if not src.is_file():
        return fail(f"{src}: no such file")
    if dst.exists() and not a.overwrite:
        return fail(f"{dst} exists (use --overwrite to replace it)")
    for flag, value in (("--out", a.out), ("--csv", a.csv), ("--plot", a.plot)):
        if value and not Path(value).resolve().parent.is_dir():
            return fail(f"{flag} {value}: its folder does not exist")
    try:
        cfg = TrackerConfig() if a.min_score is None else replace(TrackerConfig(),
                                                                  min_score=a.min_score)
        rows = load_rows(src, repair=False)
        if not rows and src.stat().st_size:
            return fail(f"{src}: not a JSON Lines file of 'ledgepose batch' rows")
        lines = sum(1 for line in src.read_bytes().splitlines() if line.strip())
        if lines > len(rows):  # load_rows keeps the longest valid prefix
            print(f"ledgepose track: {src}: {lines - len(rows)} line(s) after row "
                  f"{len(rows)} are torn or not batch rows and were left out (a killed batch "
                  "leaves a torn last line; 'ledgepose batch --resume' repairs it)",
                  file=sys.stderr)
        times = read_times_file(a.times) if a.times else None
        out = track_rows(rows, a.fps, cfg, times=times)
    except (ValueError, TypeError, UsageError) as exc:
        return fail(str(exc))
    tmp = dst.with_name(dst.name + ".tmp")
    with open(tmp, "w") as f:
        for row in out:
            f.write(json.dumps(row) + "\n")
    tmp.replace(dst)
    if a.csv:
        _write_track_csv(out, Path(a.csv))
    if a.plot and not out:
        print(f"ledgepose track: {src}: no frames, no plot written", file=sys.stderr)
    elif a.plot:
        by_path = {r["path"]: r for r in rows}
        poses = [_pose_from_row(by_path[r["path"]], r["path"]) for r in out]
        plot_track([r["t_s"] for r in out], poses, [r["track"] for r in out], a.plot,
                   min_score=cfg.min_score, title=f"{src.name}: {len(out)} frames")
    n = sum(r["track"] is not None for r in out)
    m = sum(bool(r["track"] and r["track"]["measured"]) for r in out)
    print(f"tracked {len(out)} frames: a track in {n}, {m} with a pose folded in; "
          f"written: {dst}{f', {a.csv}' if a.csv else ''}"
          f"{f', {a.plot}' if a.plot and out else ''}")
    return 0


def _write_track_csv(rows: list[dict[str, Any]], path: Any) -> None:
    """``track_rows`` output as CSV (:data:`TRACK_CSV_COLUMNS`), via a temporary file."""
    import csv

    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRACK_CSV_COLUMNS)
        for r in rows:
            st = r["track"]
            if st is None:
                w.writerow([r["path"], r["t_s"]] + [""] * (len(TRACK_CSV_COLUMNS) - 2))
                continue
            cx, cy, cz = st["center_m"]
            w.writerow([r["path"], r["t_s"], st["orientation_deg"], st["orientation_rate_deg_s"],
                        st["width_m"], cx, cy, cz, st["sigma_orientation_deg"],
                        st["sigma_width_m"], int(st["measured"]), st["age_s"], st["hits"],
                        st["evidence"]])
    tmp.replace(path)
