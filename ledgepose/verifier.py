"""The pose verifier: how likely a pose the pipeline found is a right one (beyond the paper).

The pipeline's own score, detector score x geometry score, ranks the poses of one frame
well but separates right poses from wrong ones poorly: on 500 + 2000 rendered validation
frames (every camera preset in turn, seeds 820000..) a threshold on it that lets through at
most 2 % of the frames without a ledge keeps a right pose in 20.8 % of the frames with one
(31.6 % at <= 5 %); a threshold on the feature verifier's probability keeps 36.4 % (46.2 %).
The feature verifier (:class:`PoseVerifier`) is a small ensemble of perceptrons (five, from
five training seeds; their mean probability) over everything the pipeline knows about the
chosen pose (:data:`FEATURES`: both scores, every factor of the pair search, the detector's
angle against the pose's, the width against the expected range, the metric width and the
edge-fit uncertainties, how many candidates competed, the box's rank and size), trained
on rendered frames (``ledgepose train pose-verifier``, 18,000 frames) to say whether the
pose is right (orientation within 2 deg and width within 10 % of the truth; any pose on a
frame without a ledge is wrong). Its probability becomes ``LedgePose.score`` and
``PipelineConfig.min_score`` thresholds it. It re-scores; it does not choose: the pose the
detector x geometry score ranks first is still the one returned (choosing by the verifier
measured the same). Its threshold (0.496, the <= 2 % point on those frames) gave
44.3 % success and 3.0 % false poses on 300 + 300 Optris frames neither training nor the
threshold saw (seed 840000), and 39.0 % / 6 % on the pipeline bench's 300 + 100 (see
``docs/RESULTS.md`` for the other sensors and the earlier verifiers: a single network
trained on 6,000 frames, threshold 0.641, gave 27.2 % (44.8 %) on validation, 33.0 % /
2.3 % on the Optris frames, 27.0 % / 4 % on the bench).

**The patch verifier** (:class:`PatchPoseVerifier`, ``ledgepose train pose-verifier
--patch``; the shipped one since 2026-12-18) also looks at the pose: small CNNs
(:mod:`ledgepose.models.pose_verifier`) read its *strip patch* (:func:`strip_patch`: the
frame resampled across and along the two edges, two widths of context beyond each) beside
the same features, and their probability is combined with the perceptrons' (geometric
mean). The features say how well the pair search liked the pair; the patch shows what lies
on either side of it (a roof and the ground far below, or roof on both sides as for a pipe
or a seam). On 500 + 2000 rendered frames neither training nor the threshold saw (seed
880000, every preset in turn), at the threshold chosen for <= 2 % false poses on the
validation frames: 41.2 % success at 2.3 % false poses, against 37.8 % (2.4 %) for the
perceptrons alone refit on the same poses and 37.2 % (2.5 %) for the earlier shipped ones;
at <= 5 % and 10 % the gain is smaller (49.8 against 49.6 %, 56.8 against 56.2 %). The
numbers of the shipped file are in its ``meta`` and in ``manifest.json``.

**The wide patch** (``train pose-verifier --patch``, ``--no-wide`` to leave it out; shipped
since 2026-12-20): the
networks read a second channel, the same resampling with six widths and 24 px of context
beyond each edge (:data:`WIDE_CONTEXT`), so that they see how far the surfaces beside the
strip reach (a roof on one side and the ground on the other, or the same ground on both
sides of a walkway or a road, the likeliest poses on frames without a ledge). On the
pipeline's tuning frames (seed 800000, 300 + 300, the pipeline choosing between two pairs)
it returned 153 right poses and 6 false against 142 and 10 for the strip patch alone; on
500 + 2000 held-out frames (seed 880000, the best pair's poses) at 10 / 20 / 40 false poses
it keeps 146 / 185 / 222 right poses against 91 / 146 / 190 (``docs/RESULTS.md``,
"Pipeline end to end").
:attr:`PatchPoseVerifier.contexts` says which patches a file reads; files from before read
the strip patch alone and load as they did.

**Three times the frames** (shipped since the twenty-second session): the same recipe on
54,000 frames (``--n 18000 --negatives 36000``, 33,022 poses) with 1000 + 4000 validation
frames for the threshold (0.429). On 1000 + 1000 new frames through the pipeline (seed
960000) 577 right poses and 22 false against 526 and 29 for the 18,000-frame file, and at
20 false poses 566 right against 484 (``docs/RESULTS.md``, "Pipeline end to end").

**Six times the frames** (the twenty-third session): the same recipe on 108,000 frames
(``--n 36000 --negatives 72000 --seed 1600000``, 66,305 poses), the same 1000 + 4000
validation frames: 49.2 % success at <= 2 % false poses there against 46.4 %, threshold
0.410. On the 1000 + 1000 frames (with the detector's near-axis threshold) 596 right and 24
false against 582 and 22, at 10 / 20 / 30 false poses 516 / 581 / 614 right against 474 /
570 / 599 (``docs/RESULTS.md``, "Pipeline end to end").

**Fitted on the poses of the detector it ships with** (the twenty-fourth session): the
same recipe and frames with the detector fine-tuned without rescore
(``--detector``; 90,163 poses, as that detector passes more boxes), threshold 0.393; on the
same validation frames 51.6 % success at <= 2 % false poses against 49.2 %. A verifier reads
the detector's score among its features, so a new detector needs a refit on its own poses
(with the last verifier the fine-tuned detector gave 188 right and 23 false poses on the
tuning frames, with its refit 180 and 12, against 176 and 11 before). On the 1000 + 1000
frames 622 right and 27 false against 596 and 24, at 10 / 20 / 30 false poses 546 / 602 /
630 right against 516 / 581 / 614, choosing between two pairs of a box (among three, the
default since, 636 and 28; README, "Pipeline end to end").

**Refitted on the poses of the current geometry stage** (shipped since the twenty-sixth
session): the same recipe, frames and detector, the poses now from the stage with the
cross-section re-ranking (:mod:`ledgepose.geometry.cross_section`), threshold 0.420; on the
validation frames 59.8 % success at <= 2 % false poses (the last file's 51.6 % was on poses
of the stage before). Through the pipeline, every pose returned and counted at each file's
threshold: tuning frames (seed 800000) 199 right / 11 false against 191 / 11, held out
(950000) 195 / 8 against 189 / 9, the 1000 + 1000 frames 664 / 28 against 646 / 29; on
all 1600 + 1600, at 8 / 16 / 24 / 41 / 64 false poses, 804 / 917 / 990 / 1045 / 1086 right
against 706 / 877 / 935 / 998 / 1063 (``docs/experiments/s26/eval.sh new``).

**Its threshold chosen again** (twenty-seventh session; the weights unchanged): the
validation frames cycle all five sensors, and on frames of the three 382x288 ones 0.420
let through 2.7-3.7 % false poses. By the same rule (the lowest threshold letting through
at most 2 % of the frames without a ledge) on the tuning frames of the pipeline bench's
kind (seeds 800000 and 950000, 300 + 300 each, every pose returned) it is 0.501: there
62.7 % right / 2.0 % false against 65.5 / 3.2 %, and on 1000 + 1000 held-out frames (seed
960000) 63.7 / 1.8 % against 66.8 / 2.8 % (``docs/experiments/s27/retune.py``; recorded as
``threshold_choice`` in the file and the manifest).

It needs the metric terms: without a camera and an altitude the pipeline keeps the
detector x geometry score. Shipped as the file the ``pose_verifier`` entry of
``models/weights/manifest.json`` names (``pose_verifier.pt``, a torch file read with
``weights_only=True``, or ``pose_verifier.json`` for a feature verifier), with its sha256.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FEATURES", "PATCH_HW", "STRIP_CONTEXT", "WIDE_CONTEXT", "pose_features",
           "strip_patch", "context_patches", "PoseVerifier",
           "PatchPoseVerifier", "load_verifier", "default_verifier", "ship_verifier"]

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
                  rank: int, frame_hw: tuple[int, int],
                  fit_sigmas: tuple[float, float] | None = None) -> np.ndarray | None:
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
        fit_sigmas: ``(sigma_orientation_deg, sigma_width_m)`` of the pose under the edge
            fit's own noise (geometry's debug ``fit_sigmas``; :func:`ledgepose.pipeline.box_poses`
            gives them beside each pose): the verifiers were fitted on these, the pose's
            sigmas before their calibration (thirty-sixth session). ``None``: the pose's own
            sigmas.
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
    sig_o, sig_w = fit_sigmas if fit_sigmas is not None else (pose.sigma_orientation_deg,
                                                              pose.sigma_width_m)
    sig_o = sig_o if sig_o is not None else 1.0
    sig_w = sig_w if sig_w is not None else wm
    f += [math.log(wm), _log(sig_o, 1e-6), _log(sig_w) - math.log(wm)]
    f += [math.log(max(int(pair.n_candidates), 1)), float(rank)]
    b = detection.box
    area = max((b[2] - b[0]) * (b[3] - b[1]), 1.0)
    f.append(math.log(area / float(frame_hw[0] * frame_hw[1])))
    x = np.array(f, np.float64)
    return x if np.isfinite(x).all() else None


def _threshold(v: Any) -> float:
    """A verifier's threshold, checked to be a probability."""
    if not 0.0 <= float(v) <= 1.0:
        raise ValueError(f"pose verifier threshold must lie in [0, 1], got {v}")
    return float(v)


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
        self.threshold = _threshold(threshold)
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
    def from_dict(cls, d: dict[str, Any]) -> PoseVerifier:
        """The verifier :meth:`to_dict` describes."""
        return cls(d["mean"], d["std"], d["w1"], d["b1"], d["w2"], d["b2"],
                   tuple(d["features"]), d.get("meta"), float(d.get("threshold", 0.5)))

    @classmethod
    def load(cls, path: str | Path) -> PoseVerifier:
        """Read a verifier JSON; ``ValueError`` naming the file when it is missing or bad."""
        path = Path(path)
        try:
            return cls.from_dict(json.loads(path.read_text()))
        except FileNotFoundError:
            raise ValueError(f"pose verifier file not found: {path}") from None
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ValueError) and "trained on features" in str(exc):
                raise
            raise ValueError(f"pose verifier file {path} is not a verifier JSON: {exc}") \
                from None


