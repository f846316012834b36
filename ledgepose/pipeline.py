"""``LedgePoseEstimator``: the detector and the geometry stage composed, one frame end to end.

Per frame::

    frame -> one scalar channel (uint16 counts | uint8 | float degC | palette RGB; numpy or
             torch) -> detector (boxes + axis-angle prior, best first)
          -> box refiner (:mod:`ledgepose.models.ledge_refiner`, when shipped): each of the
             best few boxes re-measured on a full-resolution crop, so that it is tight
          -> for the best few boxes: ledgepose.geometry.estimate(frame, box, camera,
             altitude_m, attitude_deg, prior_deg=detection.angle_deg), which searches the
             box grown by a margin (GeometryConfig.crop_margin_*) and re-ranks the pair
             search's best pairs on the crop's cross-section (GeometryConfig.cross_section)
          -> score = detector score x geometry score; the best pose (or all of them)

The pipeline composes the stages; it re-implements none of them. Its default geometry config
(:func:`default_geometry_config`) searches a wider margin around the box than geometry's own
default and trusts the box's tightness less: a detector box is a regression, and an edge on
or just outside the box border would otherwise be cut by the crop (LSD also needs a few
pixels of context either side of an edge).
The detector box itself (not the grown crop) goes to the pair search, which scores how well
a pair explains the box.

Timing: every call fills :attr:`LedgePoseEstimator.last_timings`, milliseconds per stage
(``preprocess``, ``detector``, ``box_refiner``, ``segments``, ``merge``, ``search``, ``refine``,
``projection``, ``geometry`` (all geometry stages), ``total``). For :meth:`batch` the values
are per frame (means over the frames of the call).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from ledgepose.camera import Camera
from ledgepose.checks import as_numpy_frame, check_positive, describe
from ledgepose.io import to_scalar
from ledgepose.types import Detection, LedgePose

__all__ = [
    "PipelineConfig", "LedgePoseEstimator", "PipelineDebug", "STAGES", "same_ledge",
    "default_geometry_config", "UNVERIFIED_MIN_SCORE", "box_poses",
]

# Stage names of ``last_timings`` (ms), in pipeline order.
STAGES: tuple[str, ...] = (
    "preprocess", "detector", "box_refiner", "segments", "merge", "search", "refine",
    "projection",
)
_GEOMETRY_STAGES = STAGES[3:]


class _Detector(Protocol):
    def __call__(self, frame: np.ndarray) -> list[Detection]: ...


#: Default ``min_score`` for poses scored detector score x geometry score (no verifier, or
#: no camera / altitude): the smallest threshold (steps of 0.01) with at most 2 % false
#: poses on tuning frames, as the verifier's threshold is chosen. Measured with the shipped
#: models and :func:`default_geometry_config` (30 px crop margin, LSD at 0.6) on 300 ledge
#: + 300 empty tuning frames, each frame once without a camera and once with a camera but
#: no altitude, a pose judged right by back-projecting its edges with the frame's true
#: camera and altitude (the pipeline bench's criterion): ``ledgepose bench pipeline --n 300
#: --negatives 300 --seed 800000 --runtimes onnx --without camera --min-score 0 --sweep
#: 0.05,0.2,0.32`` (and ``--without altitude``; seed 950000 held out;
#: ``docs/experiments/s18/uv_bench.sh``). Right poses / false poses of 300 each, no camera
#: | camera without altitude:
#:
#: ========= =============== ===============
#: threshold tuning (800000) held out (950000)
#: ========= =============== ===============
#: 0.05      117/56 | 129/61 109/52 | 128/55
#: 0.20      59/16 | 73/18   48/17 | 59/15
#: 0.32      25/4 | 34/6     25/3 | 26/4
#: ========= =============== ===============
#:
#: Without a camera and an altitude the estimator cannot tell a right pose from a pipe or a
#: seam well: at 0.32 it returns few poses (8-11 % of ledge frames) but 1-2 % false ones;
#: 0.05 (the default before) returned a pose on 17-20 % of empty frames. Pass a camera and
#: an altitude (the verifier: about 49 % right at 4 % false on the pipeline bench) or a
#: lower ``min_score``.
UNVERIFIED_MIN_SCORE = 0.32

#: Largest :attr:`PipelineConfig.retry_growth` (a box grown by 4 x its size on all sides).
MAX_RETRY_GROWTH = 4.0


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of :class:`LedgePoseEstimator`.

    Attributes:
        max_candidates: at most this many detections (best first) go to the geometry stage;
            the best combined score wins. A box is skipped once the best pose so far scores
            at least its detector score (geometry scores lie in [0, 1], so it cannot win):
            with a confident top box one geometry pass is all it costs. 2 (the default since
            the twenty-seventh session; 3 before): every pose returned, right / false poses
            at the verifier's threshold then (0.420) on 1600 + 1600 rendered frames (seeds
            800000, 950000 and 960000; ``docs/experiments/s27/eval.sh looks``) 1058 / 47
            with 3 and 1061 / 47 with 2, as many or more right poses at every number of
            false ones; a third box was searched on about 4 % of the frames, among them
            four of the five slowest of the pipeline bench's 400. With 1, 192 / 11 and 190 /
            9 against 199 / 11 and 195 / 8 on the first two sets: the second box's pose is
            right often enough to keep.
        min_detection_score: detections below this score are not searched.
        min_score: poses whose score is below this are dropped (``None`` is returned
            instead). The score is the pose verifier's probability when a verifier scores
            the pose (:mod:`ledgepose.verifier`; it needs a camera and an altitude), else
            detector score x geometry score. ``None`` (default): the verifier's own
            threshold (its ``threshold``, chosen on tuning frames and recorded in
            its file), or :data:`UNVERIFIED_MIN_SCORE` for the product. ``ledgepose bench
            pipeline`` writes every score, to re-tune.
        use_angle_prior: pass the detector's axis angle to the pair search as ``prior_deg``.
        dedup_angle_deg, dedup_offset_frac: with ``all=True``, two poses closer than this in
            angle and whose centre lines are closer than ``dedup_offset_frac`` x width are
            the same ledge (seen from two overlapping boxes); the better one is kept.
        retry_growth: when the pose verifier withholds the frame's pose (or the geometry
            stage found none), the box it came from (else the best detection) grown by this
            fraction of its size (half on each side) is searched once more, and that pose
            is returned if the verifier passes it; 0 (default) turns the retry off. A
            detector box that cuts the ledge or frames its wall rather than its top gives
            the geometry stage a second look. It needs the verifier to score (a camera and
            an altitude); ``all=True`` does not retry. Measured with the first detection
            only on 300 + 300 rendered tuning frames (seed 800000): right poses returned
            129 -> 137 of 300 with 0.3 (0.15: 134, 0.6: 134), poses on frames without a
            ledge 9 -> 10 of 300; on the pipeline bench (``ledgepose bench pipeline``, one
            process) 45.7 -> 49.7 % success, 4 -> 5 % false poses, but 17.0 -> 12.7
            frames/s and p99 127 -> 231 ms: one more geometry pass on every frame it
            retries (about half). Re-measured with the thirty-eighth session's estimator
            (``docs/experiments/s38/alts.py``, ``LP_RETRY``; 300 + 300 frames, one process):
            seed 800000 63.3 -> 64.7 % success, wrong poses 13.0 -> 13.7 %, false 2.3 % both,
            34.7 -> 23.7 frames/s and p99 69 -> 117 ms; seed 950000 62.3 -> 64.0 %, wrong
            13.3 -> 14.7 %, false 1.7 -> 2.0 %. Off by default for the latency; 0.3 for
            more poses (``--retry-growth`` on ``ledgepose detect``, ``batch`` and ``demo``).
        pair_alternatives: when the pose verifier can score (a camera and an altitude), the
            pair search's best this many candidates of a box are measured
            (``GeometryConfig.alternatives``) and the one the verifier rates highest is the
            box's pose (the search's best on a tie); 1 takes the search's best, as before
            the nineteenth session. The learned ranking puts the right pair first in about
            58 % of detector boxes, but it is among the best two far more often, and the
            verifier tells them apart. Every pose returned, at the shipped verifier's
            threshold, right / false poses of 300 ledge + 300 empty frames (``ledgepose
            bench pipeline --n 300 --negatives 300 --runtimes onnx --estimator
            pvf19:altK``, ``docs/experiments/s19/alt_eval.sh``): 1: 135 / 10 on tuning
            frames (seed 800000), 129 / 6 held out (seed 950000); 2: 144 / 10 and 148 / 7;
            3: 147 / 11 and 155 / 8. A further pair costs a back-projection, a share of a
            refinement (the pairs of a box are refined together) and a verifier row, about
            4 ms a frame; the search offers one only when the ranker rates it close to its
            best (``SearchConfig.alternative_max_gap``), which halves that for 142 / 10
            and 147 / 7 (the default until the twenty-fourth session). On the pipeline bench
            (``ledgepose bench pipeline``, seed 900000) 50.0 % success against 49.3 % with
            1, at 56-59 frames/s on two processes against 62 (interleaved rounds,
            ``docs/experiments/s19/bench_rounds.sh``). With the twenty-fourth session's
            detector and verifier (``docs/experiments/s24/nr.py``, ``alt2`` / ``alt3``),
            2 -> **3 (the default)**: 180 / 12 -> 182 / 12 tuning, 172 / 9 -> 180 / 10
            held out, 622 / 27 -> 636 / 28 on 1000 + 1000 new frames (seed 960000), and
            more right poses at every number of false ones (on all 1600 + 1600, at 8 / 16 /
            24 / 41 false 669 / 831 / 892 / 963 -> 685 / 851 / 914 / 971).
        lsd_reference_width_px: on frames wider than this (pixels), LSD's scale in the
            detector's crops (``SegmentConfig.lsd_scale`` of the geometry config) is
            multiplied by this / the frame width, so that LSD sees a crop at about the
            resolution it has on the 382-pixel-wide frames the stage was tuned on (0.6 ->
            0.36 on a 640 x 512 FLIR Boson); ``None`` turns it off; narrower frames are left
            as they are. On rendered Boson frames (``ledgepose bench pipeline --preset
            flir-boson-640 --n 300 --negatives 300``, every pose returned, counted at the
            verifier's threshold; ``docs/experiments/s28/det.py`` ``noref`` / ``shipped``)
            right / false poses 185 / 6 without it and 187 / 5 with it (seed 970000), 186 /
            3 and 193 / 3 held out (seed 975000); in two interleaved rounds of the held-out
            run 25.1 / 26.9 -> 29.5 / 31.0 frames/s on one core, p99 131.8 / 124.5 -> 89.8 /
            88.2 ms, LSD 13.5 / 12.6 -> 9.4 / 9.0 ms a frame. On the 160 x 120 Lepton a finer
            scale gained nothing held out (LSD at 1.0 instead of 0.6: 124 / 4 -> 122 / 4).
    """

    max_candidates: int = 2
    min_detection_score: float = 0.0
    min_score: float | None = None
    use_angle_prior: bool = True
    dedup_angle_deg: float = 8.0
    dedup_offset_frac: float = 1.0
    retry_growth: float = 0.0
    pair_alternatives: int = 3
    lsd_reference_width_px: float | None = 382.0

    def __post_init__(self) -> None:
        ref = self.lsd_reference_width_px
        if ref is not None and not (isinstance(ref, (int, float)) and not isinstance(ref, bool)
                                    and math.isfinite(ref) and ref > 0):
            raise ValueError(f"lsd_reference_width_px must be a positive number or None, got "
                             f"{ref!r}")
        if isinstance(self.pair_alternatives, bool) or not isinstance(self.pair_alternatives,
                                                                      int) \
                or self.pair_alternatives < 1:
            raise ValueError(f"pair_alternatives must be an integer >= 1, got "
                             f"{self.pair_alternatives!r}")
        if not (isinstance(self.retry_growth, (int, float))
                and 0.0 <= self.retry_growth <= MAX_RETRY_GROWTH):
            raise ValueError(f"retry_growth must lie in [0, {MAX_RETRY_GROWTH:g}], got "
                             f"{self.retry_growth!r}")
        if not (isinstance(self.max_candidates, int) and self.max_candidates >= 1):
            raise ValueError(f"max_candidates must be an integer >= 1, got {self.max_candidates!r}")
        for key in ("min_detection_score", "min_score"):
            v = getattr(self, key)
            if v is None and key == "min_score":
                continue
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"{key} must lie in [0, 1], got {v}")


