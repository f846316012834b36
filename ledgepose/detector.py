"""The ledge detector at the public API: :class:`LedgeDetector` (YOLOv2 with the ledge-axis
head, torch or onnxruntime) and ``ledgepose export ledge``.

Weights are data: ``models/weights/manifest.json`` lists each shipped network
(``{"default": name, "models": {name: entry}}``; an entry holds the file, its sha256, the
model config, anchors, input size, classes, training recipe and measured metrics). Loading
uses ``torch.load(weights_only=True)`` after checking the sha256; no network access ever.

Frames: uint16 counts, uint8, float (e.g. degrees C) or palette RGB (inverted through
:func:`ledgepose.io.to_scalar`); each is normalised by percentiles and letterboxed to the
network size, and the boxes are mapped back to raw frame pixels ``(x1, y1, x2, y2)``.
``angle_deg`` is the predicted long-axis angle ``atan2(dv, du) mod 180`` (letterboxing
scales both axes alike, so it needs no mapping).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ledgepose.models.yolov2 import DecodedYOLOv2, YOLOv2, YOLOv2Config, postprocess
from ledgepose.preprocess import PreprocessConfig, boxes_from_network, preprocess_frames
from ledgepose.types import RUNTIMES, Detection
from ledgepose.weights import (
    check_file,
    manifest_entry,
    sha256_file,
    weights_dir,
    write_manifest,
)
from ledgepose.weights import read_manifest as _read_manifest

__all__ = ["LedgeDetector", "DetectorConfig", "read_manifest", "sha256_file", "load_weights",
           "weights_dir", "write_shipped_weights", "cli_export", "MANIFEST", "OUTPUT_NAMES",
           "RUNTIMES", "calibration_batches", "write_int8", "ship_int8",
           "shipped_score_threshold", "shipped_detector_config", "kept_at_threshold"]

MANIFEST = "manifest.json"
OUTPUT_NAMES = ("boxes", "scores", "labels", "angles")


@dataclass(frozen=True)
class DetectorConfig:
    """Args:
    score_threshold: least objectness x class probability kept.
    iou_threshold: NMS overlap above which the lower-scoring box is dropped.
    max_detections: at most this many per frame.
    threads: CPU threads for torch / onnxruntime (None: ``LEDGEPOSE_THREADS`` or 2).
    batch_size: frames per forward pass in :meth:`LedgeDetector.batch`.
    axis_score_threshold: a box whose predicted ledge axis (``angle_deg``) lies within
        ``axis_window_deg`` of an image axis is kept from this score instead (``None``:
        ``score_threshold`` for every box; a head without the angle has no such rule). A
        ledge near an image axis has a thin box, a few pixels across cost most of its IoU,
        and YOLOv2's objectness, trained to the IoU of the predicted box (darknet's
        rescore), scores such boxes low: on 300 tuning frames (seed 800000,
        ``docs/experiments/s23/near_axis.py``) the twenty-third session's detector's right
        boxes within 5 deg of an axis scored a median 0.52 against 0.85 at 30-45 deg, and 8
        of 38 such ledges had no box at 0.40. The shipped manifest sets 0.25 within 10 deg
        (kept for the detector fine-tuned since with objectness trained to 1,
        ``ledgepose train ledge --no-rescore``).
    axis_window_deg: see ``axis_score_threshold`` (degrees, in (0, 45]).
    """

    score_threshold: float = 0.25
    iou_threshold: float = 0.45
    max_detections: int = 10
    threads: int | None = None
    batch_size: int = 16
    axis_score_threshold: float | None = None
    axis_window_deg: float = 10.0

    def __post_init__(self) -> None:
        a = self.axis_score_threshold
        if a is not None and (isinstance(a, bool) or not isinstance(a, (int, float))
                              or not 0.0 <= a < 1.0):
            raise ValueError(f"DetectorConfig.axis_score_threshold must be None or a number in "
                             f"[0, 1), got {a!r}")
        w = self.axis_window_deg
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0.0 < w <= 45.0:
            raise ValueError(f"DetectorConfig.axis_window_deg must be a number in (0, 45], "
                             f"got {w!r}")


def kept_at_threshold(scores: Any, angles_deg: Any, config: DetectorConfig) -> np.ndarray:
    """Which detections :class:`LedgeDetector` keeps under ``config``'s thresholds: score at
    least ``score_threshold``, or ``axis_score_threshold`` where the angle lies within
    ``axis_window_deg`` of an image axis (``angles_deg`` ``None`` or NaN: no angle, the
    plain threshold).

    Shape:
        ``scores``, ``angles_deg``: ``(N,)``; returns a bool ``(N,)`` array.

    Example:
        >>> cfg = DetectorConfig(score_threshold=0.4, axis_score_threshold=0.25)
        >>> kept_at_threshold([0.5, 0.3, 0.3], [45.0, 3.0, 30.0], cfg).tolist()
        [True, True, False]
    """
    s = np.asarray(scores, np.float64).reshape(-1)
    keep = s >= config.score_threshold
    if config.axis_score_threshold is None or angles_deg is None:
        return keep
    a = np.asarray(angles_deg, np.float64).reshape(-1) % 90.0
    near = np.minimum(a, 90.0 - a) < config.axis_window_deg  # NaN angles compare False
    return keep | (near & (s >= config.axis_score_threshold))


def read_manifest(path: str | Path | None = None) -> dict[str, Any]:
    """The detector weights manifest; ``ValueError`` naming the path when missing/invalid."""
    path = Path(path) if path else weights_dir() / MANIFEST
    return _read_manifest(path, "ledge detector weights")


def load_weights(path: str | Path, sha256: str | None = None) -> dict[str, Any]:
    """Load a weights file with ``weights_only=True`` after checking its sha256.

    Raises:
        ValueError: the file is missing, its sha256 differs from ``sha256`` (corrupt or
            tampered), or it is not a ledge detector weights file (the message names the path).
    """
    path = check_file(path, sha256, "ledge detector weights")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a bad pickle/zip
        raise ValueError(f"could not load ledge detector weights {path}: {exc}") from None
    if not isinstance(payload, dict) or "state_dict" not in payload or "model" not in payload:
        raise ValueError(f"{path} is not a ledge detector weights file (no state_dict/model)")
    return payload


def _model_from_payload(payload: dict[str, Any]) -> YOLOv2:
    m = payload["model"]
    cfg = YOLOv2Config(width=float(m["width"]),
                       anchors=tuple(tuple(float(v) for v in a) for a in m["anchors"]),
                       classes=tuple(m["classes"]), angle=bool(m["angle"]),
                       in_channels=int(m.get("in_channels", 1)))
    model = YOLOv2(cfg)
    model.load_state_dict(payload["state_dict"])
    return model.eval()


def _onnx_cache(model: YOLOv2, input_hw: tuple[int, int], key: str) -> Path:
    """Export once per weights hash into the cache folder (``LEDGEPOSE_CACHE`` or
    ``~/.cache/ledgepose``); returns the ``.onnx`` path."""
    from ledgepose.export import export_onnx

    base = Path(os.environ.get("LEDGEPOSE_CACHE", Path.home() / ".cache" / "ledgepose"))
    try:
        base.mkdir(parents=True, exist_ok=True)
    except OSError:  # read-only home: fall back to the temp folder
        base = Path(tempfile.gettempdir()) / "ledgepose"
        base.mkdir(parents=True, exist_ok=True)
    path = base / f"ledge_{key[:16]}_{input_hw[0]}x{input_hw[1]}.onnx"
    if not path.is_file():
        with tempfile.TemporaryDirectory(dir=base) as tmp:
            tmp_path = Path(tmp) / path.name
            export_onnx(DecodedYOLOv2(model), tmp_path, (1, 1, *input_hw),
                        metadata=_metadata(model, input_hw), output_names=OUTPUT_NAMES)
            os.replace(tmp_path, path)
    return path


def _metadata(model: YOLOv2, input_hw: tuple[int, int]) -> dict[str, Any]:
    c = model.config
    return {"anchors": [list(a) for a in c.anchors], "input_hw": list(input_hw),
            "classes": list(c.classes), "width": c.width, "angle": c.angle,
            "outputs": list(OUTPUT_NAMES), "box_format": "xyxy network-input pixels",
            "preprocess": "percentile 1-99 normalise to [0,1], letterbox, pad 0.5"}


class LedgeDetector:
    """Ledge boxes (with the axis angle) in thermal frames.

    Example:
        >>> import numpy as np
        >>> det = LedgeDetector.from_pretrained(runtime="torch")
        >>> frame = np.full((288, 382), 1250, np.uint16)  # uint16 Optris counts, 25 degC
        >>> dets = det(frame)        # list[Detection], best first; [] when no ledge
        >>> isinstance(dets, list) and all(d.label == "ledge" for d in dets)
        True

    Args:
        model: the YOLOv2 network (eval mode).
        input_hw: network input ``(h, w)``.
        runtime: ``"torch"`` (eager), ``"onnx"`` (onnxruntime, threads set) or
            ``"onnx-int8"`` (onnxruntime on the static INT8 model, see
            :func:`ledgepose.export.quantize_int8`; it needs ``onnx_path``, which
            :meth:`from_pretrained` takes from the manifest).
        config: thresholds and threads.
        onnx_path: the exported model for ``runtime="onnx"`` (exported on demand if None) or
            the INT8 model for ``"onnx-int8"``.
        name: the manifest entry name, for reports.
    """

    def __init__(self, model: YOLOv2, input_hw: tuple[int, int], runtime: str = "onnx",
                 config: DetectorConfig = DetectorConfig(), onnx_path: str | Path | None = None,
                 name: str | None = None, key: str | None = None) -> None:
        if runtime not in RUNTIMES:
            raise ValueError(f"runtime must be one of {RUNTIMES}, got {runtime!r}")
        if runtime == "onnx-int8" and onnx_path is None:
            raise ValueError("runtime='onnx-int8' needs onnx_path, an INT8 model (write one "
                             "with 'ledgepose export ledge --int8 --onnx F')")
        self.model = model.eval()
        self.input_hw = (int(input_hw[0]), int(input_hw[1]))
        self.runtime = runtime
        self.config = config
        self.name = name
        self.classes = tuple(model.config.classes)
        self.pre = PreprocessConfig(input_hw=self.input_hw)
        self.threads = config.threads or int(os.environ.get("LEDGEPOSE_THREADS", "2"))
        self._decoded = DecodedYOLOv2(self.model)
        self._runner = None
        if runtime != "torch":
            from ledgepose.export import OnnxRunner

            path = onnx_path or _onnx_cache(model, self.input_hw, key or _state_key(model))
            # ORT_ENABLE_ALL measured 10.5 ms vs 13.9 ms (EXTENDED) per frame here (w 0.25)
            self._runner = OnnxRunner(path, threads=self.threads, optimization="all")

    @classmethod
    def from_pretrained(cls, name: str | None = None, runtime: str = "onnx",
                        config: DetectorConfig | None = None, manifest: str | Path | None = None,
                        **overrides: Any) -> LedgeDetector:
        """The shipped detector (``models/weights``), checked against the manifest's sha256.

        Args:
            name: manifest entry (default: the manifest's ``default``).
            runtime: ``"onnx"`` (default), ``"onnx-int8"`` (the entry's shipped INT8 model,
                sub-entry ``int8``, checked against its sha256) or ``"torch"``.
            config: thresholds/threads; ``overrides`` replace single fields
                (``score_threshold=0.5``). The default thresholds are the manifest's (its
                ``score_threshold``, and ``axis_score_threshold`` / ``axis_window_deg``
                where it lists them: see :class:`DetectorConfig`).
        """
        man = read_manifest(manifest)
        base = Path(manifest).parent if manifest else weights_dir()
        name, entry, path = manifest_entry(man, name, base, "ledge detector")
        payload = load_weights(path, entry["sha256"])
        cfg = config or _entry_config(entry)
        cfg = replace(cfg, **overrides) if overrides else cfg
        onnx_path = _shipped_int8(entry, base, name) if runtime == "onnx-int8" else None
        return cls(_model_from_payload(payload), tuple(entry["input_hw"]), runtime, cfg,
                   onnx_path=onnx_path, name=name, key=entry["sha256"])

    @classmethod
    def from_weights(cls, path: str | Path, runtime: str = "torch",
                     config: DetectorConfig = DetectorConfig(),
                     sha256: str | None = None) -> LedgeDetector:
        """A detector from a weights file written by training (``best.pt``)."""
        payload = load_weights(path, sha256)
        return cls(_model_from_payload(payload), tuple(payload.get("input_hw", (288, 384))),
                   runtime, config, name=Path(path).stem, key=sha256 or sha256_file(path))

    def __call__(self, frame: Any) -> list[Detection]:
        """Detections in one frame, best first (``[]`` when none passes the threshold).

        Raises:
            TypeError / ValueError: not an array, unsupported dtype, wrong shape, empty,
                or no finite value (the message names ``frame``).
        """
        return self.batch([frame])[0]

    def batch(self, frames: Sequence[Any]) -> list[list[Detection]]:
        """Detections for each frame of ``frames`` (any mix of sizes and kinds)."""
        if isinstance(frames, (np.ndarray, torch.Tensor)) and frames.ndim == 2:
            raise ValueError("frames must be a sequence of frames; got one (H, W) array — "
                             "call the detector on it directly")
        out: list[list[Detection]] = []
        step = max(1, self.config.batch_size)
        for i in range(0, len(frames), step):
            chunk = frames[i:i + step]
            x, params = preprocess_frames(chunk, self.pre)
            shapes = [_frame_hw(f) for f in chunk]
            out.extend(self._detect(x, params, shapes))
        if not out and len(frames) == 0:
            return []
        return out

    def raw_outputs(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Decoded network outputs for a preprocessed batch ``(B, 1, h, w)``:
        ``boxes (B, N, 4)`` network pixels, ``scores``, ``labels``, ``angles`` ``(B, N)``."""
        if self._runner is not None:
            return tuple(torch.from_numpy(o) for o in self._runner(x))
        prev = torch.get_num_threads()
        torch.set_num_threads(self.threads)
        try:
            with torch.inference_mode():
                return self._decoded(x)
        finally:
            torch.set_num_threads(prev)

    def _detect(self, x: torch.Tensor, params: torch.Tensor,
                shapes: list[tuple[int, int]]) -> list[list[Detection]]:
        c = self.config
        axis = c.axis_score_threshold is not None and self.model.config.angle
        floor = min(c.score_threshold, c.axis_score_threshold) if axis else c.score_threshold
        kept = postprocess(*self.raw_outputs(x), score_threshold=floor,
                           iou_threshold=c.iou_threshold, max_det=c.max_detections)
        result = []
        for k, det in enumerate(kept):
            if axis:
                sel = torch.from_numpy(kept_at_threshold(det["scores"].numpy(),
                                                         det["angles"].numpy(), c))
                det = {key: v[sel] for key, v in det.items()}
            boxes = boxes_from_network(det["boxes"][None].float(), params[k:k + 1])[0]
            h, w = shapes[k]
            boxes[:, 0::2] = boxes[:, 0::2].clamp(-0.5, w - 0.5)
            boxes[:, 1::2] = boxes[:, 1::2].clamp(-0.5, h - 0.5)
            result.append([
                Detection(box=tuple(float(v) for v in b), score=float(s),
                          label=self.classes[int(lab)],
                          angle_deg=float(a) if self.model.config.angle else None)
                for b, s, lab, a in zip(boxes.tolist(), det["scores"].tolist(),
                                        det["labels"].tolist(), det["angles"].tolist(),
                                        strict=True)])
        return result

    def export_onnx(self, path: str | Path) -> Path:
        """Write the decoded network as ONNX (pinned opset, dynamic batch, metadata)."""
        from ledgepose.export import export_onnx

        meta = {**_metadata(self.model, self.input_hw), "name": self.name or ""}
        return export_onnx(DecodedYOLOv2(self.model), path, (1, 1, *self.input_hw),
                           metadata=meta, output_names=OUTPUT_NAMES)