#: ``(rows, cols)`` of a pose's strip patch (:func:`strip_patch`).
PATCH_HW: tuple[int, int] = (40, 32)

#: ``(k, px)`` context of the strip patch: ``k w + px`` pixels beyond each edge.
STRIP_CONTEXT: tuple[float, float] = (2.0, 8.0)

#: The wide patch's context (the second patch channel of the shipped verifier).
WIDE_CONTEXT: tuple[float, float] = (6.0, 24.0)


def strip_patch(frame: np.ndarray, edges: Any, nadir_px: Any,
                hw: tuple[int, int] = PATCH_HW,
                context: tuple[float, float] = STRIP_CONTEXT) -> np.ndarray:
    """``(rows, cols)`` float32 strip patch of a pose: ``frame`` resampled (bilinear, border
    replicated) into the pose's own frame, so that every pose looks alike whatever its
    angle, length and width.

    Columns run along the overlap of the two edges; rows run across them, from ``k w + px``
    pixels beyond one edge to as far beyond the other (``w`` the pixel width, ``(k, px) =
    context``, by default ``2 w + 8``), starting on the side that faces ``nadir_px`` (so a
    wall, which a nadir camera sees on the nadir side because its foot is farther from the
    camera, is always in the upper rows). The values are the frame's own (not normalised;
    the patch verifier standardises each patch, so the frame's units do not matter).

    Args:
        frame: ``(H, W)`` scalar frame the pose was measured in (raw pixels).
        edges: ``(2, 4)`` the pose's two edges ``x1, y1, x2, y2`` in the same pixels (the
            geometry stage's ``edges_raw``).
        nadir_px: ``(u, v)`` of the nadir point in the same pixels (for a level camera the
            principal point).
        hw: ``(rows, cols)`` of the patch.
        context: ``(k, px)``: the rows reach ``k w + px`` pixels beyond each edge
            (:data:`STRIP_CONTEXT`; :data:`WIDE_CONTEXT` for the wide patch).
    """
    from ledgepose.geometry.ranker import sample_strips

    rows, cols = hw
    e = np.asarray(edges, np.float64).reshape(2, 4)
    d = e[:, 2:] - e[:, :2]
    d = d / (np.linalg.norm(d, axis=1, keepdims=True) + 1e-12)
    if d[0] @ d[1] < 0:
        d[1] = -d[1]
    t = d.mean(0)
    t = t / (np.linalg.norm(t) + 1e-12)
    n = np.array([-t[1], t[0]])
    rho = 0.5 * (e[:, :2] + e[:, 2:]) @ n
    s = np.stack([e[:, :2] @ t, e[:, 2:] @ t], 1)
    s0, s1 = s.min(1).max(), s.max(1).min()
    if s1 - s0 < 4:  # edges that barely overlap: their whole extent
        s0, s1 = s.min(), s.max()
    lo, hi = rho.min(), rho.max()
    margin = float(context[0]) * max(hi - lo, 1.0) + float(context[1])
    r = np.linspace(lo - margin, hi + margin, rows)
    if n @ np.asarray(nadir_px, np.float64).reshape(2) > 0.5 * (lo + hi):
        r = r[::-1]
    return sample_strips(frame, t[None], np.linspace(s0, s1, cols)[None], r[None])[0]