@dataclass
class PipelineDebug:
    """What one frame went through (``return_debug=True``).

    Attributes:
        frame: the scalar frame the stages saw, ``(H, W)``.
        detections: every detection of the frame, best first.
        crops: the searched crop per candidate (``(x0, y0, x1, y1)`` raw pixels, the box
            grown by the margin), from geometry's debug.
        geometry: geometry's debug per candidate (``None`` where it gave none).
        poses: the pose per candidate (``None`` where geometry found nothing), with the
            detector x geometry score; the ones scored for return (the best, or all with
            ``all=True``) carry their final score instead, or are ``None`` when it fell
            below ``min_score``.
        chosen: index into the candidates of the returned pose, or ``None``.
        timings_ms: milliseconds per stage for this frame.
        refined: the candidates as the geometry stage saw them (boxes refined by the box
            refiner when there is one, else the detections themselves).
        box_probability: the box refiner's probability that each candidate holds a ledge.
        raw_scores: detector score x geometry score per candidate pose (``None`` where
            geometry found nothing): what ranks the poses.
        verified: the pose verifier's probability per candidate it scored (``None`` for
            the others).
        pair_choice: per candidate the verifier scored, which of the pair search's
            alternatives it chose (0 the search's best; see
            :attr:`PipelineConfig.pair_alternatives`), ``None`` for the others.

    When the pipeline retried a grown box (:attr:`PipelineConfig.retry_growth`), it is one
    more candidate at the end of ``refined``, ``crops``, ``geometry``, ``poses``,
    ``raw_scores`` and ``verified``.
    """

    frame: np.ndarray
    detections: list[Detection]
    refined: list[Detection] = field(default_factory=list)
    box_probability: list[float] = field(default_factory=list)
    box_refiner_ms: float = 0.0
    crops: list[tuple[float, float, float, float]] = field(default_factory=list)
    geometry: list[Any] = field(default_factory=list)
    poses: list[LedgePose | None] = field(default_factory=list)
    chosen: int | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    raw_scores: list[float | None] = field(default_factory=list)
    verified: list[float | None] = field(default_factory=list)
    pair_choice: list[int | None] = field(default_factory=list)