def _shipped_int8(entry: dict[str, Any], base: Path, name: str) -> Path:
    """The INT8 model of a manifest entry, its sha256 checked (``ValueError`` otherwise)."""
    sub = entry.get("int8")
    if not sub:
        raise ValueError(f"ledge detector {name!r} ships no INT8 model (manifest sub-entry "
                         "'int8'); write one with 'ledgepose export ledge --int8 --onnx F'")
    return check_file(base / sub["file"], sub["sha256"], "ledge detector INT8 weights")


def calibration_batches(det: LedgeDetector, frames: Sequence[Any] | None = None, n: int = 128,
                        seed: int = 910) -> list[np.ndarray]:
    """Network inputs ``(1, 1, h, w)`` float32 for INT8 calibration: ``frames`` preprocessed
    as at inference, or ``n`` rendered thermal scenes (``scene_seed(seed, i)``, all presets,
    negatives included; seed 910 is neither a training nor a bench seed)."""
    if frames is None:
        from ledgepose.synth.thermal import render_scene, scene_seed

        frames = [render_scene(scene_seed(seed, i)).frame for i in range(n)]
    return [preprocess_frames([f], det.pre)[0].numpy() for f in frames]


def write_int8(det: LedgeDetector, path: str | Path, frames: Sequence[Any] | None = None,
               n: int = 128, seed: int = 910) -> Path:
    """Export ``det``'s network and quantise it to a static INT8 model at ``path``."""
    from ledgepose.export import quantize_int8

    batches = calibration_batches(det, frames, n, seed)
    with tempfile.TemporaryDirectory() as tmp:
        fp32 = det.export_onnx(Path(tmp) / "fp32.onnx")
        calib = (f"{len(batches)} frames given" if frames is not None
                 else f"{n} rendered scenes, scene_seed({seed}, i)")
        return quantize_int8(fp32, path, batches, metadata={"calibration_frames": calib})