def context_patches(frame: np.ndarray, edges: Any, nadir_px: Any,
                    contexts: Any = (STRIP_CONTEXT,)) -> np.ndarray:
    """One pose's :func:`strip_patch` at each ``(k, px)`` of ``contexts``: ``(rows, cols)``
    for one context, ``(C, rows, cols)`` for more (what a :class:`PatchPoseVerifier` with
    those contexts reads)."""
    ps = [strip_patch(frame, edges, nadir_px, PATCH_HW, tuple(c)) for c in contexts]
    return ps[0] if len(ps) == 1 else np.stack(ps)


def standardize_patches(patches: np.ndarray) -> np.ndarray:
    """``(N, rows, cols)`` strip patches -> ``(N, 1, rows, cols)`` float32, each to zero mean
    and unit standard deviation (+ 1e-3): the patch verifier's input; ``(N, C, rows,
    cols)`` (one channel per context) -> the same shape, each channel on its own."""
    p = np.asarray(patches, np.float32)
    if p.ndim == 3:
        p = p[:, None]
    if p.ndim != 4:
        raise ValueError(f"patches must have shape (N, rows, cols) or (N, C, rows, cols), "
                         f"got {p.shape}")
    p = p - p.mean(axis=(2, 3), keepdims=True)
    return p / (p.std(axis=(2, 3), keepdims=True) + 1e-3)