def default_geometry_config(margin_frac: float = 0.2, margin_px: float = 30.0,
                            fit_sigma_px: float = 20.0, fit_sigma_frac: float = 0.1,
                            lsd_scale: float = 0.6) -> Any:
    """Geometry settings for *detector* boxes: geometry's defaults, tuned for tight (true)
    boxes, with a wider crop margin, a looser tight-box factor and no box-guided edge move.

    A detector's boxes miss the true box by about 10 px per side (median; p75 29 px with an
    earlier detector), so a tight-box sigma of 1 px + 0.5 % of the diagonal scores almost
    every right pair near 0 and ranks on noise, and moving an edge to fit a loose box
    (``box_guided``) hurts more than it helps. The sigma was chosen with the shipped weights
    on 200 rendered tuning frames (``ledgepose bench pipeline --n 150 --negatives 50 --seed
    800000``, not the bench's seeds), comparing success at the same false-pose rate (choosing
    ``min_score`` for each): at <= 10 % false poses, 4 px + 2 % gave 25 % success, 8 px + 4 %
    33 %, 12 px + 6 % 41 %, 20 px + 10 % 46 %, no box factor at all 44 %; at <= 20 %, 27, 40,
    43, 49 and 49 %.

    The crop grows by ``margin_frac`` of the box's size on each side, and by at least
    ``margin_px``: across a thin box (a ledge near an image axis) that floor is the whole
    margin, and a detector's thin box often sits on the wall or a neighbouring band beside
    the ledge. On 600 ledge and 400 empty tuning frames (seeds 800000 and 900000, the
    shipped detector and verifier) a 30 px floor gave 371 right poses before the verifier
    and 278 after it, against 363 and 268 with 10 px, with the same 13 false poses; on the
    210 ledges within 15 deg of an image axis 137 and 97 against 128 and 88. (20 px gave 135
    right before the verifier on those 210, 45 px 135.)

    LSD runs at ``lsd_scale`` of the crop's resolution, 0.6 (geometry's default is 0.8, for
    true boxes): the crops of detector boxes are large (a ledge across the frame gets a box
    of about the whole frame), and the coarser scale finds their edges as well, in less
    time (edges are refined at full resolution anyway). Through the pipeline, every pose
    returned and counted at the shipped verifier's threshold (``ledgepose bench pipeline
    --n 300 --negatives 300 --seed 800000 --runtimes onnx --estimator`` a factory with this
    scale, ``docs/experiments/s18/seg_eval.sh``): right / false poses of 300 + 300 tuning
    frames 129 / 11 at 0.5, 135 / 10 at 0.6, 132 / 9 at 0.7, 132 / 9 at 0.8; on 300 + 300
    held-out frames (seed 950000) 129 / 6 at 0.6 against 123 / 6 at 0.8; segments 7.1
    against 8.4 ms a frame in that run. With true boxes 0.8 stays a little better (335 /
    334 / 331 right of 400 scenes at 0.8 / 0.7 / 0.6, ``docs/experiments/s18/geo_scale.py``).
    """
    from ledgepose.geometry import GeometryConfig

    base = GeometryConfig()
    search = replace(base.search, fit_sigma_px=fit_sigma_px, fit_sigma_frac=fit_sigma_frac,
                     box_guided=False)
    segments = replace(base.segments, lsd_scale=lsd_scale)
    return replace(base, crop_margin_frac=margin_frac, crop_margin_px=margin_px, search=search,
                   segments=segments)