def ship_int8(name: str | None = None, n: int = 128, seed: int = 910,
              out_dir: str | Path | None = None, metrics: dict[str, Any] | None = None) -> Path:
    """Quantise the shipped detector ``name`` and list the INT8 model in the manifest
    (sub-entry ``int8``: file, sha256, bytes, calibration, command, ``metrics``).
    Re-shipping the float weights (:func:`write_shipped_weights`) drops the sub-entry, since
    the INT8 model belongs to the weights it was made from."""
    out_dir = Path(out_dir) if out_dir else weights_dir()
    man_path = out_dir / MANIFEST
    det = LedgeDetector.from_pretrained(name, runtime="torch", manifest=man_path)
    dst = write_int8(det, out_dir / f"{det.name}.int8.onnx", n=n, seed=seed)
    man = read_manifest(man_path)
    man["models"][det.name]["int8"] = {
        "file": dst.name, "sha256": sha256_file(dst), "bytes": dst.stat().st_size,
        "format": "ONNX QDQ, int8 per-channel weights, uint8 activations (min/max); the "
                  "first and the last convolution stay float",
        "calibration": f"{n} rendered scenes, scene_seed({seed}, i) (not a training or a bench "
                       "seed)",
        "command": f"ledgepose export ledge --int8 --ship --calib-n {n} --calib-seed {seed}",
        "weights_sha256": man["models"][det.name]["sha256"], "metrics": metrics or {}}
    write_manifest(man_path, man)
    return dst


