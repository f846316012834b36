"""Training of the second-stage landmark refiner (``ledgepose train landmark-refiner``).

Data: a folder written by ``ledgepose synth landmarks`` (``truth.jsonl`` with ``file``,
``kind``, ``label``, ``box`` frame pixels xyxy; fakes carry their board's box too). Each scene
is read once and cut into ``input_px`` crops with :func:`ledgepose.models.landmark_refiner.
crop_square`, held in memory as uint8:

* landmark scenes: ``jitters`` crops around the true box moved the way the shipped detector
  errs (centre shift uniform in +-``shift_frac`` of the box size per axis, size scaled by a
  log-uniform factor in ``[scale_min, scale_max]``). Measured on ``lm_val`` (1000 scenes), the
  detector's centre error is 5 % of the size at the median, 19 % at the 95th percentile, and
  its size ratio 0.78-1.76 (5th-95th percentile, median 1.16); the defaults (0.35, 0.6-1.9)
  cover that with a margin;
* the same jitter around the fake's board, labelled ``reject``;
* random boxes (15 px up to half the frame) on empty scenes, and one box beside the board of
  every landmark scene, labelled ``reject``;
* ``distractor_jitters`` crops around every single ring and disc the renderer painted (one
  around each bar and patch), jittered like the board's, labelled ``reject`` unless they hold
  the board (scenes rendered since the renderer records them in ``extra["distractors"]``): a
  lone ring is what the first refiner took for the concentric circles;
* optionally (``--proposals``) one crop around the shipped detector's own box on every scene;
* optionally (``--mine``) hard examples: the boxes on which the shipped refiner answers
  wrongly at a low threshold, among everything the detector could show it (network and tile
  proposals, both passes; :func:`mine_hard_boxes`: any class on a fake or empty scene, a
  wrong class or IoU < 0.5 on a landmark scene; and missed boards: a box of IoU >= 0.5 with
  the truth, the true box included, whose true class gets less than ``MISS_THRESHOLD``), the
  box itself plus ``hard_jitters`` jittered crops around each, labelled by the truth like
  every other crop. The false accepts left after distractor training were such boxes (a
  dark bar, a blob in a texture, letters taken for the T or the circles, in the first look
  and in the tiles), which random and proposal crops rarely hit. The missed boards are small,
  dark or washed-out ones (a refiner fine-tuned with them, in the tenth session, accepted more
  boards and more negatives and was not shipped; see ``docs/RESULTS.md``);
* a crop that holds less than half of its board, or not the board's centre, is ``reject``.

Augmentation per batch: flips and transposition carrying the boxes (every design is
mirror-symmetric, the fake stays asymmetric under any flip, so it stays a fake), the paper's
exposure / saturation / hue jitter, blur and noise, all from :mod:`ledgepose.train.landmarks`.

Validation: the shipped detector runs on the validation scenes; its box (when its score is
above ``proposal_threshold``) is cropped and refined, exactly as
:class:`ledgepose.LandmarkDetector` does. Accuracy = class right and IoU >= 0.5 of the
refined box (IoU is the same in crop fractions and in frame pixels: the crop mapping is a
uniform scale plus a shift); fakes count right when rejected.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from ledgepose.landmarks import _iou, sha256_file  # _iou: the one IoU is_right uses too
from ledgepose.models.landmark_refiner import (
    REJECT,
    LandmarkRefiner,
    RefinerConfig,
    crop_square,
    decode_refiner,
    frame_to_crop_boxes,
    giou,
    refiner_loss,
)
from ledgepose.train.autocast import BF16_MODES, choose_bf16
from ledgepose.train.landmarks import _colour_jitter, _Ema, _flip_turn, _lr_factor

__all__ = ["RefinerTrainConfig", "read_truth", "make_crops", "crop_label", "jitter_box",
           "augment_crops", "evaluate", "train", "ship_refiner", "mine_hard_boxes", "mine_parallel",
           "MINING_THRESHOLD", "MISS_THRESHOLD", "cli"]

# refiner class probability from which a wrong answer is mined (the refiner mined for
# the shipped one ran at 0.85 / 0.90)
MINING_THRESHOLD = 0.3
# a board shown well (IoU >= 0.5) whose true class gets less than this is mined as missed
# (above the refiner thresholds shipped when it was chosen, 0.65 / 0.75: near misses count)
MISS_THRESHOLD = 0.8


@dataclass(frozen=True)
class RefinerTrainConfig:
    """Training recipe (see the module docstring for the crop sampling).

    Args:
        epochs, batch_size, lr, weight_decay, warmup_steps, ema_decay, max_minutes: as in
            :class:`ledgepose.train.landmarks.TrainConfig` (AdamW, warm-up + cosine, EMA).
        exposure, saturation, hue: the paper's (darknet's) colour jitter.
        jitters: crops per landmark / fake scene; shift_frac, scale_min, scale_max: jitter.
        distractor_jitters: crops around each ring / disc distractor (bars, patches: one).
        hard_jitters: jittered crops around each mined hard box (besides the box itself).
        proposal_threshold: detector score above which a validation frame is refined.
        score_threshold: refined class probability below it counts as "no landmark".
        seed: torch / numpy seed; bf16: bfloat16 autocast of the forward pass with
            channels-last tensors: ``"auto"`` (measured at the start,
            :func:`ledgepose.train.autocast.choose_bf16`; one step of 128 crops on one
            thread took 0.62 s float32, 0.22 s bf16 on a CPU with AMX; on an AVX2-only CPU
            bf16 ran 8x slower than float32: 40 against 320 crops/s), ``"on"`` or ``"off"``.
    """

    epochs: int = 200
    batch_size: int = 128
    lr: float = 3e-3
    weight_decay: float = 5e-4
    warmup_steps: int = 300
    ema_decay: float = 0.998
    max_minutes: float | None = None
    exposure: float = 1.5
    saturation: float = 1.5
    hue: float = 0.1
    jitters: int = 6
    distractor_jitters: int = 2
    hard_jitters: int = 8
    shift_frac: float = 0.35
    scale_min: float = 0.6
    scale_max: float = 1.9
    proposal_threshold: float = 0.05
    score_threshold: float = 0.5
    seed: int = 0
    bf16: str = "auto"


# ----------------------------------------------------------------------------- crops
def read_truth(folder: str | Path, limit: int | None = None) -> list[dict[str, Any]]:
    """Rows of ``folder/truth.jsonl`` (``ValueError`` naming the file when missing)."""
    path = Path(folder) / "truth.jsonl"
    if not path.is_file():
        raise ValueError(f"{path} not found: not a folder written by 'ledgepose synth landmarks'")
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return rows[:limit]


def _read_rgb(folder: str | Path, row: dict[str, Any]) -> np.ndarray:
    """The scene image of a truth row as HxWx3 uint8 RGB (``ValueError`` naming the file
    when it cannot be read)."""
    path = Path(folder) / row["file"]
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"could not read image {path}")
    return np.ascontiguousarray(bgr[..., ::-1])


def jitter_box(box: np.ndarray, rng: np.random.Generator, cfg: RefinerTrainConfig
               ) -> np.ndarray:
    """A box like the detector's around the true ``box`` (xyxy px): centre shifted, size
    scaled (aspect kept)."""
    w, h = box[2] - box[0], box[3] - box[1]
    size = max(w, h)
    c = (box[:2] + box[2:]) / 2 + rng.uniform(-cfg.shift_frac, cfg.shift_frac, 2) * size
    s = math.exp(rng.uniform(math.log(cfg.scale_min), math.log(cfg.scale_max)))
    half = np.array([w, h]) * s / 2
    return np.concatenate([c - half, c + half])


def crop_label(label: int, box_frac: np.ndarray) -> int:
    """``label`` if the crop holds at least half of its board and the board's centre, else
    :data:`REJECT`."""
    if label < 0:
        return REJECT
    b = np.asarray(box_frac)
    area = (b[2] - b[0]) * (b[3] - b[1])
    inside = max(0, min(b[2], 1) - max(b[0], 0)) * max(0, min(b[3], 1) - max(b[1], 0))
    centre = (b[:2] + b[2:]) / 2
    ok = area > 0 and inside >= 0.5 * area and bool(((centre > 0) & (centre < 1)).all())
    return int(label) if ok else REJECT


def _random_box(w: int, h: int, rng: np.random.Generator, avoid: np.ndarray | None
                ) -> np.ndarray:
    for _ in range(20):
        s = rng.uniform(15, max(16, min(w, h) / 2))
        x, y = rng.uniform(0, w - s), rng.uniform(0, h - s)
        b = np.array([x, y, x + s, y + s])
        if avoid is None or b[2] < avoid[0] or b[0] > avoid[2] or b[3] < avoid[1] \
                or b[1] > avoid[3]:
            return b
    return b


def _scene_boxes(row: dict, w: int, h: int, rng: np.random.Generator, cfg: RefinerTrainConfig,
                 proposal: np.ndarray | None, hard: list[np.ndarray] = ()) -> list[np.ndarray]:
    truth = np.asarray(row["box"], np.float64) if row.get("box") else None
    boxes = [] if proposal is None else [proposal]
    for b in hard:
        b = np.asarray(b, np.float64)
        boxes += [b] + [jitter_box(b, rng, cfg) for _ in range(cfg.hard_jitters)]
    if truth is None:
        boxes += [_random_box(w, h, rng, None) for _ in range(cfg.jitters)]
    else:
        boxes += [jitter_box(truth, rng, cfg) for _ in range(cfg.jitters)]
        if row["label"] >= 0:
            boxes.append(_random_box(w, h, rng, truth))
    for d in row.get("extra", {}).get("distractors", []):
        n = cfg.distractor_jitters if d["kind"] in ("ring", "disc") else 1
        boxes += [jitter_box(np.asarray(d["box"], np.float64), rng, cfg) for _ in range(n)]
    return boxes


def make_crops(folder: str | Path, rcfg: RefinerConfig, cfg: RefinerTrainConfig,
               proposals: dict[str, np.ndarray] | None = None, limit: int | None = None,
               jitter: bool = True, log=print, hard: dict[str, list] | None = None
               ) -> dict[str, torch.Tensor]:
    """Read every scene once and cut its crops.

    Args:
        folder: a ``ledgepose synth landmarks`` folder.
        proposals: ``file -> detector box`` (frame px): one crop around each (validation uses
            these alone, ``jitter=False``).
        jitter: add the jittered and random crops.
        hard: ``file -> boxes`` (frame px, :func:`mine_hard_boxes`): each box and
            ``cfg.hard_jitters`` jittered copies (with ``jitter`` only).

    Returns:
        ``crops (N, 3, S, S)`` uint8, ``classes (N,)`` int64 (5: reject), ``boxes (N, 4)``
        float32 true crop fractions (zeros where there is no board), ``scene (N,)`` int64
        row index, ``kind (N,)`` int64 (truth label, -1 none, -2 fake).
    """
    rows = read_truth(folder, limit)
    rng = np.random.default_rng(cfg.seed)
    crops, classes, boxes, scene, kind = [], [], [], [], []
    t0 = time.time()
    for i, row in enumerate(rows):
        rgb = _read_rgb(folder, row)
        h, w = rgb.shape[:2]
        prop = None if proposals is None else proposals.get(row["file"])
        cands = _scene_boxes(row, w, h, rng, cfg, prop, (hard or {}).get(row["file"], ())) \
            if jitter else \
            ([] if prop is None else [prop])
        truth = np.asarray(row["box"], np.float64) if row.get("box") else None
        for cand in cands:
            crop, affine = crop_square(rgb, cand, rcfg)
            frac = frame_to_crop_boxes(truth, affine, rcfg.input_px) if truth is not None \
                else np.zeros(4)
            crops.append(crop)
            classes.append(crop_label(row["label"], frac))
            boxes.append(frac if classes[-1] != REJECT else np.zeros(4))
            scene.append(i)
            kind.append(-2 if row["kind"] == "fake" else row["label"])
        if (i + 1) % 1000 == 0:
            log(f"  {i + 1}/{len(rows)} scenes, {len(crops)} crops, {time.time() - t0:.0f} s")
    s = rcfg.input_px
    arr = np.stack(crops) if crops else np.zeros((0, s, s, 3), np.uint8)
    return {"crops": torch.from_numpy(arr).permute(0, 3, 1, 2).contiguous(),
            "classes": torch.tensor(classes, dtype=torch.int64),
            "boxes": torch.tensor(np.array(boxes).reshape(-1, 4), dtype=torch.float32),
            "scene": torch.tensor(scene, dtype=torch.int64),
            "kind": torch.tensor(kind, dtype=torch.int64)}


def detector_proposals(folder: str | Path, threshold: float, limit: int | None = None,
                       threads: int = 1, log=print, network: str | Path | None = None
                       ) -> dict[str, np.ndarray]:
    """The shipped network's box (or ``network``'s, a checkpoint) on every scene whose score
    is above ``threshold`` (``log`` gets a progress line every 1000 scenes)."""
    from ledgepose.train.landmark_thresholds import candidate_detector

    det = candidate_detector(None, threads, network, score_threshold=0.0, refine=False)
    out = {}
    rows = read_truth(folder, limit)
    t0 = time.time()
    for i, row in enumerate(rows):
        if i and i % 1000 == 0:
            log(f"  detector proposals {folder}: {i}/{len(rows)} scenes, "
                f"{time.time() - t0:.0f} s")
        m = det(_read_rgb(folder, row))
        if m is not None and m.score >= threshold and m.box[2] > m.box[0] \
                and m.box[3] > m.box[1]:
            out[row["file"]] = np.array(m.box, np.float64)
    return out


def mine_hard_boxes(folder: str | Path, threshold: float = MINING_THRESHOLD,
                    limit: int | None = None, threads: int = 1, batch_size: int = 32,
                    detector: Any = None, log=print,
                    miss_threshold: float | None = MISS_THRESHOLD,
                    shard: tuple[int, int] = (0, 1)) -> dict[str, list[list[float]]]:
    """The boxes the shipped refiner answers wrongly on a folder's scenes.

    Every box the detector could show the refiner (:meth:`ledgepose.LandmarkDetector.
    proposals`: the network's three best on the frame and on each corner tile) goes through
    the refiner's two passes as the detector runs them (the second crops around the first's
    box). Two kinds of wrong answer give the box that pass was shown:

    - a false accept: a class other than ``reject`` with a probability >= ``threshold``
      (lower than the shipped thresholds, so near misses count too) that is wrong (any class
      on a fake or empty scene; a wrong class or IoU < 0.5 with the truth on a landmark
      scene);
    - a missed board (``miss_threshold``; ``None``: off): on a landmark scene, a box of IoU
      >= 0.5 with the truth (the true box itself is shown too) whose true class gets a
      probability below ``miss_threshold``: small, dark or washed-out boards the refiner
      rejects even when the network found them.

    Args:
        folder: a ``ledgepose synth landmarks`` folder.
        detector: a :class:`ledgepose.LandmarkDetector` with a refiner (default: the shipped
            one on onnxruntime).
        shard: ``(k, n)``: only every ``n``-th scene from the ``k``-th (one of ``n`` workers;
            :func:`mine_parallel`).

    Returns:
        ``file -> [box, ...]`` (frame px xyxy; boxes of IoU >= 0.7 with one already kept are
        dropped) for the scenes with a wrong answer.
    """
    from ledgepose.landmarks import RIGHT_IOU, LandmarkDetector, _valid_box, is_right

    if detector is None:
        detector = LandmarkDetector.from_pretrained(runtime="onnx", threads=threads)
    if detector.refiner is None:
        raise ValueError("mining needs a detector with a refiner")
    k, n = shard
    rows = read_truth(folder, limit)[k::n]
    out: dict[str, list[list[float]]] = {}
    t0 = time.time()
    n_missed = 0
    for start in range(0, len(rows), batch_size):
        chunk = rows[start:start + batch_size]
        frames = [_read_rgb(folder, row) for row in chunk]
        owners, images, shown = [], [], []
        for j, boxes in enumerate(detector.proposals(frames)):
            row = chunk[j]
            if miss_threshold is not None and row["label"] >= 0 and row.get("box"):
                boxes = [*boxes, np.asarray(row["box"], np.float64)]
            owners += [j] * len(boxes)
            images += [frames[j]] * len(boxes)
            shown += boxes
        for _ in range(detector.refiner_passes if shown else 0):
            probs, refined = detector._refine_once(images, shown)
            p, c = probs.max(-1)
            for k, j in enumerate(owners):
                row = chunk[j]
                board = row["label"] >= 0 and bool(row.get("box"))
                wrong = int(c[k]) != REJECT and float(p[k]) >= threshold and not (
                    board and is_right(int(c[k]), refined[k], row["label"], row["box"]))
                missed = (miss_threshold is not None and board and not wrong
                          and float(probs[k, row["label"]]) < miss_threshold
                          and _iou(shown[k], row["box"]) >= RIGHT_IOU)
                if not (wrong or missed):
                    continue
                kept = out.setdefault(row["file"], [])
                box = [float(v) for v in shown[k]]
                if all(_iou(box, b) < 0.7 for b in kept):
                    kept.append(box)
                    n_missed += missed
            shown = [r if _valid_box(r) else s for r, s in zip(refined, shown, strict=True)]
        done = start + len(chunk)
        if done % (batch_size * 40) < batch_size or done == len(rows):
            log(f"  mining {folder}: {done}/{len(rows)} scenes, {len(out)} with a wrong "
                f"answer ({n_missed} missed-board boxes), {time.time() - t0:.0f} s")
    return out


def _mine_shard(folder: str, limit: int | None, miss_threshold: float | None,
                mine_with: str | None, network: str | None, k: int, n: int
                ) -> dict[str, list[list[float]]]:
    """One worker of :func:`mine_parallel` (a spawned process, one thread, its own core)."""
    from ledgepose.train.landmark_thresholds import candidate_detector
    from ledgepose.workers import exit_with_parent, pin_to_cores

    exit_with_parent()
    pin_to_cores(k, 1)
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    detector = candidate_detector(mine_with, 1, network)
    return mine_hard_boxes(folder, limit=limit, detector=detector, shard=(k, n),
                           miss_threshold=miss_threshold,
                           log=lambda m: print(f"[worker {k}] {m.strip()}", flush=True))


def mine_parallel(folder: str | Path, workers: int, limit: int | None = None,
                  miss_threshold: float | None = MISS_THRESHOLD,
                  mine_with: str | Path | None = None, network: str | Path | None = None
                  ) -> dict[str, list[list[float]]]:
    """:func:`mine_hard_boxes` in ``workers`` spawned processes of one thread each, each on
    every ``workers``-th scene (one detector per core beats one detector with all the threads;
    see :class:`ledgepose.LandmarkDetector`). The boxes are those one process finds (each
    scene is mined on its own), in the folder's order. ``mine_with`` / ``network``: a refiner
    / network checkpoint in place of the shipped one (:func:`ledgepose.train.
    landmark_thresholds.candidate_detector`).

    Raises:
        RuntimeError: a worker failed (named, with its error).
    """
    import concurrent.futures as cf
    import multiprocessing as mp

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    args = (str(folder), limit, miss_threshold, None if mine_with is None else str(mine_with),
            None if network is None else str(network))
    found: dict[str, list[list[float]]] = {}
    with cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
        jobs = [pool.submit(_mine_shard, *args, k, workers) for k in range(workers)]
        for k, job in enumerate(jobs):
            try:
                found.update(job.result())
            except Exception as exc:  # a dead process is a BrokenProcessPool here
                raise RuntimeError(f"mining worker {k} of {workers} failed on {folder}: "
                                   f"{type(exc).__name__}: {exc}") from exc
    return {row["file"]: found[row["file"]] for row in read_truth(folder, limit)
            if row["file"] in found}


# ----------------------------------------------------------------------------- augmentation
def _blur_noise(x: torch.Tensor, gen: torch.Generator, p: float = 0.25) -> torch.Tensor:
    """Separable Gaussian blur (sigma in [0.3, 1.2] px, one per batch) on a random quarter of
    the crops and Gaussian noise (sigma up to 0.03) on another, in place. A depthwise
    ``conv2d`` pair: ~10x faster than ``kornia.filters.gaussian_blur2d`` on 64 px crops here."""
    pick = (torch.rand(x.shape[0], generator=gen) < p).nonzero().flatten()
    if len(pick):
        sigma = 0.3 + 0.9 * float(torch.rand(1, generator=gen))
        k = torch.exp(-torch.arange(-2.0, 3.0) ** 2 / (2 * sigma ** 2))
        k = (k / k.sum()).to(x.dtype)
        y = torch.nn.functional.pad(x[pick], (2, 2, 2, 2), mode="replicate")
        y = torch.nn.functional.conv2d(y, k.view(1, 1, 1, 5).expand(3, 1, 1, 5), groups=3)
        x[pick] = torch.nn.functional.conv2d(y, k.view(1, 1, 5, 1).expand(3, 1, 5, 1), groups=3)
    pick = (torch.rand(x.shape[0], generator=gen) < p).nonzero().flatten()
    if len(pick):
        std = 0.03 * torch.rand(len(pick), 1, 1, 1, generator=gen)
        x[pick] += std * torch.randn(x[pick].shape, generator=gen)
    return x.clamp_(0, 1)


def augment_crops(crops_u8: torch.Tensor, boxes: torch.Tensor, cfg: RefinerTrainConfig,
                  gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """uint8 ``(B, 3, S, S)`` + crop-fraction boxes ``(B, 4)`` -> float ``(B, 3, S, S)`` in
    [0, 1] and the moved boxes (flips / transposition, colour jitter, blur, noise)."""
    x, b = _flip_turn(crops_u8, boxes, gen)
    x = _colour_jitter(x.float().div_(255), cfg, gen)  # duck-typed: exposure/saturation/hue
    return _blur_noise(x, gen).contiguous(), b


# ----------------------------------------------------------------------------- evaluation
@torch.inference_mode()
def evaluate(model: torch.nn.Module, val: dict[str, torch.Tensor], n_scenes: dict[str, int],
             score_threshold: float = 0.5, batch_size: int = 512) -> dict[str, float]:
    """Two-stage metrics on proposal crops (one per scene with a proposal).

    Args:
        val: :func:`make_crops` output with ``jitter=False`` (detector proposals).
        n_scenes: ``{"landmark": n, "fake": n, "none": n}`` scenes in the validation folder
            (a scene without a proposal counts as rejected).

    Returns:
        ``accuracy`` (landmark scenes: class right, IoU >= 0.5, probability >= threshold),
        ``mean_iou``, ``fake_rejected``, ``fake_as_circles``, ``none_rejected``.
    """
    model.eval()
    outs = [model(val["crops"][i:i + batch_size].float() / 255).float()
            for i in range(0, len(val["crops"]), batch_size)]
    probs, boxes = decode_refiner(torch.cat(outs)) if outs else (torch.zeros(0, 6),
                                                                 torch.zeros(0, 4))
    p, c = probs.max(-1)
    accepted = (c != REJECT) & (p >= score_threshold)
    kind = val["kind"]
    lm = kind >= 0
    iou = giou(boxes, val["boxes"])[0] * accepted
    ok = lm & accepted & (c == kind) & (iou >= 0.5)
    fake, none = kind == -2, kind == -1
    nl, nf, nn_ = (max(1, n_scenes[k]) for k in ("landmark", "fake", "none"))
    return {"accuracy": float(ok.sum()) / nl, "mean_iou": float(iou[lm].sum()) / nl,
            "fake_rejected": 1 - float((fake & accepted).sum()) / nf,
            "fake_as_circles": float((fake & accepted & (c == 3)).sum()) / nf,
            "none_rejected": 1 - float((none & accepted).sum()) / nn_}


# ----------------------------------------------------------------------------- training
def _save(path: Path, model: torch.nn.Module, rcfg: RefinerConfig, epoch: int, metrics: dict,
          recipe: dict) -> None:
    state = {"model": {k: v.contiguous() for k, v in model.state_dict().items()},
             "config": asdict(rcfg), "epoch": epoch, "metrics": metrics, "recipe": recipe}
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def _step(model, opt, x, cls, b, use_bf16: bool) -> dict[str, torch.Tensor]:
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
        out = model(x.contiguous(memory_format=torch.channels_last))
    parts = refiner_loss(out.float(), cls, b)
    opt.zero_grad(set_to_none=True)
    parts["loss"].backward()
    opt.step()
    return parts


def train(data: dict[str, torch.Tensor], val: dict[str, torch.Tensor] | None,
          n_scenes: dict[str, int], rcfg: RefinerConfig, cfg: RefinerTrainConfig,
          out_dir: str | Path, log=print, init: dict[str, torch.Tensor] | None = None
          ) -> tuple[LandmarkRefiner, dict]:
    """Train; returns the EMA model and its best validation metrics.

    ``init``: a state dict to start from (fine-tuning; its config must be ``rcfg``).

    Writes ``last.pt`` each epoch and ``best.pt`` on the best validation accuracy (ties: fake
    rejection, then mean IoU) to ``out_dir``: ``{"model", "config", "epoch", "metrics", "recipe"}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    model = LandmarkRefiner(rcfg)
    if init is not None:
        model.load_state_dict(init)
    model = model.to(memory_format=torch.channels_last)
    px = rcfg.input_px
    use_bf16, _ = choose_bf16(cfg.bf16, model, (min(cfg.batch_size, 64), 3, px, px), log)
    ema = _Ema(model, cfg.ema_decay)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    n = len(data["crops"])
    steps_per_epoch = max(1, n // cfg.batch_size)
    total = steps_per_epoch * cfg.epochs
    budget_s = cfg.max_minutes * 60 if cfg.max_minutes else float("inf")
    t0, step, best, best_key, progress = time.time(), 0, {}, (-1.0, -1.0, -1.0), 0.0
    for epoch in range(cfg.epochs):
        model.train()
        perm = torch.randperm(n, generator=gen)
        for i in range(steps_per_epoch):
            idx = perm[i * cfg.batch_size:(i + 1) * cfg.batch_size]
            x, b = augment_crops(data["crops"][idx], data["boxes"][idx], cfg, gen)
            progress = max(step / total, (time.time() - t0) / budget_s)
            for g in opt.param_groups:
                g["lr"] = cfg.lr * _lr_factor(progress, step, cfg.warmup_steps)
            parts = _step(model, opt, x, data["classes"][idx], b, use_bf16)
            ema.update(model)
            step += 1
            if step % 100 == 0:
                el = time.time() - t0
                log(f"epoch {epoch} step {step}/{total} loss {parts['loss'].item():.4f} "
                    + " ".join(f"{k} {v.item():.3f}" for k, v in parts.items() if k != "loss")
                    + f" lr {opt.param_groups[0]['lr']:.2e} {step * cfg.batch_size / el:.0f} "
                    f"img/s elapsed {el / 60:.1f} min")
            if progress >= 1.0:
                break
        metrics = evaluate(ema.module, val, n_scenes, cfg.score_threshold) if val else {}
        metrics.update(epoch=epoch, step=step, minutes=(time.time() - t0) / 60,
                       train_loss=float(parts["loss"].detach()))
        log("val " + json.dumps(metrics))
        _save(out / "last.pt", ema.module, rcfg, epoch, metrics, asdict(cfg))
        key = (metrics.get("accuracy", 0.0), metrics.get("fake_rejected", 0.0),
               metrics.get("mean_iou", 0.0))
        if key > best_key:
            best_key, best = key, metrics
            _save(out / "best.pt", ema.module, rcfg, epoch, metrics, asdict(cfg))
        if progress >= 1.0:
            break
    return ema.module, best


def ship_refiner(checkpoint: str | Path, out_path: str | Path, manifest: str | Path | None = None,
                 model_name: str | None = None, score_threshold: float = 0.5,
                 proposal_threshold: float = 0.05, passes: int = 2, recipe: dict | None = None,
                 metrics: dict | None = None, fallback_proposals: int = 1,
                 fallback_score_threshold: float | None = None, tiles: dict | None = None
                 ) -> Path:
    """Write a shipped refiner file (``{"model", "config"}``, float32) and record it as the
    ``"refiner"`` sub-entry of a landmark manifest entry (default: the manifest's default),
    with the thresholds, passes, fallback and ``tiles`` settings (``{"fraction", "candidates",
    "proposals", "score_threshold"}``, the second look) :class:`ledgepose.LandmarkDetector`
    uses (choose them on validation scenes, never on the benchmark's).

    Returns:
        ``out_path``.
    """
    from ledgepose.landmarks import MANIFEST, write_shipped
    from ledgepose.weights import write_manifest

    ck, entry = write_shipped(checkpoint, out_path)
    out = Path(out_path)
    man_path = Path(manifest) if manifest else out.parent / MANIFEST
    data = json.loads(man_path.read_text())
    key = model_name or data["default"]
    data["models"][key]["refiner"] = {
        **entry, "score_threshold": score_threshold,
        "proposal_threshold": proposal_threshold, "passes": int(passes),
        "fallback_proposals": int(fallback_proposals),
        **({} if fallback_score_threshold is None
           else {"fallback_score_threshold": float(fallback_score_threshold)}),
        **({} if not tiles else {"tiles": dict(tiles)}),
        "recipe": recipe if recipe is not None else ck.get("recipe", {}),
        "metrics": metrics if metrics is not None else ck.get("metrics"), "epoch": ck.get("epoch"),
    }
    write_manifest(man_path, data)
    return out


# ----------------------------------------------------------------------------- command line
def _counts(folder: str | Path, limit: int | None) -> dict[str, int]:
    rows = read_truth(folder, limit)
    return {"landmark": sum(r["label"] >= 0 for r in rows),
            "fake": sum(r["kind"] == "fake" for r in rows),
            "none": sum(r["kind"] == "none" for r in rows)}


def _concat(parts: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """:func:`make_crops` outputs of several folders as one (scene indices made distinct)."""
    offset, scenes = 0, []
    for part in parts:
        scenes.append(part["scene"] + offset)
        offset += int(part["scene"].max()) + 1 if len(part["scene"]) else 0
    out = {k: torch.cat([part[k] for part in parts]) for k in parts[0] if k != "scene"}
    out["scene"] = torch.cat(scenes)
    return out


def _mined(folder: str | Path, out: Path, limit: int | None, threads: int, log,
           miss_threshold: float | None = MISS_THRESHOLD, mine_with: str | Path | None = None,
           before: Sequence[str | Path] = (), workers: int = 1,
           network: str | Path | None = None) -> dict[str, list[list[float]]]:
    """:func:`mine_hard_boxes` on ``folder`` (in ``workers`` processes when > 1,
    :func:`mine_parallel`; the same boxes), cached in ``out`` (the cache names the folder,
    the limit, the thresholds and the sha256 of the network and of the refiner that mined,
    and is redone when any differs).

    Args:
        mine_with: a refiner checkpoint (or shipped refiner file) to mine with instead of the
            shipped refiner (the shipped network, or ``network``, proposes;
            :func:`ledgepose.train.landmark_thresholds.candidate_detector`): a fine-tuning
            round mines its own mistakes.
        before: earlier runs' ``--out`` folders; the boxes they cached for this folder
            (``hard_boxes_<folder>.json``, whichever refiner mined them) are added to the ones
            mined now (an exact duplicate once), so hard boxes of earlier rounds stay in the
            training set. Only the boxes mined now are written to ``out``'s cache.
        workers: processes of one thread each that mine (``--mine-workers``); 1: this
            process, with ``threads``.
        network: a network checkpoint that proposes instead of the shipped network
            (``--network``; its sha256 is the cache key's ``network``).
    """
    from ledgepose.landmarks import read_manifest

    manifest = read_manifest()
    entry = manifest["models"][manifest["default"]]
    key = {"folder": str(Path(folder).resolve()), "limit": limit,
           "threshold": MINING_THRESHOLD, "miss_threshold": miss_threshold,
           "network": sha256_file(network) if network else entry["sha256"],
           "refiner": sha256_file(mine_with) if mine_with
           else entry.get("refiner", {}).get("sha256")}
    name = Path(folder).resolve().name
    cache = out / f"hard_boxes_{name}.json"
    boxes = None
    if cache.is_file():
        data = json.loads(cache.read_text())
        if data.get("key") == key:
            log(f"  mined boxes of {folder} from {cache}")
            boxes = data["boxes"]
    from_cache = boxes is not None
    if boxes is None and workers > 1:
        log(f"  mining {folder} in {workers} processes of one thread")
        boxes = mine_parallel(folder, workers, limit, miss_threshold, mine_with, network)
    if boxes is None:
        detector = None
        if mine_with or network:  # else mine_hard_boxes builds the shipped detector
            from ledgepose.train.landmark_thresholds import candidate_detector

            detector = candidate_detector(mine_with, threads, network)
        boxes = mine_hard_boxes(folder, limit=limit, threads=threads, log=log,
                                miss_threshold=miss_threshold, detector=detector)
    if not from_cache:
        out.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps({"key": key, "boxes": boxes}))
        log(f"  {sum(map(len, boxes.values()))} hard boxes on {len(boxes)} scenes of {folder}")
    boxes = {f: list(b) for f, b in boxes.items()}  # the cached lists stay as written
    for run in before:
        path = Path(run) / f"hard_boxes_{name}.json"
        if not path.is_file():
            log(f"  no earlier hard boxes of {folder} in {run}")
            continue
        added = 0
        for file, earlier in json.loads(path.read_text())["boxes"].items():
            kept = boxes.setdefault(file, [])
            new = [b for b in earlier if b not in kept]
            kept += new
            added += len(new)
        log(f"  {added} earlier hard boxes of {folder} from {path}; "
            f"{sum(map(len, boxes.values()))} in all on {len(boxes)} scenes")
    return boxes


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ledgepose train landmark-refiner",
                                description="Train the second-stage landmark refiner.")
    p.add_argument("--data", required=True, nargs="+",
                   help="one or more 'ledgepose synth landmarks' folders")
    p.add_argument("--val", default=None, help="validation folder (detector proposals)")
    p.add_argument("--out", default="runs/landmark_refiner", help="checkpoint folder")
    p.add_argument("--epochs", type=int, default=200)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--jitters", type=int, default=6, help="crops per landmark / fake scene")
    p.add_argument("--distractor-jitters", type=int, default=2,
                   help="crops around each ring / disc distractor the renderer recorded")
    p.add_argument("--init", default=None,
                   help="start from this refiner checkpoint or shipped file (fine-tuning; "
                        "its input size, context and stride are used)")
    p.add_argument("--proposals", action="store_true",
                   help="add a crop around the shipped detector's box on every training scene")
    p.add_argument("--mine", nargs="+", default=(), metavar="DIR",
                   help="mine hard boxes with the shipped detector on these --data folders "
                        "(cached as hard_boxes_<folder>.json in --out)")
    p.add_argument("--mine-with", default=None, metavar="CKPT",
                   help="mine with this refiner checkpoint instead of the shipped refiner "
                        "(a round that mines its own mistakes)")
    p.add_argument("--mined-before", nargs="+", default=(), metavar="RUN",
                   help="earlier runs' --out folders: their cached hard boxes of the --mine "
                        "folders are added to the ones mined now")
    p.add_argument("--network", default=None, metavar="CKPT",
                   help="a network checkpoint (ledgepose train landmarks) that proposes for "
                        "--proposals, --val and --mine instead of the shipped network")
    p.add_argument("--mine-workers", type=int, default=1, metavar="N",
                   help="mine in N processes of one thread each (one per core; the same "
                        "boxes, faster than one process with N threads)")
    p.add_argument("--miss-threshold", type=float, default=MISS_THRESHOLD,
                   help="also mine boards shown well (IoU >= 0.5) whose true class gets less "
                        "than this; 0: false accepts only (how the shipped refiner was mined)")
    p.add_argument("--hard-jitters", type=int, default=8,
                   help="jittered crops around each mined box (besides the box itself)")
    p.add_argument("--max-minutes", type=float, default=None)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--limit", type=int, default=None, help="use the first N scenes of each folder")
    p.add_argument("--input-px", type=int, default=64)
    p.add_argument("--context", type=float, default=1.6)
    p.add_argument("--conv-stride", type=int, default=1, choices=(1, 2),
                   help="2: stride-2 convolutions instead of conv + max-pool (4x cheaper)")
    p.add_argument("--normalize", action="store_true",
                   help="standardise each crop inside the refiner (brightness and contrast "
                        "undone; see ledgepose.models.landmark_refiner.normalize_crops); with "
                        "--init, switches it on in the loaded refiner's config")
    p.add_argument("--bf16", choices=BF16_MODES, default="auto",
                   help="bfloat16 autocast: auto (measured at the start; 2.8x faster with "
                        "AMX, 8x slower on an AVX2-only CPU), on, off")
    p.add_argument("--no-bf16", dest="bf16", action="store_const", const="off",
                   help="the same as --bf16 off")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--weights-out", default=None,
                   help="also write the best checkpoint as shipped weights and a manifest entry")
    return p