def same_ledge(a: LedgePose, b: LedgePose, angle_deg: float = 8.0,
               offset_frac: float = 1.0) -> bool:
    """Whether two poses describe the same ledge: close axis angles, and the centre of ``b``'s
    edge pair lies within ``offset_frac`` x width of ``a``'s centre line (undistorted px)."""
    d = abs(a.orientation_deg - b.orientation_deg) % 180.0
    if min(d, 180.0 - d) > angle_deg:
        return False
    ca = np.asarray(a.edges, np.float64).reshape(4, 2).mean(0)
    cb = np.asarray(b.edges, np.float64).reshape(4, 2).mean(0)
    t = math.radians(a.orientation_deg)
    normal = np.array([-math.sin(t), math.cos(t)])
    offset = abs(float((cb - ca) @ normal))
    return offset <= offset_frac * max(a.width_px, b.width_px, 2.0)


def box_poses(pose: LedgePose, det: Detection, gdebug: dict[str, Any]
              ) -> list[tuple[LedgePose, Any, Any, tuple[float, float] | None]]:
    """``(pose, pair, raw-frame edges, fit sigmas)`` of a box's pose and of the pair
    search's further pairs measured beside it (``gdebug["alternatives"]``, geometry's debug
    of the box), best first, each scored detector x geometry as ``pose`` is: what the
    verifier chooses among (:attr:`PipelineConfig.pair_alternatives`), and what its trainer
    collects. The fit sigmas (geometry's ``fit_sigmas``, ``None`` when absent) are what
    :func:`ledgepose.verifier.pose_features` reads."""
    out = [(pose, gdebug.get("pair"), gdebug.get("edges_raw"), gdebug.get("fit_sigmas"))]
    for a in gdebug.get("alternatives", ()):
        out.append((replace(a["pose"], score=float(det.score) * float(a["pose"].score)),
                    a["pair"], a["edges_raw"], a.get("fit_sigmas")))
    return out


