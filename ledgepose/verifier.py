"""The pose verifier: how likely a pose the pipeline found is a right one (beyond the paper).

The pipeline's own score, detector score x geometry score, ranks the poses of one frame
well but separates right poses from wrong ones poorly: on 500 + 2000 rendered validation
frames (every camera preset in turn, seeds 820000..) a threshold on it that lets through at
most 2 % of the frames without a ledge keeps a right pose in 20.8 % of the frames with one
(31.6 % at <= 5 %); a threshold on the verifier's probability keeps 36.4 % (46.2 %). The
verifier is a small ensemble of perceptrons (five, from five training seeds; their mean
probability) over everything the pipeline knows about the
chosen pose (:data:`FEATURES`: both scores, every factor of the pair search, the detector's
angle against the pose's, the width against the expected range, the metric width and the
edge-fit uncertainties, how many candidates competed, the box's rank and size), trained
on rendered frames (``ledgepose train pose-verifier``, 18,000 frames) to say whether the
pose is right (orientation within 2 deg and width within 10 % of the truth; any pose on a
frame without a ledge is wrong). Its probability becomes ``LedgePose.score`` and
``PipelineConfig.min_score`` thresholds it. It re-scores; it does not choose: the pose the
detector x geometry score ranks first is still the one returned (choosing by the verifier
measured the same). The shipped threshold (0.496, the <= 2 % point on those frames) gave
44.3 % success and 3.0 % false poses on 300 + 300 Optris frames neither training nor the
threshold saw (seed 840000), and 39.0 % / 6 % on the pipeline bench's 300 + 100 (see the
README for the other sensors and the earlier verifiers: a single network trained on 6,000
frames, threshold 0.641, gave 27.2 % (44.8 %) on validation, 33.0 % / 2.3 % on the Optris
frames, 27.0 % / 4 % on the bench).

It needs the metric terms: without a camera and an altitude the pipeline keeps the
detector x geometry score. Shipped as ``models/weights/pose_verifier.json`` (plain JSON,
sha256 in ``manifest.json`` as ``pose_verifier``).
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FEATURES", "pose_features", "PoseVerifier", "default_verifier", "ship_verifier"]

_TERMS = ("centrality", "coverage", "prior", "width", "fit", "contrast", "homogeneity", "sides")

#: Inputs of the verifier, one row per pose.
FEATURES: tuple[str, ...] = (
    "log_det_score", "log_geo_score",          # the detector's and the pair search's scores
    *(f"log_{t}" for t in _TERMS),             # each factor of the search's score (0: absent)
    "support", "c", "bump",                    # stations passing, median contrast, polarity
    "wall_split", "box_guided",                # 1 when that correction moved an edge
    "angle_vs_detector_deg",                   # |pose angle - detector angle| (45: no angle)
    "log_w_over_lo", "log_hi_over_w",          # the pixel width inside the expected range
    "log_width_m", "log_sigma_orientation", "log_sigma_width_rel",
    "log_n_candidates",                        # pairs that passed Algorithm 1
    "rank",                                    # the detection's rank in the frame (0 best)
    "log_box_area_frac",                       # the box against the frame
)


def _log(v: float, floor: float = 1e-9) -> float:
    return math.log(max(float(v), floor))


def _term(terms: dict[str, Any], key: str, default: float) -> float:
    v = terms.get(key)
    return default if v is None else float(np.ravel(v)[0])


def pose_features(detection: Any, pose: Any, pair: Any, width_range_px: tuple[float, float],
                  rank: int, frame_hw: tuple[int, int]) -> np.ndarray | None:
    """``(len(FEATURES),)`` float64 features of one pose, or ``None`` when the pose has no
    metric width (no camera / altitude) or a non-finite value and cannot be verified.

    Args:
        detection: the :class:`ledgepose.types.Detection` the pose was found in.
        pose: the :class:`ledgepose.types.LedgePose` (its score is not read: the
            detector's and the search's scores come from ``detection`` and ``pair``).
        pair: the search's :class:`ledgepose.geometry.search.LedgePair`.
        width_range_px: the expected pixel width range the search used.
        rank: the detection's index among the frame's searched detections.
        frame_hw: ``(H, W)`` of the frame.
    """
    if pose is None or pose.width_m is None or pair is None:
        return None
    t = pair.terms
    f = [_log(detection.score, 1e-6), _log(pair.score)]
    f += [_log(_term(t, k, 1.0)) for k in _TERMS]
    f += [_term(t, "support", 0.0), _term(t, "c", 0.0), abs(_term(t, "polarity", 0.0)),
          float("wall_split" in t), float("box_guided" in t)]
    if detection.angle_deg is None or not math.isfinite(float(detection.angle_deg)):
        da = 45.0
    else:
        da = abs((pose.orientation_deg - float(detection.angle_deg) + 90.0) % 180.0 - 90.0)
    lo, hi = max(float(width_range_px[0]), 1e-3), max(float(width_range_px[1]), 1e-3)
    w = max(float(pose.width_px), 1e-3)
    f += [da, math.log(w / lo), math.log(hi / w)]
    wm = max(float(pose.width_m), 1e-4)
    sig_o = pose.sigma_orientation_deg if pose.sigma_orientation_deg is not None else 1.0
    sig_w = pose.sigma_width_m if pose.sigma_width_m is not None else wm
    f += [math.log(wm), _log(sig_o, 1e-6), _log(sig_w) - math.log(wm)]
    f += [math.log(max(int(pair.n_candidates), 1)), float(rank)]
    b = detection.box
    area = max((b[2] - b[0]) * (b[3] - b[1]), 1.0)
    f.append(math.log(area / float(frame_hw[0] * frame_hw[1])))
    x = np.array(f, np.float64)
    return x if np.isfinite(x).all() else None


class PoseVerifier:
    """One-hidden-layer perceptrons over :data:`FEATURES`: ``P(the pose is right)``.

    An ensemble of ``K`` such networks (the same data, ``K`` training seeds) gives the mean
    of their probabilities; ``K = 1`` is a single network. On the 500 + 2000 validation
    frames single networks of six seeds kept a right pose in 27.2-33.0 % of the ledge
    frames at <= 2 % false poses and the mean of five 32.2 % (the shipped file records its
    own numbers in ``meta``).

    Args:
        mean, std: ``(F,)`` feature normalisation.
        w1 ``(F, H)`` or ``(K, F, H)``, b1 ``(H,)`` / ``(K, H)``, w2 ``(H,)`` / ``(K, H)``, b2
            scalar / ``(K,)``: the weights (ReLU hidden layer, logistic output) of one
            network or of ``K``.
        features: the feature names the weights were trained with (must equal
            :data:`FEATURES`).
        threshold: the probability a pose must reach to be returned by default (chosen on
            tuning frames for few false poses; ``PipelineConfig.min_score`` overrides it).
        meta: the training recipe and measured numbers (kept in the JSON).
    """

    def __init__(self, mean: Any, std: Any, w1: Any, b1: Any, w2: Any, b2: Any,
                 features: tuple[str, ...] = FEATURES, meta: dict[str, Any] | None = None,
                 threshold: float = 0.5):
        if tuple(features) != FEATURES:
            raise ValueError(f"pose verifier was trained on features {list(features)}, this "
                             f"version computes {list(FEATURES)}")
        self.mean, self.std = np.asarray(mean, np.float64), np.asarray(std, np.float64)
        w1, b1 = np.asarray(w1, np.float64), np.asarray(b1, np.float64)
        w2, b2 = np.asarray(w2, np.float64), np.asarray(b2, np.float64)
        if w1.ndim == 2:  # one network: add the member axis
            w1, b1, w2, b2 = w1[None], b1[None], w2[None], b2.reshape(1)
        self.w1, self.b1, self.w2, self.b2 = w1, b1, w2, b2
        f = len(FEATURES)
        k, h = b1.shape if b1.ndim == 2 else (0, 0)
        if k == 0 or self.mean.shape != (f,) or self.std.shape != (f,) \
                or w1.shape != (k, f, h) or w2.shape != (k, h) or b2.shape != (k,):
            raise ValueError(f"pose verifier weights have inconsistent shapes: mean "
                             f"{self.mean.shape}, w1 {w1.shape}, b1 {b1.shape}, "
                             f"w2 {w2.shape}, b2 {b2.shape}")
        if not 0.0 <= float(threshold) <= 1.0:
            raise ValueError(f"pose verifier threshold must lie in [0, 1], got {threshold}")
        self.threshold = float(threshold)
        self.meta = meta or {}

    @property
    def members(self) -> int:
        """How many networks the verifier averages."""
        return int(self.b2.shape[0])

    @property
    def hidden(self) -> int:
        """Hidden units per network."""
        return int(self.b1.shape[1])

    def member_logits(self, x: np.ndarray) -> np.ndarray:
        """``(N, F)`` (or ``(F,)``) features -> ``(K, N)`` (or ``(K,)``) logits per network."""
        x = np.asarray(x, np.float64)
        z = (np.atleast_2d(x) - self.mean) / self.std
        hid = np.maximum(np.einsum("nf,kfh->knh", z, self.w1) + self.b1[:, None, :], 0.0)
        out = np.einsum("knh,kh->kn", hid, self.w2) + self.b2[:, None]
        return out[:, 0] if x.ndim == 1 else out

    def logits(self, x: np.ndarray) -> np.ndarray:
        """The logit of :meth:`__call__`'s probability (for one network, its output)."""
        p = np.clip(self(x), 1e-22, 1.0 - 1e-16)
        return np.log(p) - np.log1p(-p)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Probability that each pose is right, in [0, 1] (the mean over the networks):
        ``(N, F)`` -> ``(N,)``, ``(F,)`` -> scalar."""
        p = 1.0 / (1.0 + np.exp(-np.clip(self.member_logits(x), -50.0, 50.0)))
        return p.mean(0)

    def to_dict(self) -> dict[str, Any]:
        if self.members == 1:  # the one-network layout (files written before ensembles)
            w = {"w1": self.w1[0].tolist(), "b1": self.b1[0].tolist(),
                 "w2": self.w2[0].tolist(), "b2": float(self.b2[0])}
        else:
            w = {"w1": self.w1.tolist(), "b1": self.b1.tolist(), "w2": self.w2.tolist(),
                 "b2": self.b2.tolist()}
        return {"features": list(FEATURES), "mean": self.mean.tolist(),
                "std": self.std.tolist(), **w, "threshold": self.threshold,
                "meta": self.meta}

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> PoseVerifier:
        """Read a verifier JSON; ``ValueError`` naming the file when it is missing or bad."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
            return cls(d["mean"], d["std"], d["w1"], d["b1"], d["w2"], d["b2"],
                       tuple(d["features"]), d.get("meta"), float(d.get("threshold", 0.5)))
        except FileNotFoundError:
            raise ValueError(f"pose verifier file not found: {path}") from None
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ValueError) and "trained on features" in str(exc):
                raise
            raise ValueError(f"pose verifier file {path} is not a verifier JSON: {exc}") \
                from None


