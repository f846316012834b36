"""``ledgepose train ledge``: train the YOLOv2 ledge detector on labelled folders or rendered
scenes, on CPU (or under ``torchrun`` with DDP, gloo backend, unchanged).

Recipe: k-means anchors (1 - IoU) from the training boxes, AdamW with linear warm-up then
cosine decay, multi-scale training (a new size from multiples of 32 every 10 batches, the
same on every rank), augmentation from :mod:`ledgepose.augment`, AP50 on the validation split
after every epoch, checkpoints (``last.ckpt`` to resume, ``best.pt`` weights by AP50) and a
loss/AP plot. bf16 autocast is used when ``--bf16 auto`` measures it faster than fp32.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ledgepose.augment import AugmentConfig, Augmenter, resize_batch
from ledgepose.models.anchors import kmeans_anchors, mean_best_iou
from ledgepose.models.yolov2 import (
    STRIDE,
    DecodedYOLOv2,
    LossConfig,
    YOLOv2,
    YOLOv2Config,
    postprocess,
    yolo_loss,
)
from ledgepose.preprocess import PreprocessConfig
from ledgepose.train.autocast import choose_bf16
from ledgepose.train.autocast import measure_autocast as _measure_autocast
from ledgepose.train.det_metrics import detection_metrics
from ledgepose.train.ledge_data import DetectionSet, load_folder, render_set, split_set

__all__ = ["TrainConfig", "train", "evaluate", "cli", "multiscale_sizes", "lr_factor",
           "measure_autocast", "load_init"]


@dataclass(frozen=True)
class TrainConfig:
    """Training settings.

    Args:
        width: DarkNet-19 width multiplier. num_anchors: k-means anchors.
        input_hw: base network input ``(h, w)`` (multiples of 32); validation runs at it.
        scales: multi-scale factors applied to ``input_hw`` (rounded to multiples of 32).
        multiscale_every: batches between size changes.
        epochs, batch_size, lr, weight_decay, warmup_steps: optimisation.
        epoch_size: frames per epoch (a random subset each epoch; None: all).
        max_minutes: stop after this wall time; the cosine schedule then runs on elapsed
            time instead of steps, so it still ends at its floor (None: by steps).
        bf16: ``"auto"`` (measure), ``"on"`` or ``"off"``.
        threads: torch CPU threads per process.
        score_threshold: operating point for recall / false positives in validation.
    """

    width: float = 0.25
    num_anchors: int = 5
    input_hw: tuple[int, int] = (288, 384)
    scales: tuple[float, ...] = (0.78, 0.89, 1.0, 1.11, 1.22)
    multiscale_every: int = 10
    epochs: int = 30
    epoch_size: int | None = None
    batch_size: int = 16
    lr: float = 1e-3
    lr_floor: float = 0.02
    weight_decay: float = 5e-4
    warmup_steps: int = 300
    max_minutes: float | None = None
    bf16: str = "auto"
    threads: int = 2
    seed: int = 0
    score_threshold: float = 0.25
    loss: LossConfig = field(default_factory=LossConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)


def multiscale_sizes(input_hw: tuple[int, int], scales: tuple[float, ...]) -> list[tuple[int, int]]:
    """Distinct ``(h, w)`` sizes, multiples of 32 (at least 64), for the scale factors."""
    out = []
    for s in scales:
        hw = tuple(max(64, int(round(v * s / STRIDE)) * STRIDE) for v in input_hw)
        if hw not in out:
            out.append(hw)
    return out


def lr_factor(progress: float, step: int, warmup_steps: int, floor: float) -> float:
    """Linear warm-up over ``warmup_steps``, then cosine from 1 to ``floor`` over progress."""
    warm = min(1.0, (step + 1) / max(1, warmup_steps))
    cos = floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, max(0.0, progress))))
    return warm * cos


def _dist() -> tuple[int, int]:
    """(rank, world size); initialises the gloo process group under torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not torch.distributed.is_initialized():
        torch.distributed.init_process_group("gloo")
    rank = torch.distributed.get_rank() if world > 1 else 0
    return rank, world


def measure_autocast(model: torch.nn.Module, hw: tuple[int, int], batch: int = 8,
                     steps: int = 3) -> dict[str, float]:
    """:func:`ledgepose.train.autocast.measure_autocast` on one-channel ``batch x hw``
    frames."""
    return _measure_autocast(model, (batch, 1, *hw), steps)


