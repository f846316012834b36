"""The RGB landing-landmark detector: shipped weights, torch or onnxruntime, one landmark per
frame.

Weights are data: ``models/weights/landmarks_manifest.json`` lists each shipped network (file,
sha256, network config, input size, classes, score threshold, training recipe, measured
metrics) and names a ``default``. Files are read with ``torch.load(weights_only=True)`` after
their sha256 is checked.

Boxes: ``(x1, y1, x2, y2)`` float pixels of the input image; a box in network units
``[0, 1]`` maps to pixels as ``x * width``, ``y * height`` (the same mapping the training
labels use). The frame is resized to 224 x 224 without keeping the aspect ratio, as in the
paper.

Second stage (beyond the paper): when the manifest entry has a ``"refiner"`` sub-entry, every
frame whose network score reaches its ``proposal_threshold`` is cropped around the network's
box from the original frame and passed to :class:`ledgepose.models.landmark_refiner.
LandmarkRefiner`, whose class, box and probability are returned (``None`` when it rejects:
the fake, or nothing). When it rejects the best box, the network's next distinct boxes get
the same look (``fallback_proposals``): the network's localisation, not the refiner, causes
most remaining misses. A frame still without a landmark gets a second look (``tile_fraction``):
the network runs again on four overlapping corner tiles, where a small board fills more of its
224 x 224 input, and the best of those boxes are refined. ``from_pretrained(refine=False)`` is
the paper's single stage.

Example:
    >>> import numpy as np, ledgepose as lp
    >>> det = lp.LandmarkDetector.from_pretrained()
    >>> det(np.zeros((480, 640, 3), np.uint8)) is None  # a black frame holds no landmark
    True
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from ledgepose.checks import as_numpy_frame, describe
from ledgepose.models.landmark_net import (
    LandmarkNet,
    LandmarkNetConfig,
    box_iou,
    decode_landmarks,
    fuse_bn,
    landmark_candidates,
)
from ledgepose.models.landmark_refiner import (
    REJECT,
    LandmarkRefiner,
    RefinerConfig,
    crop_square,
    crop_to_frame_boxes,
    decode_refiner,
)
from ledgepose.types import LANDMARK_CLASSES, Landmark
from ledgepose.weights import (
    check_file,
    manifest_entry,
    sha256_file,
    weights_dir,
    write_manifest,
)
from ledgepose.weights import read_manifest as _read_manifest

__all__ = [
    "LandmarkDetector", "MANIFEST", "weights_dir", "sha256_file", "load_weights",
    "export_weights", "write_shipped", "read_manifest", "cli_export", "load_refiner",
    "resize_square", "RIGHT_IOU", "is_right",
]

MANIFEST = "landmarks_manifest.json"  # in ledgepose.models' weights/ folder
DEFAULT_SCORE_THRESHOLD = 0.25
DEFAULT_PROPOSAL_THRESHOLD = 0.05  # detector score above which the refiner looks again
DEFAULT_REFINER_THRESHOLD = 0.5  # refiner class probability below it: no landmark
DEFAULT_REFINER_PASSES = 2  # on lm_val the second pass gains 1.5 points of accuracy
DEFAULT_FALLBACK_PROPOSALS = 1  # 1: no fallback; the manifest says what is shipped
DEFAULT_TILE_CANDIDATES = 3  # boxes per tile in the second look
DEFAULT_TILE_PROPOSALS = 2  # of them refined per frame


RIGHT_IOU = 0.5  # a found landmark is right when its label is and its box overlaps this much


def is_right(label: str | int | None, box: Any, true_label: str | int | None,
             true_box: Any) -> bool:
    """The accuracy rule of the bench, the threshold selection and the mining: the label is
    the true one and the IoU of ``box`` with ``true_box`` (xyxy, any units) is at least
    :data:`RIGHT_IOU`.

    Labels are names of :data:`ledgepose.LANDMARK_CLASSES` or their indices; ``None``, a
    negative index, ``"fake"`` or ``"none"`` (no board) is never right.
    """
    def name(v: str | int | None) -> str | None:
        if isinstance(v, str):
            return v if v in LANDMARK_CLASSES else None
        return LANDMARK_CLASSES[int(v)] if v is not None and 0 <= int(v) < REJECT else None

    want = name(true_label)
    if want is None or name(label) != want or box is None or true_box is None:
        return False
    return _iou(box, true_box) >= RIGHT_IOU


def _iou(a: Any, b: Any) -> float:
    """IoU of two xyxy boxes given as sequences (:func:`ledgepose.models.landmark_net.
    box_iou` in float64)."""
    return float(box_iou(torch.tensor(list(a), dtype=torch.float64),
                         torch.tensor(list(b), dtype=torch.float64)))


def read_manifest(path: str | Path | None = None) -> dict[str, Any]:
    """The landmark weights manifest (``{"default": name, "models": {name: entry}}``)."""
    return _read_manifest(Path(path) if path else weights_dir() / MANIFEST, "landmark weights")


def load_weights(path: str | Path, sha256: str | None = None
                 ) -> tuple[dict[str, torch.Tensor], LandmarkNetConfig]:
    """Read a weights file (``{"model": state_dict, "config": dict}``), checking its sha256.

    Raises:
        ValueError: missing file, sha256 mismatch, or a file that is not a weights file.
    """
    blob = _read_blob(path, sha256, "landmark weights")
    return blob["model"], LandmarkNetConfig(**blob["config"])


def _read_blob(path: str | Path, sha256: str | None, what: str) -> dict[str, Any]:
    """A ``{"model", "config"}`` file loaded with ``weights_only=True`` after its sha256 check
    (``ValueError`` naming ``what`` and the path on a missing, corrupt or foreign file)."""
    path = check_file(path, sha256, what)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a bad file
        raise ValueError(f"could not read {what} {path}: {exc}") from None
    if not isinstance(blob, dict) or "model" not in blob or "config" not in blob:
        raise ValueError(f"{path} is not a {what} file (needs 'model' and 'config')")
    return blob


def load_refiner(path: str | Path, sha256: str | None = None) -> LandmarkRefiner:
    """Read a shipped refiner file (``{"model", "config"}``), checking its sha256.

    Raises:
        ValueError: missing file, sha256 mismatch, or a file that is not a refiner file.
    """
    blob = _read_blob(path, sha256, "landmark refiner weights")
    try:
        model = LandmarkRefiner(RefinerConfig(**blob["config"]))
        model.load_state_dict(blob["model"])
    except (TypeError, ValueError, RuntimeError) as exc:  # config or state of another model
        raise ValueError(f"could not read landmark refiner weights {path}: {exc}") from None
    return model.eval()


def _accepted(probs: torch.Tensor, threshold: float) -> int | None:
    """The class of one crop's refiner probabilities ``(6,)``, or ``None`` when it is the
    reject class or its probability is below ``threshold``."""
    cls = int(probs.argmax())
    return None if cls == REJECT or float(probs[cls]) < threshold else cls


def _valid_box(box: np.ndarray) -> bool:
    return bool(np.isfinite(box).all() and box[2] - box[0] >= 1 and box[3] - box[1] >= 1)


def _refiner_path(base: Path, file: str) -> Path:
    """The refiner file beside the manifest, else the shipped one (a copied manifest that
    names only the main weights still finds it; its sha256 is checked either way)."""
    path = base / file
    return path if path.is_file() or not (weights_dir() / file).is_file() else weights_dir() / file


def write_shipped(checkpoint: str | Path, out_path: str | Path
                  ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Write a training checkpoint's weights as a shipped file (``{"model", "config"}``,
    float32, EMA bookkeeping dropped), for the network and the refiner alike.

    Returns:
        ``(checkpoint, entry)``: the loaded checkpoint and the manifest fields that describe
        the written file (``file``, ``sha256``, ``bytes``, ``config``, ``parameters``).
    """
    ck = torch.load(checkpoint, map_location="cpu", weights_only=True)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.float() if v.is_floating_point() else v for k, v in ck["model"].items()
             if k != "n_averaged"}
    torch.save({"model": state, "config": ck["config"]}, out)
    return ck, {"file": out.name, "sha256": sha256_file(out), "bytes": out.stat().st_size,
                "config": ck["config"],
                "parameters": int(sum(v.numel() for k, v in state.items()
                                      if "running" not in k and "num_batches" not in k))}