def _frame_hw(frame: Any) -> tuple[int, int]:
    shape = getattr(frame, "shape", None)
    if shape is None or len(shape) < 2:
        return (0, 0)  # preprocess_frames has already raised for such input
    if isinstance(frame, torch.Tensor) and len(shape) == 3 and shape[0] in (1, 3):
        return int(shape[1]), int(shape[2])
    return int(shape[0]), int(shape[1])


def _entry_threshold(entry: dict[str, Any]) -> float:
    """A manifest entry's score threshold (0.25 when it lists none)."""
    return float(entry.get("score_threshold", 0.25))


def _entry_config(entry: dict[str, Any], **fields: Any) -> DetectorConfig:
    """A manifest entry's thresholds (its score threshold, and its near-axis threshold and
    window where it lists them) as a :class:`DetectorConfig`, ``fields`` replacing any."""
    axis = entry.get("axis_score_threshold")
    base = {"score_threshold": _entry_threshold(entry),
            "axis_score_threshold": None if axis is None else float(axis),
            "axis_window_deg": float(entry.get("axis_window_deg", 10.0))}
    return DetectorConfig(**{**base, **fields})


def shipped_score_threshold(name: str | None = None, manifest: str | Path | None = None
                            ) -> float:
    """The score threshold the manifest lists for detector ``name`` (default: the default
    detector), the one :meth:`LedgeDetector.from_pretrained` applies; no weights are read."""
    return shipped_detector_config(name, manifest).score_threshold