@torch.inference_mode()
def evaluate(model: YOLOv2, ds: DetectionSet, batch_size: int = 32,
             score_threshold: float = 0.25, iou_threshold: float = 0.45) -> dict[str, Any]:
    """Detection metrics of ``model`` on ``ds`` at its stored size (eval mode, fp32)."""
    was = model.training
    model.eval()
    dec = DecodedYOLOv2(model)
    preds, gts, angs = [], [], []
    for i in range(0, len(ds), batch_size):
        x, t = ds.batch(range(i, min(len(ds), i + batch_size)))
        for p in postprocess(*dec(x), score_threshold=0.005, iou_threshold=iou_threshold):
            preds.append({k: v.numpy() for k, v in p.items()})
        for row in t:
            row = row[row[:, 0] >= 0]
            gts.append(row[:, 1:5].numpy())
            angs.append(row[:, 5].numpy())
    model.train(was)
    return detection_metrics(preds, gts, angs, score_threshold=score_threshold)


def fit_anchors(train_set: DetectionSet, k: int, seed: int = 0,
                ) -> tuple[tuple[tuple[float, float], ...], float]:
    """k-means anchors in grid cells (stride 32) and their mean best IoU."""
    wh = train_set.boxes_wh() / STRIDE
    wh = wh[(wh > 0).all(1)]
    if len(wh) < k:
        return YOLOv2Config().anchors[:k], float("nan")
    anchors = kmeans_anchors(wh, k=k, seed=seed)
    return tuple((round(float(a), 4), round(float(b), 4)) for a, b in anchors), mean_best_iou(
        wh, anchors)