def export_weights(checkpoint: str | Path, out_path: str | Path, name: str | None = None,
                   recipe: dict[str, Any] | None = None, metrics: dict[str, Any] | None = None,
                   manifest: str | Path | None = None, make_default: bool = True) -> Path:
    """Turn a training checkpoint into a shipped weights file and record it in the manifest.

    Args:
        checkpoint: a ``best.pt`` / ``last.pt`` written by ``ledgepose train landmarks``.
        out_path: the ``.pt`` to write (``{"model", "config"}`` only, float32).
        name: manifest key (default: the file stem).
        recipe, metrics: stored in the manifest entry (metrics default: the checkpoint's).
        manifest: manifest path (default: ``landmarks_manifest.json`` beside ``out_path``).
        make_default: make this entry the manifest's ``default``.

    An entry of the same name is replaced, except its ``"refiner"`` sub-entry (the second
    stage's file and thresholds), which is kept; re-check those thresholds on validation
    scenes after re-shipping the network.

    Returns:
        ``out_path``.
    """
    ck, entry = write_shipped(checkpoint, out_path)
    out = Path(out_path)
    man_path = Path(manifest) if manifest else out.parent / MANIFEST
    data = json.loads(man_path.read_text()) if man_path.is_file() else {"models": {}}
    key = name or out.stem
    old = data["models"].get(key, {})
    data["models"][key] = {
        **entry, "input_px": ck["config"]["input_px"],
        "classes": list(LANDMARK_CLASSES), "score_threshold": DEFAULT_SCORE_THRESHOLD,
        "recipe": recipe or {}, "metrics": metrics if metrics is not None else ck.get("metrics"),
        "epoch": ck.get("epoch"),
    }
    if "refiner" in old:  # the second stage is its own file: re-shipping the network keeps it
        data["models"][key]["refiner"] = old["refiner"]
    if make_default or "default" not in data:
        data["default"] = key
    write_manifest(man_path, data)
    return out