def shipped_detector_config(name: str | None = None, manifest: str | Path | None = None,
                            **fields: Any) -> DetectorConfig:
    """The thresholds :meth:`LedgeDetector.from_pretrained` applies to detector ``name``
    (default: the default detector): the manifest's score threshold and near-axis rule,
    ``fields`` (e.g. ``threads=1``) replacing any; no weights are read."""
    base = Path(manifest).parent if manifest else weights_dir()
    _, entry, _ = manifest_entry(read_manifest(manifest), name, base, "ledge detector")
    return _entry_config(entry, **fields)


def _state_key(model: YOLOv2) -> str:
    h = hashlib.sha256()
    for k, v in model.state_dict().items():
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


#: Manifest keys of a detector entry that other functions write (the INT8 and box-refiner
#: sub-entries) or :func:`write_shipped_weights` writes from its own arguments; ``notes`` may
#: not replace them.
_RESERVED_KEYS = frozenset({"box_refiner", "int8", "axis_score_threshold", "axis_window_deg"})


def write_shipped_weights(weights: str | Path, name: str, recipe: dict[str, Any],
                          metrics: dict[str, Any], out_dir: str | Path | None = None,
                          score_threshold: float = 0.25, make_default: bool = True,
                          axis_score_threshold: float | None = None,
                          axis_window_deg: float = 10.0,
                          notes: dict[str, Any] | None = None) -> Path:
    """Copy a training ``best.pt`` into the weights folder and record it in the manifest.

    The entry: file, sha256, size, model config (width, anchors, classes, angle), input
    size, score threshold, the near-axis rule when ``axis_score_threshold`` is given
    (:class:`DetectorConfig`; listed as ``axis_score_threshold`` / ``axis_window_deg``,
    which :meth:`LedgeDetector.from_pretrained` applies), training recipe, measured metrics,
    and ``notes`` (further keys, e.g. how a threshold was chosen). A shipped box refiner of
    the same name stays listed; an INT8 model does not (:func:`ship_int8` makes a new one).

    Raises:
        ValueError: a threshold or window out of range (as :class:`DetectorConfig`), or a
            ``notes`` key that is one of the entry's own.

    Returns:
        the path of the shipped weights file.
    """
    DetectorConfig(score_threshold=score_threshold, axis_score_threshold=axis_score_threshold,
                   axis_window_deg=axis_window_deg)  # checks the values before any write
    out_dir = Path(out_dir) if out_dir else weights_dir()
    payload = load_weights(weights)
    dst = out_dir / f"{name}.pt"
    man_path = out_dir / MANIFEST
    man = read_manifest(man_path) if man_path.is_file() else {"default": name, "models": {}}
    keep = {k: v for k, v in man["models"].get(name, {}).items() if k == "box_refiner"}
    entry = {  # sha256 and size of the source: the copy's
        "file": dst.name, "sha256": sha256_file(weights), "bytes": Path(weights).stat().st_size,
        "architecture": "YOLOv2 (DarkNet-19, passthrough with darknet reorg) + ledge-axis head",
        "config": {k: payload["model"][k] for k in ("width", "classes", "angle", "in_channels")},
        "anchors": payload["model"]["anchors"], "anchors_unit": "grid cells (stride 32)",
        "input_hw": list(payload.get("input_hw", (288, 384))), "classes": payload["model"][
            "classes"], "score_threshold": score_threshold, "training": recipe,
        "metrics": metrics, **keep,  # a shipped box refiner stays listed
    }
    clash = sorted(set(notes or {}) & (set(entry) | _RESERVED_KEYS))
    if clash:
        raise ValueError(f"notes may not replace the entry's own keys: {clash}")
    if axis_score_threshold is not None:
        entry.update(axis_score_threshold=axis_score_threshold, axis_window_deg=axis_window_deg)
    entry.update(notes or {})
    out_dir.mkdir(parents=True, exist_ok=True)
    if Path(weights).resolve() != dst.resolve():
        shutil.copyfile(weights, dst)
    man["models"][name] = entry
    if make_default:
        man["default"] = name
    write_manifest(man_path, man)
    return dst