def cli(argv: list[str]) -> int:
    """``ledgepose train landmark-refiner --data DIR [--val DIR] [--max-minutes M] ...``."""
    args = _parser().parse_args(argv)
    log = functools.partial(print, flush=True)  # progress reaches a redirected log at once
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    rcfg = RefinerConfig(input_px=args.input_px, context=args.context,
                         conv_stride=args.conv_stride, normalize=args.normalize)
    cfg = RefinerTrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                             jitters=args.jitters, distractor_jitters=args.distractor_jitters,
                             hard_jitters=args.hard_jitters,
                             max_minutes=args.max_minutes, seed=args.seed, bf16=args.bf16)
    try:
        t0 = time.time()
        init = None
        if args.init:
            from ledgepose.landmarks import load_refiner

            start = load_refiner(args.init)
            rcfg, init = start.config, start.state_dict()
        if args.normalize:
            rcfg = replace(rcfg, normalize=True)
        if args.mine_workers < 1:
            raise ValueError(f"--mine-workers must be >= 1, got {args.mine_workers}")
        if not 0 <= args.miss_threshold <= 1:
            raise ValueError(f"--miss-threshold must be in [0, 1], got {args.miss_threshold}")
        unknown = [m for m in args.mine if Path(m).resolve() not in
                   {Path(d).resolve() for d in args.data}]
        if unknown:
            raise ValueError(f"--mine folders must be among --data: {unknown}")
        mined = {Path(m).resolve() for m in args.mine}
        if (args.mine_with or args.mined_before) and not mined:
            raise ValueError("--mine-with and --mined-before need --mine folders")
        if args.mine_with and not Path(args.mine_with).is_file():
            raise ValueError(f"--mine-with: no refiner checkpoint at {args.mine_with}")
        if args.network and not Path(args.network).is_file():
            raise ValueError(f"--network: no network checkpoint at {args.network}")
        missing = [r for r in args.mined_before if not Path(r).is_dir()]
        if missing:
            raise ValueError(f"--mined-before: no such folder {missing[0]}")
        parts = []
        for folder in args.data:
            props = detector_proposals(folder, cfg.proposal_threshold, args.limit,
                                       args.threads, log, args.network) \
                if args.proposals else None
            hard = _mined(folder, Path(args.out), args.limit, args.threads, log,
                          args.miss_threshold or None, args.mine_with, args.mined_before,
                          args.mine_workers, args.network) \
                if Path(folder).resolve() in mined else None
            parts.append(make_crops(folder, rcfg, cfg, props, args.limit, log=log, hard=hard))
        data = _concat(parts)
        val, counts = None, {}
        if args.val:
            vprops = detector_proposals(args.val, cfg.proposal_threshold, args.limit,
                                        args.threads, log, args.network)
            val = make_crops(args.val, rcfg, cfg, vprops, args.limit, jitter=False, log=log)
            counts = _counts(args.val, args.limit)
    except ValueError as exc:
        print(f"ledgepose train landmark-refiner: {exc}")
        return 1
    hist = torch.bincount(data["classes"], minlength=6).tolist()
    log(f"{len(data['crops'])} training crops (per class {hist}), "
          f"{0 if val is None else len(val['crops'])} validation proposals, "
          f"{time.time() - t0:.0f} s")
    _, best = train(data, val, counts, rcfg, cfg, args.out, log=log, init=init)
    print("best " + json.dumps(best))
    if args.weights_out:
        recipe = {**asdict(cfg), "command": "ledgepose train landmark-refiner " + " ".join(argv),
                  "train_crops": len(data["crops"])}
        ship_refiner(Path(args.out) / "best.pt", args.weights_out, score_threshold=
                     cfg.score_threshold, proposal_threshold=cfg.proposal_threshold,
                     recipe=recipe)
        print(f"wrote {args.weights_out}")
    return 0