def resize_square(image: np.ndarray, size_px: int) -> np.ndarray:
    """Resize an ``(H, W, 3)`` uint8 image to ``(size_px, size_px, 3)`` (aspect not kept).

    Shrinking is done in two steps: first by the largest integer factor ``f`` that keeps
    both sides at or above ``size_px`` (the mean of ``f x f`` blocks, OpenCV's fast
    ``INTER_AREA`` path; a remainder of under ``f`` rows / columns at the bottom / right is
    dropped), then bilinearly by the remaining factor, which is below 2. OpenCV's
    ``INTER_AREA`` at a non-integer factor gives nearly the same picture (mean absolute
    difference ~1.4 of 255 on 640 x 480 frames) but took 2.5 ms against 0.4 ms here; the
    training loader and the detector both use this function, so the network sees one
    resampling. Enlarging is bilinear.
    """
    h, w = image.shape[:2]
    f = min(w // size_px, h // size_px)
    if f >= 2:
        hh, ww = (h // f) * f, (w // f) * f
        image = cv2.resize(image[:hh, :ww], (ww // f, hh // f), interpolation=cv2.INTER_AREA)
    return cv2.resize(image, (size_px, size_px), interpolation=cv2.INTER_LINEAR)


class LandmarkDetector:
    """One landing landmark per RGB frame.

    Args:
        model: a trained :class:`LandmarkNet` (BatchNorm is folded in place).
        runtime: ``"torch"`` or ``"onnx"`` (onnxruntime, exported once into a cache file).
        score_threshold: a best class score below it gives ``None``.
        threads: CPU threads: onnxruntime's intra-op threads, or for torch the process-wide
            ``torch.set_num_threads``; ``None``: leave torch's setting, 2 for onnxruntime.
            For throughput over many frames, one detector per core with ``threads=1`` in its
            own process beats one detector with all the threads: the Python work between the
            network calls (crops, resizes, decoding) then overlaps the other process's network
            call (356 against 279 frames/s on two cores; ``ledgepose bench landmarks``).
        onnx_path: an exported model to use for ``runtime="onnx"`` (default: export ``model``).
        refiner: an optional second stage (:class:`ledgepose.models.landmark_refiner.
            LandmarkRefiner`): every frame whose network score reaches ``proposal_threshold``
            is cropped around the network's box from the original frame and looked at again;
            the refiner's class, box and probability replace the network's, and its "reject"
            (or a probability below ``refiner_threshold``) gives ``None``.
            Without it the detector is the paper's single stage.
        proposal_threshold: network score from which a frame goes to the refiner.
        refiner_threshold: refiner class probability below which a frame gives ``None``.
        refiner_passes: refiner passes; each pass after the first crops around the previous
            pass's box (a well-centred, well-scaled crop), and the last pass decides.
        fallback_proposals: when the refiner rejects a frame's best box, its next
            ``fallback_proposals - 1`` distinct network boxes (greedy NMS at IoU 0.3) are
            refined in one batch and the most probable non-reject one gets the remaining
            passes; 1: no fallback. It costs time only on frames the refiner rejects.
        fallback_threshold: refiner class probability a fallback box needs in every pass
            (default ``refiner_threshold``; higher keeps the extra chances from turning
            fakes into landmarks).
        tile_fraction: the second look at small boards (needs a refiner; 0: off). A frame
            still without a landmark after the refiner is cut into four overlapping tiles
            (``tile_fraction`` of its width and height each, one at every corner), the network
            runs on the four (a board 40 px wide in a 320 x 240 frame fills 1/0.6 more of the
            network's input), and the ``tile_proposals`` best of their boxes go through the
            refiner's passes at ``tile_threshold``. It costs time only on frames that give no
            landmark otherwise (about 4 network and 4 refiner runs).
        tile_candidates: boxes taken from each tile (greedy NMS at IoU 0.3), of which
            ``tile_proposals`` per frame (by network score, at least ``proposal_threshold``)
            are refined.
        tile_threshold: refiner class probability a tile's box needs (default
            ``refiner_threshold``).
    """

    def __init__(self, model: LandmarkNet, runtime: str = "torch",
                 score_threshold: float = DEFAULT_SCORE_THRESHOLD, threads: int | None = None,
                 onnx_path: str | Path | None = None, refiner: LandmarkRefiner | None = None,
                 proposal_threshold: float = DEFAULT_PROPOSAL_THRESHOLD,
                 refiner_threshold: float = DEFAULT_REFINER_THRESHOLD,
                 refiner_passes: int = DEFAULT_REFINER_PASSES,
                 fallback_proposals: int = DEFAULT_FALLBACK_PROPOSALS,
                 fallback_threshold: float | None = None, tile_fraction: float = 0.0,
                 tile_candidates: int = DEFAULT_TILE_CANDIDATES,
                 tile_proposals: int = DEFAULT_TILE_PROPOSALS,
                 tile_threshold: float | None = None) -> None:
        if runtime not in ("torch", "onnx"):
            raise ValueError(f"runtime must be 'torch' or 'onnx', got {runtime!r}")
        for arg, val in (("score_threshold", score_threshold),
                         ("proposal_threshold", proposal_threshold),
                         ("refiner_threshold", refiner_threshold),
                         ("fallback_threshold", 0 if fallback_threshold is None
                          else fallback_threshold),
                         ("tile_threshold", 0 if tile_threshold is None else tile_threshold)):
            if not 0 <= float(val) <= 1:
                raise ValueError(f"{arg} must be in [0, 1], got {val}")
        if isinstance(refiner_passes, bool) or not isinstance(refiner_passes, int) \
                or refiner_passes < 1:
            raise ValueError(f"refiner_passes must be an int >= 1, got {refiner_passes!r}")
        if isinstance(fallback_proposals, bool) or not isinstance(fallback_proposals, int) \
                or fallback_proposals < 1:
            raise ValueError(f"fallback_proposals must be an int >= 1, got "
                             f"{fallback_proposals!r}")
        for arg, val in (("tile_candidates", tile_candidates),
                         ("tile_proposals", tile_proposals)):
            if isinstance(val, bool) or not isinstance(val, int) or val < 1:
                raise ValueError(f"{arg} must be an int >= 1, got {val!r}")
        if not (tile_fraction == 0 or 0.5 <= float(tile_fraction) < 1):
            raise ValueError(f"tile_fraction must be 0 (off) or in [0.5, 1) so that the four "
                             f"tiles cover the frame, got {tile_fraction}")
        if tile_fraction and refiner is None:
            raise ValueError("tile_fraction needs a refiner (the tiles' boxes are refined)")
        if refiner is not None and not isinstance(refiner, LandmarkRefiner):
            raise TypeError(f"refiner must be a LandmarkRefiner or None, got "
                            f"{type(refiner).__name__}")
        # channels-last: oneDNN's faster convolution layout on CPU (about 1.5x here)
        self.model = fuse_bn(model).eval().to(memory_format=torch.channels_last)
        self.runtime = runtime
        self.score_threshold = float(score_threshold)
        self.input_px = model.config.input_px
        self.name: str | None = None
        self.sha256: str | None = None
        self._runner = None
        if threads is not None and runtime == "torch":
            torch.set_num_threads(int(threads))
        if runtime == "onnx":
            from ledgepose.export import OnnxRunner

            path = Path(onnx_path) if onnx_path else self._export_cached()
            self._runner = OnnxRunner(path, threads=threads, optimization="all")
        self.proposal_threshold = float(proposal_threshold)
        self.refiner_threshold = float(refiner_threshold)
        self.refiner_passes = int(refiner_passes)
        self.fallback_proposals = int(fallback_proposals)
        self.fallback_threshold = float(refiner_threshold if fallback_threshold is None
                                        else fallback_threshold)
        self.tile_fraction = float(tile_fraction)
        self.tile_candidates = int(tile_candidates)
        self.tile_proposals = int(tile_proposals)
        self.tile_threshold = float(refiner_threshold if tile_threshold is None
                                    else tile_threshold)
        self.refiner: LandmarkRefiner | None = None
        self.refiner_sha256: str | None = None
        self._refiner_runner = None
        if refiner is not None:
            # channels-last: at batch 1 and 64 px torch otherwise picks its slow conv (2.6x)
            self.refiner = fuse_bn(refiner).eval().to(memory_format=torch.channels_last)
            if runtime == "onnx":
                from ledgepose.export import OnnxRunner

                px = self.refiner.config.input_px
                path = self._export_cached(self.refiner, "landmark-refiner", px)
                self._refiner_runner = OnnxRunner(path, threads=threads, optimization="all")

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_pretrained(cls, name: str | None = None, runtime: str = "torch",
                        score_threshold: float | None = None, threads: int | None = None,
                        manifest: str | Path | None = None, refine: bool = True,
                        refiner_threshold: float | None = None,
                        tile_threshold: float | None = None) -> LandmarkDetector:
        """The shipped detector (CPU, no network access).

        Args:
            name: a manifest entry (default: the manifest's ``default``).
            runtime: ``"torch"`` or ``"onnx"``.
            score_threshold: override the manifest's threshold.
            threads: CPU threads (see the class).
            manifest: another manifest file (its weights are looked up beside it).
            refine: load the entry's ``"refiner"`` sub-entry when it has one (its file is
                looked up beside the manifest, then among the shipped weights; the sha256 is
                checked like the network's; its ``proposal_threshold``, ``score_threshold``,
                ``passes``, ``fallback_proposals``, ``fallback_score_threshold`` and its
                ``tiles`` sub-entry: ``fraction``, ``candidates``, ``proposals``,
                ``score_threshold``);
                ``False``: the single-stage detector.
            refiner_threshold, tile_threshold: override the manifest's refiner and tile
                probabilities (the shipped 0.90 / 0.80 accepted none of 3964 empty or fake
                validation frames and found 99.71 % of 1376 boards; 0.50 / 0.50 found fewer,
                99.64 %, and accepted 6 negatives; see ``docs/RESULTS.md``).

        Raises:
            ValueError: unknown name, missing or corrupt weights (the path is named).
        """
        data = read_manifest(manifest)
        base = Path(manifest).parent if manifest else weights_dir()
        name, entry, path = manifest_entry(data, name, base, "landmark model")
        state, config = load_weights(path, entry["sha256"])
        model = LandmarkNet(config)
        model.load_state_dict(state)
        thr = entry.get("score_threshold", DEFAULT_SCORE_THRESHOLD)
        sub = entry.get("refiner") if refine else None
        refiner = load_refiner(_refiner_path(base, sub["file"]), sub["sha256"]) if sub else None
        extra = {} if not sub else {
            "proposal_threshold": sub.get("proposal_threshold", DEFAULT_PROPOSAL_THRESHOLD),
            "refiner_threshold": sub.get("score_threshold", DEFAULT_REFINER_THRESHOLD),
            "refiner_passes": int(sub.get("passes", DEFAULT_REFINER_PASSES)),
            "fallback_proposals": int(sub.get("fallback_proposals",
                                              DEFAULT_FALLBACK_PROPOSALS)),
            "fallback_threshold": sub.get("fallback_score_threshold")}
        tiles = (sub or {}).get("tiles")
        if tiles:
            extra.update(tile_fraction=float(tiles["fraction"]),
                         tile_candidates=int(tiles.get("candidates", DEFAULT_TILE_CANDIDATES)),
                         tile_proposals=int(tiles.get("proposals", DEFAULT_TILE_PROPOSALS)),
                         tile_threshold=tiles.get("score_threshold"))
        if sub and refiner_threshold is not None:
            extra["refiner_threshold"] = refiner_threshold
        if sub and tile_threshold is not None:
            extra["tile_threshold"] = tile_threshold
        det = cls(model, runtime=runtime, threads=threads, refiner=refiner,
                  score_threshold=thr if score_threshold is None else score_threshold, **extra)
        det.name, det.sha256 = name, entry["sha256"]
        det.refiner_sha256 = sub["sha256"] if sub else None
        return det

    def _export_cached(self, model: torch.nn.Module | None = None, prefix: str = "landmarks",
                       input_px: int | None = None) -> Path:
        """Export ``model`` (default: the network) once into a cache file named by a digest
        of its weights."""
        from ledgepose.export import export_onnx

        model = self.model if model is None else model
        px = self.input_px if input_px is None else input_px
        digest = hashlib.sha256()
        for v in model.state_dict().values():
            digest.update(v.detach().cpu().numpy().tobytes())
        cache = Path(tempfile.gettempdir()) / "ledgepose"
        path = cache / f"{prefix}-{digest.hexdigest()[:16]}.onnx"
        if not path.is_file():
            tmp = path.with_suffix(f".{os.getpid()}.tmp.onnx")
            export_onnx(model, tmp, (1, 3, px, px), metadata={"classes": list(LANDMARK_CLASSES)})
            tmp.replace(path)
        return path

    # ---------------------------------------------------------------- inference
    def preprocess(self, rgb: Any, name: str = "rgb") -> np.ndarray:
        """HxWx3 uint8 RGB -> ``(3, S, S)`` float32 in [0, 1] (:func:`resize_square`)."""
        return _to_input(self._resized(rgb, name)[0])

    def _resized(self, rgb: Any, name: str) -> tuple[np.ndarray, int, int]:
        """The checked frame resized to ``(S, S, 3)`` uint8, with its width and height."""
        frame = as_numpy_frame(rgb, name)
        if frame.ndim != 3:
            raise ValueError(f"{name} must be an RGB image of shape (H, W, 3), got "
                             f"{describe(frame)}")
        if frame.dtype != np.uint8:
            raise TypeError(f"{name} must be uint8 RGB, got {describe(frame)}")
        h, w = frame.shape[:2]
        return resize_square(np.ascontiguousarray(frame), self.input_px), w, h

    def raw(self, batch: np.ndarray) -> torch.Tensor:
        """Network output ``(B, 7, 7, 15)`` for a preprocessed ``(B, 3, S, S)`` float32 batch."""
        if self._runner is not None:
            return torch.from_numpy(self._runner(batch)[0])
        with torch.inference_mode():
            x = torch.from_numpy(batch).contiguous(memory_format=torch.channels_last)
            return self.model(x).contiguous()

    def batch(self, frames: Sequence[Any]) -> list[Landmark | None]:
        """Detect in several frames (any sizes) in one network call."""
        if len(frames) == 0:
            return []
        prepped = [self._resized(f, f"frames[{i}]") for i, f in enumerate(frames)]
        raw = self.raw(_to_input(np.stack([p[0] for p in prepped])))  # one float pass
        boxes, scores, class_scores = decode_landmarks(raw)
        if self.refiner is not None:
            return self._refine(frames, raw, boxes, scores, [p[1:] for p in prepped])
        return [self._landmark(boxes[i], float(scores[i]), class_scores[i], w, h)
                for i, (_, w, h) in enumerate(prepped)]

    def refiner_raw(self, crops: np.ndarray) -> torch.Tensor:
        """Refiner output ``(B, 10)`` for a ``(B, 3, S, S)`` float32 batch of crops in [0, 1]."""
        if self.refiner is None:
            raise ValueError("this detector has no refiner")
        if self._refiner_runner is not None:
            return torch.from_numpy(self._refiner_runner(crops)[0])
        with torch.inference_mode():
            x = torch.from_numpy(crops).contiguous(memory_format=torch.channels_last)
            return self.refiner(x).contiguous()

    def _refine(self, frames: Sequence[Any], raw: torch.Tensor, boxes: torch.Tensor,
                scores: torch.Tensor, sizes: list[tuple[int, int]]) -> list[Landmark | None]:
        """Second stage: crop the original frames around the network's boxes and refine
        (``refiner_passes`` times, each pass cropping around the previous pass's box); frames
        the refiner rejects try the network's next-best distinct boxes
        (``fallback_proposals``)."""
        picks, props = [], []
        for i, ((w, h), box) in enumerate(zip(sizes, boxes.tolist(), strict=True)):
            px = np.array(box) * (w, h, w, h)
            if float(scores[i]) >= self.proposal_threshold and _valid_box(px):
                picks.append(i)
                props.append(px)
        out: list[Landmark | None] = [None] * len(frames)
        images = {i: np.ascontiguousarray(as_numpy_frame(frames[i])) for i in picks}
        if picks:
            self._cascade(out, picks, [images[i] for i in picks], props, self.refiner_passes,
                          self.refiner_threshold)
            missed = [i for i in picks if out[i] is None]
            if self.fallback_proposals > 1 and missed:
                self._fallback(out, missed, images, raw, sizes)
        if self.tile_fraction:
            self._tiles(out, frames, images)
        return out

    def _cascade(self, out: list[Landmark | None], picks: list[int], images: list[np.ndarray],
                 props: list[np.ndarray], passes: int, threshold: float) -> None:
        """Refine ``props`` (frame px, one per frame ``picks[j]``) ``passes`` times and write
        the landmarks whose last-pass class probability reaches ``threshold`` into ``out``."""
        for _ in range(passes):
            probs, refined = self._refine_once(images, props)
            props = [r if _valid_box(r) else p for r, p in zip(refined, props, strict=True)]
        for j, i in enumerate(picks):
            cls = _accepted(probs[j], threshold)
            if cls is not None:
                out[i] = _make_landmark(cls, refined[j], float(probs[j, cls]), probs[j, :REJECT])

    def _fallback(self, out: list[Landmark | None], missed: list[int],
                  images: dict[int, np.ndarray], raw: torch.Tensor,
                  sizes: list[tuple[int, int]]) -> None:
        """Frames whose best box the refiner rejected: one refiner pass over the network's
        next ``fallback_proposals - 1`` distinct boxes of each (one batch); the most probable
        non-reject crop of a frame then gets the remaining passes."""
        cand, _, _ = landmark_candidates(raw[missed], self.fallback_proposals)
        owners, crops_img, props = [], [], []
        for j, i in enumerate(missed):
            w, h = sizes[i]
            for box in cand[j, 1:].tolist():
                px = np.array(box) * (w, h, w, h)
                if _valid_box(px):
                    owners.append(i)
                    crops_img.append(images[i])
                    props.append(px)
        if not props:
            return
        probs, refined = self._refine_once(crops_img, props)
        best: dict[int, tuple[float, int]] = {}  # frame -> (probability, crop index)
        for k, i in enumerate(owners):
            cls = _accepted(probs[k], self.fallback_threshold)
            if cls is not None and float(probs[k, cls]) > best.get(i, (0,))[0]:
                best[i] = (float(probs[k, cls]), k)
        picks = sorted(best)
        if self.refiner_passes == 1:
            for i in picks:
                k = best[i][1]
                cls = int(probs[k].argmax())
                out[i] = _make_landmark(cls, refined[k], best[i][0], probs[k, :REJECT])
        elif picks:
            boxes = [refined[k] if _valid_box(refined[k]) else props[k]
                     for k in (best[i][1] for i in picks)]
            self._cascade(out, picks, [images[i] for i in picks], boxes, self.refiner_passes - 1,
                          self.fallback_threshold)

    def _tiles(self, out: list[Landmark | None], frames: Sequence[Any],
               images: dict[int, np.ndarray]) -> None:
        """The second look (``tile_fraction``): frames still without a landmark get the network
        on four corner tiles (one batch for all of them) and their best boxes refined."""
        missed = [i for i, o in enumerate(out) if o is None]
        if not missed:
            return
        for i in missed:
            if images.get(i) is None:
                images[i] = np.ascontiguousarray(as_numpy_frame(frames[i]))
        found_all = self._tile_candidates([images[i] for i in missed])
        per_frame = {i: found for i, found in zip(missed, found_all, strict=True) if found}
        slots, props = [], []
        for i, found in per_frame.items():
            found.sort(key=lambda sp: -sp[0])
            for _, px in found[:self.tile_proposals]:
                slots.append(i)
                props.append(px)
        if not slots:
            return
        looks: list[Landmark | None] = [None] * len(slots)
        self._cascade(looks, list(range(len(slots))), [images[i] for i in slots], props,
                      self.refiner_passes, self.tile_threshold)
        for i, look in zip(slots, looks, strict=True):
            if look is not None and (out[i] is None or look.score > out[i].score):
                out[i] = look

    def _tile_candidates(self, images: list[np.ndarray]) -> list[list[tuple[float, np.ndarray]]]:
        """Per image: ``(network score, box in frame px)`` of the ``tile_candidates`` best boxes
        of each of its four corner tiles (``tile_fraction``), those with a valid box and a
        score >= ``proposal_threshold``; one network batch for all tiles."""
        small, owners, offsets = [], [], []
        for i, img in enumerate(images):
            h, w = img.shape[:2]
            tw, th = round(w * self.tile_fraction), round(h * self.tile_fraction)
            for y in (0, h - th):
                for x in (0, w - tw):
                    small.append(resize_square(np.ascontiguousarray(img[y:y + th, x:x + tw]),
                                               self.input_px))
                    owners.append(i)
                    offsets.append((x, y, tw, th))
        out: list[list[tuple[float, np.ndarray]]] = [[] for _ in images]
        if not small:
            return out
        cand, cand_scores, _ = landmark_candidates(self.raw(_to_input(np.stack(small))),
                                                   self.tile_candidates)
        for j, i in enumerate(owners):
            x, y, tw, th = offsets[j]
            for box, score in zip(cand[j].tolist(), cand_scores[j].tolist(), strict=True):
                px = np.array(box) * (tw, th, tw, th) + (x, y, x, y)
                if score >= self.proposal_threshold and _valid_box(px):
                    out[i].append((score, px))
        return out

    def proposals(self, frames: Sequence[Any], k: int = 3, tiles: bool = True
                  ) -> list[list[np.ndarray]]:
        """Every box the refiner could be shown, per frame (frame px xyxy): the network's
        ``k`` best distinct boxes on the whole frame and, with ``tiles`` and a
        ``tile_fraction``, the ``tile_candidates`` best of each corner tile; boxes with a
        network score >= ``proposal_threshold``. For mining hard examples
        (:func:`ledgepose.train.landmark_refiner.mine_hard_boxes`)."""
        prepped = [self._resized(f, f"frames[{i}]") for i, f in enumerate(frames)]
        if not prepped:
            return []
        raw = self.raw(_to_input(np.stack([p[0] for p in prepped])))
        cand, scores, _ = landmark_candidates(raw, k)
        out = []
        for j, (_, w, h) in enumerate(prepped):
            boxes = [np.array(b) * (w, h, w, h) for b, sc in zip(cand[j].tolist(),
                                                                 scores[j].tolist(), strict=True)
                     if sc >= self.proposal_threshold]
            out.append([b for b in boxes if _valid_box(b)])
        if tiles and self.tile_fraction:
            images = [np.ascontiguousarray(as_numpy_frame(f)) for f in frames]
            for j, found in enumerate(self._tile_candidates(images)):
                out[j] += [px for _, px in found]
        return out

    def _refine_once(self, images: list[np.ndarray], boxes_px: list[np.ndarray]
                     ) -> tuple[torch.Tensor, list[np.ndarray]]:
        """One refiner pass: class probabilities ``(N, 6)`` and boxes (frame px) ``N x (4,)``."""
        cfg = self.refiner.config
        crops, affines = zip(*[crop_square(f, b, cfg) for f, b in zip(images, boxes_px,
                                                                        strict=True)],
                             strict=True)
        x = np.ascontiguousarray(np.stack(crops).transpose(0, 3, 1, 2), np.float32) / 255
        probs, fracs = decode_refiner(self.refiner_raw(x).float())
        return probs, [crop_to_frame_boxes(f, a, cfg.input_px)
                       for f, a in zip(fracs.numpy(), affines, strict=True)]

    def __call__(self, rgb: Any) -> Landmark | None:
        """Detect the landmark in one HxWx3 uint8 RGB frame of any size.

        Returns:
            :class:`ledgepose.Landmark` (``box`` in the frame's pixels) or ``None`` when the
            best class score is below ``score_threshold``.

        Raises:
            TypeError: not an array / tensor, or not uint8.
            ValueError: not of shape (H, W, 3), or empty.
        """
        return self.batch([rgb])[0]

    def _landmark(self, box: torch.Tensor, score: float, class_scores: torch.Tensor,
                  w: int, h: int) -> Landmark | None:
        if score < self.score_threshold:
            return None
        return _make_landmark(int(class_scores.argmax()), box * torch.tensor([w, h, w, h]),
                              score, class_scores)


def _to_input(small: np.ndarray) -> np.ndarray:
    """``(..., S, S, 3)`` uint8 -> ``(..., 3, S, S)`` C-contiguous float32 in [0, 1]."""
    x = np.ascontiguousarray(np.moveaxis(small, -1, -3), np.float32)
    x *= 1.0 / 255
    return x


def _make_landmark(cls: int, box_px: Any, score: float, class_scores: Any) -> Landmark:
    """A :class:`Landmark` of class index ``cls`` with its ``(4,)`` box in frame pixels and
    the five per-class scores (tensor or array)."""
    x1, y1, x2, y2 = (float(v) for v in box_px)
    return Landmark(label=LANDMARK_CLASSES[cls], box=(x1, y1, x2, y2), score=score,
                    class_scores={c: float(v) for c, v in zip(
                        LANDMARK_CLASSES, class_scores.tolist(), strict=True)},
                    center_px=((x1 + x2) / 2, (y1 + y2) / 2))


def cli_export(argv: list[str]) -> int:
    """``ledgepose export landmarks --onnx F [--name NAME]``: the shipped network to ONNX."""
    from ledgepose.export import export_onnx

    p = argparse.ArgumentParser(prog="ledgepose export landmarks",
                                description="Export the landmark network to ONNX.")
    p.add_argument("--onnx", required=True, help="output .onnx file")
    p.add_argument("--name", default=None, help="manifest entry (default: the default one)")
    args = p.parse_args(argv)
    try:
        det = LandmarkDetector.from_pretrained(args.name)
    except ValueError as exc:
        print(f"ledgepose export landmarks: {exc}")
        return 1
    path = export_onnx(det.model, args.onnx, (1, 3, det.input_px, det.input_px),
                       metadata={"classes": list(LANDMARK_CLASSES), "name": det.name,
                                 "weights_sha256": det.sha256, "input": "RGB [0, 1] NCHW",
                                 "output": "(B, 7, 7, 15) raw; see ledgepose.models.landmark_net"})
    print(f"wrote {path}")
    return 0