def load_box_refiner(name: str | None = None, manifest: str | Path | None = None) -> Any:
    """The shipped box refiner of detector ``name`` (manifest sub-entry ``box_refiner``),
    checked against its sha256, in eval mode; ``None`` when the entry lists none."""
    from ledgepose.models.ledge_refiner import LedgeRefiner

    man = read_manifest(manifest)
    base = Path(manifest).parent if manifest else weights_dir()
    _, entry, _ = manifest_entry(man, name, base, "ledge detector")
    sub = entry.get("box_refiner")
    if not sub:
        return None
    return LedgeRefiner.from_payload(load_weights(base / sub["file"], sub["sha256"]))


def cli_export(argv: list[str]) -> int:
    """``ledgepose export ledge --onnx OUT.onnx [--weights best.pt | --name NAME] [--int8
    [--calib DIR | --calib-n N --calib-seed S]]``, or ``--int8 --ship`` to quantise the
    shipped detector into ``models/weights`` and list it in the manifest."""
    p = argparse.ArgumentParser(prog="ledgepose export ledge",
                                description="Export the ledge detector to ONNX (decoded outputs "
                                            "boxes/scores/labels/angles; NMS stays outside).")
    p.add_argument("--onnx", type=Path, help="output .onnx file")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--weights", type=Path, help="a weights file from training (best.pt)")
    src.add_argument("--name", help="a shipped manifest entry (default: the default)")
    p.add_argument("--int8", action="store_true",
                   help="static INT8 quantisation (QDQ), calibrated on --calib frames or on "
                        "rendered scenes")
    p.add_argument("--calib", type=Path,
                   help="folder of representative frames for INT8 calibration (PNG/TIFF/JPEG/NPY)")
    p.add_argument("--calib-n", type=int, default=128,
                   help="rendered calibration scenes without --calib (default 128)")
    p.add_argument("--calib-seed", type=int, default=910)
    p.add_argument("--ship", action="store_true",
                   help="with --int8: write the shipped detector's INT8 model into "
                        "models/weights and list it in the manifest")
    a = p.parse_args(argv)
    if a.ship and not a.int8:
        p.error("--ship goes with --int8")
    if a.ship and (a.weights or a.calib or a.onnx):
        p.error("--ship quantises the shipped weights on rendered scenes; it takes no "
                "--weights, --calib or --onnx")
    if not a.ship and a.onnx is None:
        p.error("--onnx is required")
    if a.calib_n < 1:
        p.error(f"--calib-n must be >= 1, got {a.calib_n}")
    if a.int8 and not a.calib:
        print(f"INT8: rendering {a.calib_n} calibration scenes (seed {a.calib_seed}) ...",
              flush=True)
    try:
        if a.ship:
            path = ship_int8(a.name, a.calib_n, a.calib_seed)
            print(f"wrote {path} and its manifest entry")
            return 0
        det = (LedgeDetector.from_weights(a.weights, runtime="torch") if a.weights
               else LedgeDetector.from_pretrained(a.name, runtime="torch"))
        if a.int8:
            frames = _calibration_frames(a.calib) if a.calib else None
            path = write_int8(det, a.onnx, frames, a.calib_n, a.calib_seed)
        else:
            path = det.export_onnx(a.onnx)
    except ValueError as exc:
        print(f"ledgepose export ledge: {exc}")
        return 1
    from ledgepose.export import OPSET

    kind = "INT8 (QDQ) " if a.int8 else ""
    print(f"wrote {kind}{path} (opset {OPSET}, input 1x{det.input_hw[0]}x{det.input_hw[1]} "
          f"with dynamic batch, outputs {', '.join(OUTPUT_NAMES)})")
    return 0


def _calibration_frames(folder: Path) -> list[np.ndarray]:
    """Every readable frame under ``folder`` (sorted); ``ValueError`` when there is none."""
    from ledgepose.batch import list_frames
    from ledgepose.io import read_frame

    if not folder.is_dir():
        raise ValueError(f"--calib: not a folder: {folder}")
    frames = []
    for f in (folder / rel for rel in list_frames(folder)):
        try:
            frames.append(read_frame(f))
        except ValueError as exc:
            print(f"  skipping {f}: {exc}")
    if not frames:
        raise ValueError(f"--calib: no readable frame in {folder}")
    return frames