class PatchPoseVerifier:
    """The verifier's job done by :class:`ledgepose.models.pose_verifier.PoseVerifierNet`
    networks, which also read each pose's strip patch (:func:`strip_patch`): the mean of
    their probabilities, or with a ``companion`` (a :class:`PoseVerifier` over the same
    features) the geometric mean of that and the companion's probability.

    The two err on different poses: on 500 + 2000 held-out rendered frames (seed 880000,
    every preset in turn; thresholds chosen on the validation frames for <= 2 % false
    poses) the feature verifier alone kept a right pose in 37.8 % of the ledge frames at
    2.4 % false poses, the four shipped patch networks alone in 39.6 % (2.5 %), their
    geometric mean (the shipped file) in 41.2 % (2.3 %).

    Args:
        nets: the networks (put in eval mode), one or more.
        mean, std: ``(F,)`` feature normalisation.
        threshold: as :class:`PoseVerifier`'s.
        meta: the training recipe and measured numbers (kept in the file).
        companion: optional :class:`PoseVerifier` combined as above (kept in the file).
        contexts: the strip contexts ``(k, px)`` the networks read, one patch channel
            each (:meth:`patch`): ``(STRIP_CONTEXT,)`` (default, files from before the
            wide patch, or ``train pose-verifier --patch --no-wide``) or
            ``(STRIP_CONTEXT, WIDE_CONTEXT)`` (``train pose-verifier --patch``).
        runtime: ``"onnx"`` (default): the networks run in onnxruntime, one thread,
            exported to one graph on the first call (about 5 x faster than torch eager on
            one pose: the pipeline scores one or two per frame); ``"torch"``: eager torch.
            The two agree to about 1e-6. Should the export or onnxruntime fail, the
            verifier warns and runs in torch.
    """

    #: the pipeline passes each pose's strip patch.
    needs_patch = True

    def __init__(self, nets: list[Any], mean: Any, std: Any, threshold: float = 0.5,
                 meta: dict[str, Any] | None = None,
                 companion: PoseVerifier | None = None, runtime: str = "onnx",
                 contexts: Any = (STRIP_CONTEXT,)) -> None:
        if companion is not None and not isinstance(companion, PoseVerifier):
            raise TypeError(f"companion must be a PoseVerifier or None, got "
                            f"{type(companion).__name__}")
        if runtime not in ("onnx", "torch"):
            raise ValueError(f"runtime must be 'onnx' or 'torch', got {runtime!r}")
        self.runtime = runtime
        self._runner: Any = None
        self.companion = companion
        self.nets = [net.eval() for net in nets]
        self.mean, self.std = np.asarray(mean, np.float64), np.asarray(std, np.float64)
        if not self.nets:
            raise ValueError("a patch pose verifier needs at least one network")
        if self.mean.shape != (len(FEATURES),) or self.std.shape != self.mean.shape:
            raise ValueError(f"patch pose verifier normalisation has shape {self.mean.shape}, "
                             f"{self.std.shape}; expected ({len(FEATURES)},)")
        self.threshold = _threshold(threshold)
        self.meta = meta or {}
        try:
            self.contexts = tuple((float(k), float(px)) for k, px in contexts)
        except (TypeError, ValueError):
            raise ValueError(f"contexts must be (k, px) pairs, got {contexts!r}") from None
        if not self.contexts:
            raise ValueError("contexts must name at least one (k, px) strip context")
        chans = {int(net.config.get("in_channels", 1)) for net in self.nets}
        if chans != {len(self.contexts)}:
            raise ValueError(f"the networks read {sorted(chans)} patch channel(s) but "
                             f"{len(self.contexts)} context(s) were given")

    @property
    def members(self) -> int:
        """How many networks the verifier averages."""
        return len(self.nets)

    def patch(self, frame: np.ndarray, edges: Any, nadir_px: Any) -> np.ndarray:
        """What the networks read of one pose (:func:`strip_patch` at each of
        :attr:`contexts`): ``(rows, cols)`` for one context, ``(C, rows, cols)`` for more."""
        return context_patches(frame, edges, nadir_px, self.contexts)

    def __call__(self, x: np.ndarray, patches: np.ndarray) -> np.ndarray:
        """Probability that each pose is right (the mean over the networks, with a
        companion its geometric mean with the companion's): ``(N, F)`` features + ``(N,
        rows, cols)`` patches (:func:`strip_patch`; ``(N, C, rows, cols)`` with several
        :attr:`contexts`, as :meth:`patch` gives) -> ``(N,)``; ``(F,)`` + one pose's patch
        -> scalar."""
        import torch

        x = np.asarray(x, np.float64)
        one = x.ndim == 1
        z = ((np.atleast_2d(x) - self.mean) / self.std).astype(np.float32)
        p = np.asarray(patches, np.float32)
        pt = standardize_patches(p[None] if one else p)
        if pt.shape[1:] != (len(self.contexts), *PATCH_HW):
            raise ValueError(f"patches must be {len(self.contexts)} channel(s) of "
                             f"{PATCH_HW} per pose, got shape {p.shape}")
        runner = self._onnx() if self.runtime == "onnx" else None
        if runner is not None:
            out = runner.run({"patches": pt, "features": z})[0].astype(np.float64)
        else:
            with torch.inference_mode():
                prob = self._ensemble()(torch.from_numpy(pt), torch.from_numpy(z))
            out = prob.double().numpy()
        if self.companion is not None:
            out = np.sqrt(out * np.atleast_1d(self.companion(np.atleast_2d(x))))
        return out[0] if one else out

    def _ensemble(self) -> Any:
        from ledgepose.models.pose_verifier import PoseVerifierEnsemble

        # in eval mode, so that exporting it (which restores the mode) leaves the nets so
        return PoseVerifierEnsemble(self.nets).eval()

    def _onnx(self) -> Any:
        """The networks as one onnxruntime session (exported once, on the first call), or
        None when that fails: the verifier then runs in torch, with a warning."""
        if self._runner is None:
            from ledgepose.export import session_or_none

            self._runner = session_or_none(self._ensemble(), "pose_verifier.onnx",
                                           (1, len(self.contexts), *PATCH_HW), "patches",
                                           ("probability",), "pose verifier",
                                           more_inputs={"features": (1, len(FEATURES))})
            if self._runner is None:
                self.runtime = "torch"
        return self._runner

    def save(self, path: str | Path) -> None:
        import torch

        torch.save({"kind": "pose_patch_verifier", "features": list(FEATURES),
                    "patch_hw": list(PATCH_HW), "config": self.nets[0].config,
                    # each network's own layout (the networks of one file may differ)
                    "configs": [net.config for net in self.nets],
                    "state_dicts": [net.state_dict() for net in self.nets],
                    "mean": self.mean.tolist(), "std": self.std.tolist(),
                    "threshold": self.threshold, "meta": self.meta,
                    "companion": None if self.companion is None else self.companion.to_dict(),
                    "contexts": [list(c) for c in self.contexts]},
                   path)

    @classmethod
    def load(cls, path: str | Path) -> PatchPoseVerifier:
        """Read a patch verifier file (``weights_only``); ``ValueError`` naming the file when
        it is missing, not a patch verifier, or made for other features or patches."""
        from ledgepose.models.pose_verifier import PoseVerifierNet
        from ledgepose.weights import read_torch_kind

        d = read_torch_kind(path, "pose_patch_verifier", "patch pose verifier", FEATURES,
                            PATCH_HW)
        # files written before each network's layout was kept hold the first's alone
        configs = d.get("configs") or [d["config"]] * len(d["state_dicts"])
        if len(configs) != len(d["state_dicts"]):
            raise ValueError(f"{path}: {len(configs)} network layouts for "
                             f"{len(d['state_dicts'])} networks")
        nets = []
        for i, (cfg, sd) in enumerate(zip(configs, d["state_dicts"], strict=True)):
            net = PoseVerifierNet.from_config(cfg)
            try:
                net.load_state_dict(sd)
            except RuntimeError as exc:
                lines = str(exc).splitlines()   # torch's first line names only the class
                raise ValueError(f"{path}: network {i + 1}'s weights do not fit its layout "
                                 f"{cfg}: {lines[-1].strip()}") from None
            nets.append(net)
        comp = d.get("companion")
        try:
            return cls(nets, d["mean"], d["std"], float(d.get("threshold", 0.5)), d.get("meta"),
                       None if comp is None else PoseVerifier.from_dict(comp),
                       contexts=d.get("contexts", [STRIP_CONTEXT]))
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None