def _as_scalar(frame: Any, name: str) -> np.ndarray:
    return to_scalar(as_numpy_frame(frame, name), name)


def _check_camera(camera: Camera | None, shape: tuple[int, int]) -> None:
    if camera is None:
        return
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a ledgepose.Camera or None, got {describe(camera)}")
    if (camera.height, camera.width) != tuple(shape):
        raise ValueError(
            f"camera is {camera.width}x{camera.height} but the frame is {shape[1]}x{shape[0]} "
            "(W x H); use Camera.scaled() or the calibration of this sensor")


def _geometry_timings(debug: Any) -> dict[str, float]:
    """Stage timings (ms) that geometry's debug carries (``timings_ms``), if any."""
    t = debug.get("timings_ms") if isinstance(debug, dict) else getattr(debug, "timings_ms", None)
    return {k: float(v) for k, v in (t or {}).items()}


class LedgePoseEstimator:
    """Ledge pose from one thermal frame: detector boxes, then the geometry stage in each box.

    Args:
        detector: a callable ``frame (H, W) -> list[Detection]`` best first, optionally with
            ``batch(frames) -> list[list[Detection]]`` (e.g. :class:`ledgepose.LedgeDetector`).
        geometry_config: passed to :func:`ledgepose.geometry.estimate` as ``config``;
            default :func:`default_geometry_config` (a wider crop margin).
        config: pipeline settings (:class:`PipelineConfig`).
        box_refiner: optional :class:`ledgepose.models.ledge_refiner.LedgeRefiner`; each
            candidate box is refined with it before the geometry stage (``from_pretrained``
            loads the shipped one).
        verifier: optional :class:`ledgepose.verifier.PoseVerifier` (features) or
            :class:`ledgepose.verifier.PatchPoseVerifier` (features and each pose's strip
            patch, ``needs_patch``); it re-scores the returned poses (``from_pretrained``
            loads the shipped one).

    Example:
        >>> est = LedgePoseEstimator.from_pretrained()            # doctest: +SKIP
        >>> pose = est(frame, camera=Camera.preset("optris-pi450-o53"),
        ...            altitude_m=3.0)                             # doctest: +SKIP
    """

    def __init__(self, detector: _Detector | Callable[[np.ndarray], list[Detection]],
                 geometry_config: Any = None, config: PipelineConfig | None = None,
                 box_refiner: Any = None, verifier: Any = None) -> None:
        if not callable(detector):
            raise TypeError(f"detector must be callable frame -> list[Detection], "
                            f"got {describe(detector)}")
        self.detector = detector
        self.geometry_config = geometry_config if geometry_config is not None \
            else default_geometry_config()
        self.config = config or PipelineConfig()
        if box_refiner is not None and not callable(getattr(box_refiner, "refine", None)):
            raise TypeError(f"box_refiner must have refine(frame, boxes), got "
                            f"{describe(box_refiner)}")
        self.box_refiner = box_refiner
        if verifier is not None and not callable(verifier):
            raise TypeError(f"verifier must be callable features -> probability, got "
                            f"{describe(verifier)}")
        self.verifier = verifier
        self.last_timings: dict[str, float] = {}

    @classmethod
    def from_pretrained(cls, runtime: str = "onnx", geometry_config: Any = None,
                        config: PipelineConfig | None = None, refine_boxes: bool = True,
                        verify_poses: bool = True,
                        **detector_kwargs: Any) -> LedgePoseEstimator:
        """The shipped detector (``runtime="onnx"`` onnxruntime, ``"onnx-int8"`` onnxruntime on
        the shipped static INT8 model, or ``"torch"`` eager, CPU, no
        network) composed with the geometry stage, with the shipped box refiner between
        them when the manifest lists one and ``refine_boxes``, and the shipped pose
        verifier scoring the poses when one is shipped and ``verify_poses``.
        ``detector_kwargs`` go to :meth:`ledgepose.LedgeDetector.from_pretrained` (e.g.
        ``threads``)."""
        from ledgepose.detector import RUNTIMES, LedgeDetector, load_box_refiner
        from ledgepose.verifier import default_verifier

        if runtime not in RUNTIMES:
            raise ValueError(f"runtime must be one of {RUNTIMES}, got {runtime!r}")

        det = LedgeDetector.from_pretrained(runtime=runtime, **detector_kwargs)
        refiner = load_box_refiner(det.name) if refine_boxes else None
        verifier = default_verifier() if verify_poses else None
        return cls(det, geometry_config=geometry_config, config=config, box_refiner=refiner,
                   verifier=verifier)

    # ------------------------------------------------------------------ one frame
    def __call__(self, frame: Any, camera: Camera | None = None, altitude_m: float | None = None,
                 attitude_deg: tuple[float, float] | None = None, all: bool = False,
                 return_debug: bool = False) -> Any:
        """Estimate the ledge pose in one frame.

        Args:
            frame: ``(H, W)`` uint16 radiometric counts, uint8, float degrees C, or
                ``(H, W, 3)`` uint8 palette RGB; numpy array or torch tensor.
            camera: intrinsics of the frame (same size); ``None`` gives pixel results only.
            altitude_m: camera-to-ledge-plane distance along the optical axis, metres.
            attitude_deg: ``(roll, pitch)`` of the camera, degrees; ``None`` = nadir.
            all: return every ledge found (a list, best first, maybe empty) instead of the
                best one.
            return_debug: also return a :class:`PipelineDebug`.

        Returns:
            The best :class:`LedgePose`, or ``None`` when no ledge is seen (not an error);
            with ``all=True`` a list. ``(result, debug)`` with ``return_debug=True``.
            ``pose.box`` is the box the geometry stage searched (the detector's, refined by
            the box refiner when there is one), ``pose.score`` the detector score x the
            geometry score.

        Raises:
            TypeError, ValueError: a frame of the wrong type, shape or dtype, all NaN; a
                camera of another size; a non-positive altitude.
        """
        t0 = time.perf_counter()
        scalar = _as_scalar(frame, "frame")
        check_positive(altitude_m, "altitude_m", allow_none=True)
        _check_camera(camera, scalar.shape)
        t1 = time.perf_counter()
        detections = list(self.detector(scalar))
        t2 = time.perf_counter()
        debug = PipelineDebug(frame=scalar, detections=detections)
        result = self._geometry(scalar, detections, camera, altitude_m, attitude_deg, all, debug)
        pre_s, det_s = self._split_detector_time(t1 - t0, t2 - t1)
        timings = self._timings(debug, pre_s, det_s, time.perf_counter() - t0)
        debug.timings_ms = timings
        self.last_timings = timings
        return (result, debug) if return_debug else result

    def batch(self, frames: Sequence[Any], camera: Camera | None = None,
              altitude_m: float | Sequence[float | None] | None = None,
              attitude_deg: tuple[float, float] | None = None, all: bool = False,
              batch_size: int = 8) -> list[Any]:
        """:meth:`__call__` over many frames, with the detector run on batches of frames.

        Args:
            frames: a sequence of frames (as in :meth:`__call__`); a ``(B, H, W)`` array works.
            altitude_m: one altitude for all frames, or one per frame (``None`` entries allowed).
            batch_size: frames per detector batch.

        Returns:
            One result per frame, in order (``LedgePose | None``, or lists with ``all=True``).
        """
        n = len(frames)
        alts = list(altitude_m) if isinstance(altitude_m, (list, tuple, np.ndarray)) \
            else [altitude_m] * n
        if len(alts) != n:
            raise ValueError(f"altitude_m has {len(alts)} values for {n} frames")
        totals = dict.fromkeys((*STAGES, "geometry", "total"), 0.0)
        out: list[Any] = []
        for start in range(0, n, max(1, int(batch_size))):
            chunk = range(start, min(n, start + max(1, int(batch_size))))
            t0 = time.perf_counter()
            scalars = [_as_scalar(frames[i], f"frames[{i}]") for i in chunk]
            for i, s in zip(chunk, scalars, strict=True):
                check_positive(alts[i], f"altitude_m[{i}]", allow_none=True)
                _check_camera(camera, s.shape)
            t1 = time.perf_counter()
            dets = self._detect_batch(scalars)
            t2 = time.perf_counter()
            pre_s, det_s = self._split_detector_time(t1 - t0, t2 - t1)
            for k, i in enumerate(chunk):
                g0 = time.perf_counter()
                debug = PipelineDebug(frame=scalars[k], detections=list(dets[k]))
                out.append(self._geometry(scalars[k], debug.detections, camera, alts[i],
                                          attitude_deg, all, debug))
                share = 1.0 / len(chunk)
                t = self._timings(debug, pre_s * share, det_s * share,
                                  (pre_s + det_s) * share + time.perf_counter() - g0)
                for key in totals:
                    totals[key] += t.get(key, 0.0)
        self.last_timings = {k: v / max(n, 1) for k, v in totals.items()}
        return out

    # ------------------------------------------------------------------ internals
    def _split_detector_time(self, pre_s: float, det_s: float) -> tuple[float, float]:
        """Move the detector's own preprocessing (normalise + letterbox, when it reports it in
        ``last_timings['preprocess']`` ms) from the detector stage to the preprocess stage."""
        own = getattr(self.detector, "last_timings", None)
        if isinstance(own, dict) and "preprocess" in own:
            moved = min(max(float(own["preprocess"]) / 1e3, 0.0), det_s)
            return pre_s + moved, det_s - moved
        return pre_s, det_s

    def _detect_batch(self, frames: list[np.ndarray]) -> list[list[Detection]]:
        run = getattr(self.detector, "batch", None)
        if run is None:
            return [list(self.detector(f)) for f in frames]
        dets = run(frames)
        if len(dets) != len(frames):
            raise RuntimeError(f"detector.batch returned {len(dets)} results for "
                               f"{len(frames)} frames")
        return [list(d) for d in dets]

    def _geometry(self, frame: np.ndarray, detections: list[Detection], camera: Camera | None,
                  altitude_m: float | None, attitude_deg: Any, all: bool,
                  debug: PipelineDebug) -> Any:
        cfg = self.config
        candidates = [d for d in detections if d.score >= cfg.min_detection_score]
        if not all:
            candidates = candidates[: cfg.max_candidates]
        if self.box_refiner is not None and candidates:
            t0 = time.perf_counter()
            boxes, prob = self.box_refiner.refine(frame, np.array([d.box for d in candidates]))
            candidates = [replace(d, box=tuple(float(v) for v in b))
                          for d, b in zip(candidates, boxes, strict=True)]
            debug.box_probability = [float(p) for p in prob]
            debug.box_refiner_ms = 1e3 * (time.perf_counter() - t0)
        debug.refined = list(candidates)
        best = -1.0
        raw: list[LedgePose | None] = []
        for det in candidates:
            if not all and best >= float(det.score):
                break  # geometry scores lie in [0, 1]: this box cannot beat the best pose
            pose = self._look(frame, det, camera, altitude_m, attitude_deg, debug)
            if pose is not None:
                best = max(best, pose.score)
            raw.append(pose)
        debug.raw_scores = [None if p is None else float(p.score) for p in raw]
        # the detector x geometry score ranks; the verifier (when it can) re-scores what is
        # returned; min_score drops what scores too low
        order = sorted((i for i, p in enumerate(raw) if p is not None),
                       key=lambda i: -raw[i].score)
        if not all:
            order = order[:1]
        debug.verified = [None] * len(raw)
        debug.pair_choice = [None] * len(raw)
        debug.poses = list(raw)
        for i in order:
            pose, thr, choice = self._final_score(raw[i], candidates[i], debug.geometry[i], i,
                                                  frame, camera)
            if choice is not None:
                debug.verified[i], debug.pair_choice[i] = float(pose.score), choice
            debug.poses[i] = pose if pose.score >= thr else None
        found = [i for i in order if debug.poses[i] is not None]
        debug.chosen = found[0] if found else None
        if not all:
            if not found and candidates and cfg.retry_growth > 0 and self.verifier is not None \
                    and camera is not None and altitude_m is not None:  # the verifier decides
                return self._retry(frame, candidates, order[0] if order else 0, camera,
                                   altitude_m, attitude_deg, debug)
            return debug.poses[debug.chosen] if found else None
        kept: list[LedgePose] = []
        for i in found:
            p = debug.poses[i]
            if not any(same_ledge(q, p, cfg.dedup_angle_deg, cfg.dedup_offset_frac)
                       for q in kept):
                kept.append(p)
        return kept

    def _look(self, frame: np.ndarray, det: Detection, camera: Camera | None,
              altitude_m: float | None, attitude_deg: Any, debug: PipelineDebug
              ) -> LedgePose | None:
        """The geometry stage in ``det``'s box (with its angle prior): the pose scored
        detector x geometry, or None; its crop and geometry debug appended to ``debug``."""
        from ledgepose.geometry import estimate

        prior = det.angle_deg if self.config.use_angle_prior else None
        pose, gdebug = estimate(frame, det.box, camera=camera, altitude_m=altitude_m,
                                attitude_deg=attitude_deg,
                                config=self._geometry_config(camera, altitude_m,
                                                             frame.shape[1]),
                                prior_deg=prior, return_debug=True)
        debug.crops.append(gdebug.get("crop_box") if isinstance(gdebug, dict) else None)
        debug.geometry.append(gdebug)
        return None if pose is None else replace(pose, score=float(det.score) * float(pose.score))

    def _retry(self, frame: np.ndarray, candidates: list[Detection], src: int,
               camera: Camera | None, altitude_m: float | None, attitude_deg: Any,
               debug: PipelineDebug) -> LedgePose | None:
        """The geometry stage once more in candidate ``src``'s box grown by
        ``config.retry_growth`` (see :class:`PipelineConfig`); the grown box is appended to
        ``debug``'s per-candidate lists. Its pose if the verifier passes it, else None."""
        from ledgepose.geometry.segments import grow_box

        grown = replace(candidates[src], box=grow_box(candidates[src].box,
                                                      0.5 * self.config.retry_growth,
                                                      frame.shape))
        debug.refined.append(grown)
        pose = self._look(frame, grown, camera, altitude_m, attitude_deg, debug)
        final = None
        verified = choice = None
        if pose is not None:
            scored, thr, choice = self._final_score(pose, grown, debug.geometry[-1], src, frame,
                                                    camera)
            verified = float(scored.score) if choice is not None else None
            final = scored if scored.score >= thr else None
        debug.raw_scores.append(None if pose is None else float(pose.score))
        debug.verified.append(verified)
        debug.pair_choice.append(choice)
        debug.poses.append(final)
        if final is not None:
            debug.chosen = len(debug.poses) - 1
        return final

    def _final_score(self, pose: LedgePose, det: Detection, gdebug: Any, rank: int,
                     frame: np.ndarray, camera: Camera | None
                     ) -> tuple[LedgePose, float, int | None]:
        """The pose with its final score (the verifier's probability when it can score it)
        and the threshold that score must reach. With the pair search's alternatives in
        ``gdebug`` (:attr:`PipelineConfig.pair_alternatives`), the verifier scores each (in
        one call) and the one it rates highest is the pose (the first of ties); the third
        value says which (0 the search's best; ``None`` when the verifier could not
        score)."""
        cfg = self.config
        gd = gdebug if isinstance(gdebug, dict) else {}
        choices = box_poses(pose, det, gd)
        scored: list[tuple[int, np.ndarray, np.ndarray | None]] = []
        for k, (p, pair, edges, fit_sigmas) in enumerate(choices):
            inputs = self._verifier_inputs(p, det, pair, edges, fit_sigmas, gd, rank, frame,
                                           camera)
            if inputs is None and k == 0:
                break  # the verifier cannot score this frame's poses
            if inputs is not None:
                scored.append((k, *inputs))
        if not scored:
            thr = UNVERIFIED_MIN_SCORE if cfg.min_score is None else cfg.min_score
            return pose, thr, None
        x = np.stack([f for _, f, _ in scored])
        if getattr(self.verifier, "needs_patch", False):
            prob = self.verifier(x, np.stack([q for _, _, q in scored]))
        else:
            prob = self.verifier(x)
        prob = np.asarray(prob, np.float64).reshape(-1)
        if len(prob) != len(scored):
            raise RuntimeError(f"the pose verifier returned {len(prob)} probabilities for "
                               f"{len(scored)} poses")
        j = int(np.argmax(prob))
        thr = float(getattr(self.verifier, "threshold", 0.5)) if cfg.min_score is None \
            else cfg.min_score
        k = scored[j][0]
        return replace(choices[k][0], score=float(prob[j])), thr, k

    def _verifier_inputs(self, pose: LedgePose, det: Detection, pair: Any, edges: Any,
                         fit_sigmas: tuple[float, float] | None, gdebug: dict[str, Any],
                         rank: int, frame: np.ndarray, camera: Camera | None
                         ) -> tuple[np.ndarray, np.ndarray | None] | None:
        """What the verifier reads of ``pose`` (from ``pair``, raw-frame ``edges``, the
        edge fit's sigmas): its features and, for a patch verifier, its strip patch; None
        when there is no verifier or it cannot score the pose (no camera or altitude, a
        non-finite feature)."""
        from ledgepose.verifier import pose_features, strip_patch

        if self.verifier is None or "width_range_px" not in gdebug:
            return None
        feats = pose_features(det, pose, pair, gdebug["width_range_px"], rank, frame.shape[:2],
                              fit_sigmas)
        if feats is None:
            return None
        if not getattr(self.verifier, "needs_patch", False):
            return feats, None
        if edges is None or camera is None:
            return None
        # the nadir side orders the patch's rows: the principal point, as in training
        nadir = (camera.cx, camera.cy)
        make = getattr(self.verifier, "patch", None)
        return feats, make(frame, edges, nadir) if callable(make) \
            else strip_patch(frame, edges, nadir)

    def _geometry_config(self, camera: Camera | None, altitude_m: float | None,
                         frame_width: int | None = None) -> Any:
        """The geometry config of one frame: with the pair search's alternatives when the
        verifier will choose among them (it needs a camera and an altitude), and LSD's scale
        shrunk on frames wider than :attr:`PipelineConfig.lsd_reference_width_px`."""
        k = self.config.pair_alternatives
        gcfg = self.geometry_config
        if k > 1 and self.verifier is not None and camera is not None and altitude_m is not None \
                and getattr(gcfg, "alternatives", k) != k:
            gcfg = replace(gcfg, alternatives=k)
        ref = self.config.lsd_reference_width_px
        seg = getattr(gcfg, "segments", None)
        if ref is not None and frame_width is not None and frame_width > ref \
                and hasattr(seg, "lsd_scale"):
            gcfg = replace(gcfg, segments=replace(seg, lsd_scale=seg.lsd_scale * ref / frame_width))
        return gcfg

    @staticmethod
    def _timings(debug: PipelineDebug, pre_s: float, det_s: float,
                 total_s: float) -> dict[str, float]:
        t = dict.fromkeys(STAGES, 0.0)
        t["preprocess"], t["detector"] = 1e3 * pre_s, 1e3 * det_s
        t["box_refiner"] = debug.box_refiner_ms
        for gdebug in debug.geometry:
            for key, ms in _geometry_timings(gdebug).items():
                if key in _GEOMETRY_STAGES:
                    t[key] += ms
        t["total"] = 1e3 * total_s
        t["geometry"] = t["total"] - t["preprocess"] - t["detector"]
        return t