@functools.lru_cache(maxsize=1)
def default_verifier() -> PoseVerifier | None:
    """The shipped verifier (``models/weights/pose_verifier.json``, sha256 listed as
    ``pose_verifier`` in ``manifest.json``), or ``None`` if none is shipped.

    Raises:
        ValueError: the file fails the manifest's sha256 (corrupt or modified).
    """
    from ledgepose.weights import listed_file

    path = listed_file("pose_verifier", "pose_verifier.json", "pose verifier weights")
    return None if path is None else PoseVerifier.load(path)


def ship_verifier(path: str | Path, out_dir: str | Path | None = None) -> Path:
    """Copy a verifier JSON into the weights folder as ``pose_verifier.json`` and list it
    (sha256, recipe, measured numbers) as ``pose_verifier`` in ``manifest.json``."""
    from ledgepose.weights import ship_listed_file, weights_dir

    verifier = PoseVerifier.load(path)
    dst = ship_listed_file(path, Path(out_dir) if out_dir else weights_dir(),
                           "pose_verifier.json", "pose_verifier",
                           {"hidden": verifier.hidden, "members": verifier.members,
                            "threshold": verifier.threshold,
                            "features": list(FEATURES),
                            "training": verifier.meta.get("command"),
                            "validation": verifier.meta.get("validation")})
    default_verifier.cache_clear()
    return dst