def _epoch_batches(n: int, batch: int, seed: int, epoch: int, rank: int, world: int,
                   epoch_size: int | None = None) -> list[np.ndarray]:
    """This rank's index batches for one epoch (same permutation on every rank, sharded);
    ``epoch_size`` frames per epoch when given (a fresh random subset each epoch)."""
    perm = np.random.default_rng(seed * 7919 + epoch).permutation(n)[:epoch_size]
    n = len(perm)
    per_rank = (n // world) - (n // world) % batch or min(batch, n // world)
    mine = perm[rank * per_rank:(rank + 1) * per_rank]
    return [mine[i:i + batch] for i in range(0, len(mine) - batch + 1, batch)] or [mine]


def plot_history(history: list[dict[str, Any]], path: Path) -> None:
    """Loss per epoch and validation AP50 per epoch, one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    ax[0].plot(ep, [h["loss"] for h in history], "o-")
    ax[0].set(xlabel="epoch", ylabel="train loss", yscale="log", title="YOLOv2 loss")
    ax[1].plot(ep, [h.get("ap50", float("nan")) for h in history], "o-", label="AP50")
    ax[1].plot(ep, [h.get("recall", float("nan")) for h in history], "s--", label="recall")
    ax[1].set(xlabel="epoch", ylim=(0, 1.02), title="validation")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def export_weights(model: YOLOv2, path: Path, cfg: TrainConfig, metrics: dict[str, Any]) -> None:
    """fp32 ``state_dict`` plus plain-data config, loadable with ``weights_only=True``."""
    mc = model.config
    payload = {
        "state_dict": {k: v.detach().float().clone() for k, v in model.state_dict().items()},
        "model": {"width": mc.width, "anchors": [list(a) for a in mc.anchors],
                  "classes": list(mc.classes), "angle": mc.angle,
                  "in_channels": mc.in_channels},
        "input_hw": list(cfg.input_hw),
        "metrics": {k: v for k, v in metrics.items() if isinstance(v, (int, float, str))},
    }
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def _save_ckpt(path: Path, model: YOLOv2, opt: torch.optim.Optimizer, state: dict,
               ema: dict[str, torch.Tensor]) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "state": state,
                "ema": ema}, tmp)
    os.replace(tmp, path)


def ema_update(ema: dict[str, torch.Tensor], model: torch.nn.Module, step: int,
               decay: float = 0.998) -> None:
    """Exponential moving average of weights and BN statistics (decay warmed up from 0 so
    early steps are not dominated by the random initialisation)."""
    d = min(decay, (1 + step) / (10 + step))
    with torch.no_grad():
        for k, v in model.state_dict().items():
            if v.dtype.is_floating_point:
                ema[k].mul_(d).add_(v.detach(), alpha=1 - d)
            else:
                ema[k].copy_(v)


def _ema_model(ctx: dict[str, Any]) -> YOLOv2:
    """A copy of the model carrying the EMA weights (for validation and export)."""
    model = YOLOv2(ctx["model"].config)
    model.load_state_dict(ctx["ema"])
    return model


def _choose_bf16(cfg: TrainConfig, model: YOLOv2, log: Callable[[str], None]) -> tuple[bool, dict]:
    return choose_bf16(cfg.bf16, model, (min(8, cfg.batch_size), 1, *cfg.input_hw), log)


def _sync_elapsed(elapsed: float, world: int) -> float:
    """The largest elapsed time over ranks, so every rank sees the same schedule and stop."""
    if world == 1:
        return elapsed
    t = torch.tensor([elapsed], dtype=torch.float64)
    torch.distributed.all_reduce(t, op=torch.distributed.ReduceOp.MAX)
    return float(t.item())


def _train_step(model: YOLOv2, net: torch.nn.Module, opt: torch.optim.Optimizer,
                images: torch.Tensor, targets: torch.Tensor, cfg: TrainConfig, seen: int,
                use_bf16: bool) -> float:
    images = images.contiguous(memory_format=torch.channels_last)
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
        raw = net(images)
    loss, _ = yolo_loss(raw.float(), targets, model.anchors, len(model.config.classes), seen,
                        cfg.loss, angle=model.config.angle)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
    opt.step()
    return float(loss.detach())


def _run_epoch(ctx: dict[str, Any], epoch: int) -> tuple[float, float, bool, int]:
    """One epoch; returns (mean loss, images/s on this rank, stop: time budget reached,
    steps taken). The steps are 0 when the budget ran out before the epoch began (during
    the previous epoch's validation)."""
    cfg, st, ds = ctx["cfg"], ctx["state"], ctx["train_set"]
    batches = _epoch_batches(len(ds), cfg.batch_size, cfg.seed, epoch, ctx["rank"], ctx["world"],
                             cfg.epoch_size)
    bar = None
    if ctx["progress"] and ctx["rank"] == 0:
        from tqdm import tqdm

        bar = tqdm(total=len(batches), desc=f"epoch {epoch + 1}/{cfg.epochs}", leave=False)
    losses, t_ep, n_img, stop = [], time.perf_counter(), 0, False
    for idx in batches:
        elapsed = _sync_elapsed(st["elapsed_s"] + time.perf_counter() - ctx["t0"], ctx["world"])
        budget = cfg.max_minutes * 60 if cfg.max_minutes else None
        progress = elapsed / budget if budget else st["step"] / ctx["total_steps"]
        if budget and elapsed >= budget:
            stop = True
            break
        for g in ctx["opt"].param_groups:
            g["lr"] = cfg.lr * lr_factor(progress, st["step"], cfg.warmup_steps, cfg.lr_floor)
        size = ctx["sizes"][random.Random(cfg.seed * 1000003 + st["step"] // cfg.multiscale_every)
                            .randrange(len(ctx["sizes"]))]
        x, t = ds.batch(idx)
        x, t = ctx["augment"](*resize_batch(x, t, size))
        losses.append(_train_step(ctx["model"], ctx["net"], ctx["opt"], x, t, cfg, st["seen"],
                                  ctx["use_bf16"]))
        ema_update(ctx["ema"], ctx["model"], st["step"])
        st["step"] += 1
        st["seen"] += len(idx) * ctx["world"]
        n_img += len(idx)
        if bar is not None:
            bar.update(1)
            rate = n_img / (time.perf_counter() - t_ep)
            bar.set_postfix(loss=f"{losses[-1]:.3f}", img_s=f"{rate:.1f}",
                            size=f"{size[0]}x{size[1]}")
    if bar is not None:
        bar.close()
    return float(np.mean(losses)) if losses else float("nan"), n_img / max(
        time.perf_counter() - t_ep, 1e-9), stop, len(losses)


def load_init(path: Path, cfg: TrainConfig) -> dict[str, Any]:
    """A weights file written by training (``best.pt`` or a shipped file) to fine-tune from.

    Raises:
        ValueError: when the file is not such a payload or its width differs from ``cfg``.
    """
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as exc:  # truncated, not a torch file, or unsafe pickle content
        raise ValueError(f"--init {path}: cannot be read as weights ({type(exc).__name__})"
                         ) from None
    if not isinstance(payload, dict) or "state_dict" not in payload or "model" not in payload:
        raise ValueError(f"--init {path}: not a ledgepose weights file (best.pt or shipped .pt)")
    if abs(float(payload["model"]["width"]) - cfg.width) > 1e-9:
        raise ValueError(f"--init {path}: weights have width {payload['model']['width']}, "
                         f"training asks for --width {cfg.width}")
    return payload


def _fresh_state(cfg: TrainConfig, train_set: DetectionSet, init: dict[str, Any] | None,
                 log: Callable[[str], None]) -> dict[str, Any]:
    if init is not None:
        anchors, iou = tuple(tuple(a) for a in init["model"]["anchors"]), float("nan")
        log(f"fine-tuning from --init weights; their anchors (grid cells): {anchors}")
    else:
        anchors, iou = fit_anchors(train_set, cfg.num_anchors, cfg.seed)
        log(f"k-means anchors (grid cells): {anchors}  mean best IoU {iou:.3f}")
    return {"epoch": 0, "step": 0, "seen": 0, "history": [], "best_ap": -1.0,
            "elapsed_s": 0.0, "anchors": [list(a) for a in anchors], "anchor_iou": iou}


def _build(cfg: TrainConfig, train_set: DetectionSet, resume: Path | None,
           log: Callable[[str], None], init: dict[str, Any] | None = None,
           ) -> tuple[YOLOv2, torch.optim.Optimizer, dict, dict[str, torch.Tensor]]:
    ck = torch.load(resume, map_location="cpu", weights_only=True) if resume else None
    ema = None
    state = ck["state"] if ck is not None else _fresh_state(cfg, train_set, init, log)
    anchors = tuple(tuple(float(v) for v in a) for a in state["anchors"])
    model = YOLOv2(YOLOv2Config(width=cfg.width, anchors=anchors))
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    if ck is not None:
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        ema = ck.get("ema")
        log(f"resumed from {resume} at epoch {state['epoch']}, step {state['step']}")
    elif init is not None:
        model.load_state_dict(init["state_dict"])
    if ema is None:
        ema = {k: v.detach().clone() for k, v in model.state_dict().items()}
    return model, opt, state, ema


def _end_epoch(ctx: dict[str, Any], epoch: int, loss: float, img_s: float) -> None:
    """Validation, history, checkpoints and plot (rank 0)."""
    cfg, st = ctx["cfg"], ctx["state"]
    st["epoch"] = epoch + 1
    st["elapsed_s"] += time.perf_counter() - ctx["t0"]
    ctx["t0"] = time.perf_counter()
    if ctx["rank"] != 0:
        return
    model = _ema_model(ctx)
    rec: dict[str, Any] = {"epoch": epoch + 1, "loss": loss, "img_s": img_s * ctx["world"],
                           "seen": st["seen"], "elapsed_min": st["elapsed_s"] / 60,
                           "lr": ctx["opt"].param_groups[0]["lr"]}
    if ctx["val_set"] is not None and len(ctx["val_set"]):
        m = evaluate(model, ctx["val_set"], score_threshold=cfg.score_threshold)
        rec.update({k: m[k] for k in ("ap50", "recall", "fp_per_negative",
                                      "angle_err_median_deg")})
        if m["ap50"] > st["best_ap"]:
            st["best_ap"] = m["ap50"]
            export_weights(model, ctx["out"] / "best.pt", cfg, {**m, "epoch": epoch + 1})
    else:
        export_weights(model, ctx["out"] / "best.pt", cfg, {"epoch": epoch + 1})
    st["history"].append(rec)
    _save_ckpt(ctx["out"] / "last.ckpt", ctx["model"], ctx["opt"], st, ctx["ema"])
    plot_history(st["history"], ctx["out"] / "training.png")
    (ctx["out"] / "history.json").write_text(json.dumps(st["history"], indent=1))
    ctx["log"](" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in rec.items()))


def train(train_set: DetectionSet, val_set: DetectionSet | None, cfg: TrainConfig,
          out_dir: str | Path, resume: str | Path | None = None,
          log: Callable[[str], None] = print, progress: bool = True,
          init: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train; returns the final state (history, best AP50, anchors, steps, bf16 choice).

    ``init``: a payload from :func:`load_init` to start from (fine-tuning: its weights and
    anchors, a fresh optimiser and schedule); ignored when resuming a checkpoint.

    Under ``torchrun`` (``WORLD_SIZE > 1``) each rank trains on its shard of every epoch's
    permutation, gradients are averaged by DDP (gloo), and rank 0 validates and writes.
    """
    rank, world = _dist()
    torch.manual_seed(cfg.seed + rank)
    random.seed(cfg.seed + rank)
    torch.set_num_threads(cfg.threads)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log = log if rank == 0 else (lambda s: None)
    model, opt, state, ema = _build(cfg, train_set, Path(resume) if resume else None, log,
                                    init)
    model = model.to(memory_format=torch.channels_last)  # ~30% faster convs on CPU (oneDNN)
    if "bf16" not in state:
        state["bf16"], state["autocast_s_per_step"] = _choose_bf16(cfg, model, log)
    net = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model
    ctx = {"cfg": cfg, "state": state, "train_set": train_set, "val_set": val_set,
           "rank": rank, "world": world, "progress": progress, "model": model, "net": net,
           "opt": opt, "ema": ema, "use_bf16": state["bf16"], "augment": Augmenter(cfg.augment),
           "sizes": multiscale_sizes(cfg.input_hw, cfg.scales), "out": out, "log": log,
           "t0": time.perf_counter()}
    ctx["total_steps"] = cfg.epochs * len(_epoch_batches(len(train_set), cfg.batch_size,
                                                         cfg.seed, 0, rank, world, cfg.epoch_size))
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=1, default=str))
    for epoch in range(state["epoch"], cfg.epochs):
        loss, img_s, stop, steps = _run_epoch(ctx, epoch)
        if stop and not steps:  # nothing trained: no epoch to validate, record or save
            log(f"time budget of {cfg.max_minutes} min reached after epoch {epoch}")
            break
        _end_epoch(ctx, epoch, loss, img_s)
        if world > 1:
            torch.distributed.barrier()
        if stop:
            log(f"time budget of {cfg.max_minutes} min reached after epoch {epoch + 1}")
            break
    return state


def _parse_hw(text: str) -> tuple[int, int]:
    """``"288x384"`` (height x width) -> ``(288, 384)``; both multiples of 32."""
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HxW like 288x384, got {text!r}") from None
    if h % STRIDE or w % STRIDE or h <= 0 or w <= 0:
        raise argparse.ArgumentTypeError(f"input size must be multiples of {STRIDE}, got {text}")
    return h, w


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ledgepose train ledge", description=__doc__.split("\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", type=Path, help="folder of frames with YOLO txt / VOC XML labels")
    src.add_argument("--synth", type=int, metavar="N", help="render N thermal scenes on the fly")
    p.add_argument("--synth-seed", type=int, default=1_000_000, help="first render seed")
    p.add_argument("--val-data", type=Path, help="separate validation folder")
    p.add_argument("--val-frac", type=float, default=0.1)
    p.add_argument("--val-family", action="append", default=[],
                   help="scene family held out for validation (repeatable)")
    p.add_argument("--out", type=Path, default=Path("runs/ledge"))
    p.add_argument("--epochs", type=int, default=TrainConfig.epochs)
    p.add_argument("--epoch-size", type=int, default=None, help="frames per epoch")
    p.add_argument("--batch", type=int, default=TrainConfig.batch_size)
    p.add_argument("--lr", type=float, default=TrainConfig.lr)
    p.add_argument("--warmup", type=int, default=TrainConfig.warmup_steps)
    p.add_argument("--width", type=float, default=TrainConfig.width)
    p.add_argument("--input", type=_parse_hw, default=TrainConfig.input_hw, help="HxW")
    p.add_argument("--max-minutes", type=float, default=None)
    p.add_argument("--bf16", choices=("auto", "on", "off"), default="auto")
    p.add_argument("--threads", type=int, default=None, help="torch threads per process")
    p.add_argument("--workers", type=int, default=1, help="processes for rendering")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", nargs="?", const="auto", default=None,
                   help="checkpoint to resume (default OUT/last.ckpt)")
    p.add_argument("--init", type=Path, default=None,
                   help="weights to fine-tune from (best.pt or models/weights/*.pt)")
    p.add_argument("--cache", type=Path, default=None,
                   help="save the decoded training frames here / load them from here (it "
                        "must have been made from the same --data or --synth and --input)")
    p.add_argument("--giou-scale", type=float, default=LossConfig.giou_scale,
                   help="weight of the 1 - GIoU box term (0: darknet's loss alone)")
    p.add_argument("--no-rescore", action="store_true",
                   help="objectness target 1 for a matched anchor instead of darknet's IoU of "
                        "its predicted box (rescore=1), which trains thin boxes (ledges near "
                        "an image axis) to low scores")
    p.add_argument("--no-progress", action="store_true")
    return p


def _load_sets(a: argparse.Namespace, pre: PreprocessConfig, log: Callable[[str], None],
               ) -> tuple[DetectionSet, DetectionSet | None]:
    t0 = time.perf_counter()
    source = (f"folder {a.data.resolve()}" if a.data is not None
              else f"render seeds {a.synth_seed}..{a.synth_seed + a.synth - 1}")
    source += f" at {pre.input_hw[0]}x{pre.input_hw[1]}"
    if a.cache is not None and a.cache.is_file():
        d = torch.load(a.cache, weights_only=True)
        if d.get("source") != source:  # caches written before the key have none
            held = d.get("source", "frames of unknown origin")
            raise ValueError(f"--cache {a.cache} holds {held}, not {source}: delete it or "
                             "name another file")
        ds = DetectionSet(d["images"], d["targets"], d["families"], d["names"])
    elif a.data is not None:
        ds = load_folder(a.data, pre)
    else:
        ds = render_set(range(a.synth_seed, a.synth_seed + a.synth), pre, workers=a.workers)
    if a.cache is not None and not a.cache.is_file():
        torch.save({"images": ds.images, "targets": ds.targets, "families": ds.families,
                    "names": ds.names, "source": source}, a.cache)
    log(f"loaded {len(ds)} frames in {time.perf_counter() - t0:.1f} s")
    if a.val_data is not None:
        return ds, load_folder(a.val_data, pre)
    if a.val_frac <= 0 and not a.val_family:
        return ds, None
    train_set, val_set = split_set(ds, a.val_frac, a.seed, a.val_family)
    log(f"split: {len(train_set)} train, {len(val_set)} validation "
        f"(held-out families: {a.val_family or 'none'})")
    return train_set, val_set


def cli(argv: list[str]) -> int:
    """``ledgepose train ledge --data DIR | --synth N [options]``; returns the exit code."""
    a = _parser().parse_args(argv)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    threads = a.threads or max(1, 2 // world)
    torch.set_num_threads(threads)
    rank = int(os.environ.get("RANK", "0"))
    log = (lambda s: print(s, flush=True)) if rank == 0 else (lambda s: None)
    cfg = replace(TrainConfig(), width=a.width, input_hw=a.input, epochs=a.epochs,
                  epoch_size=a.epoch_size,
                  batch_size=a.batch, lr=a.lr, warmup_steps=a.warmup, max_minutes=a.max_minutes,
                  bf16=a.bf16, threads=threads, seed=a.seed,
                  loss=replace(LossConfig(), giou_scale=a.giou_scale,
                               rescore=not a.no_rescore))
    try:
        init = load_init(a.init, cfg) if a.init is not None else None
        train_set, val_set = _load_sets(a, PreprocessConfig(input_hw=a.input), log)
    except (ValueError, FileNotFoundError) as exc:
        print(f"ledgepose train ledge: {exc}", flush=True)
        return 2
    resume = a.out / "last.ckpt" if a.resume == "auto" else a.resume
    if resume is not None and not Path(resume).is_file():
        print(f"ledgepose train ledge: no checkpoint to resume at {resume}", flush=True)
        return 2
    state = train(train_set, val_set, cfg, a.out, resume, log, progress=not a.no_progress,
                  init=init)
    log(f"done: best AP50 {state['best_ap']:.4f}; weights {a.out / 'best.pt'}")
    if world > 1:
        torch.distributed.destroy_process_group()
    return 0