def load_verifier(path: str | Path) -> PoseVerifier | PatchPoseVerifier:
    """A verifier file: ``.json`` a :class:`PoseVerifier`, anything else (``.pt``) a
    :class:`PatchPoseVerifier`."""
    return PoseVerifier.load(path) if Path(path).suffix == ".json" \
        else PatchPoseVerifier.load(path)


@functools.lru_cache(maxsize=1)
def default_verifier() -> PoseVerifier | PatchPoseVerifier | None:
    """The shipped verifier (the file listed as ``pose_verifier`` in
    ``models/weights/manifest.json``, with its sha256), or ``None`` if none is shipped.

    Raises:
        ValueError: the file fails the manifest's sha256 (corrupt or modified).
    """
    from ledgepose.weights import listed_file

    path = listed_file("pose_verifier", "pose_verifier.json", "pose verifier weights")
    return None if path is None else load_verifier(path)


def ship_verifier(path: str | Path, out_dir: str | Path | None = None) -> Path:
    """Copy a verifier file into the weights folder (``pose_verifier.json`` for a
    :class:`PoseVerifier`, ``pose_verifier.pt`` for a :class:`PatchPoseVerifier`) and list
    it (sha256, recipe, measured numbers) as ``pose_verifier`` in ``manifest.json``; the
    other kind's file, if shipped before, is removed."""
    from ledgepose.weights import ship_listed_file, weights_dir

    verifier = load_verifier(path)
    out = Path(out_dir) if out_dir else weights_dir()
    name = "pose_verifier.json" if isinstance(verifier, PoseVerifier) else "pose_verifier.pt"
    fields: dict[str, Any] = {"members": verifier.members, "threshold": verifier.threshold,
                              "features": list(FEATURES)}
    if isinstance(verifier, PoseVerifier):
        fields["hidden"] = verifier.hidden
    else:
        fields["patch_hw"] = list(PATCH_HW)
        fields["contexts"] = [list(c) for c in verifier.contexts]
        fields["network"] = verifier.nets[0].config
        if any(net.config != verifier.nets[0].config for net in verifier.nets):
            fields["networks"] = [net.config for net in verifier.nets]
        fields["companion_members"] = None if verifier.companion is None \
            else verifier.companion.members
    fields.update({"training": verifier.meta.get("command"),
                   "validation": verifier.meta.get("validation")})
    if verifier.meta.get("threshold_choice"):  # a threshold chosen after the fit, on other frames
        fields["threshold_choice"] = verifier.meta["threshold_choice"]
    dst = ship_listed_file(path, out, name, "pose_verifier", fields)
    other = out / ("pose_verifier.pt" if name.endswith(".json") else "pose_verifier.json")
    if other.is_file() and other.resolve() != Path(path).resolve():
        other.unlink()
    default_verifier.cache_clear()
    return dst
