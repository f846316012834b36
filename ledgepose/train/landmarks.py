"""Training of the landmark network (``ledgepose train landmarks``).

Data: a labelImg folder (``images/`` with ``labels/*.txt`` YOLO or ``annotations/*.xml`` VOC
beside it, as ``ledgepose synth landmarks`` writes); an image without a label (or an empty one)
is a negative, e.g. the fake. Images are resized to the network input (the paper: "we first
resize the input image into 224 x 224", aspect not kept) with the detector's own
:func:`ledgepose.landmarks.resize_square`, and held in memory as uint8 (``--data`` takes
several folders, concatenated: 39,802 scenes of 224 x 224 take about 6 GB, twice that while
the folders are joined).

Augmentation (kornia, per batch): the paper's "exposure, saturation and hue" jitter done as
darknet does it (value and saturation scaled by a factor in ``[1/f, f]``, hue shifted; as one
colour matrix per image), plus flips and transposition with their boxes, Gaussian blur
(``kornia.filters``) and sensor noise.

Optimiser: AdamW with a cosine schedule and a linear warm-up, and an exponential moving average
of the weights that is the model validated and saved. The paper uses plain SGD; AdamW converges
in the CPU time available here. The schedule runs on ``max(step / steps, elapsed / budget)`` so
that a time budget (``--max-minutes``) ends the run with a fully decayed learning rate.

Known weakness of this recipe: the scenes already carry the paper's brightness scale, so an
exposure factor of 1.5 on a frame rendered at brightness >= ~85 can clip it to plain white
(about 2 % of the samples carry no information). A smaller factor, or jitter applied before
the brightness scale in the renderer, avoids it.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from ledgepose.landmarks import load_weights, resize_square
from ledgepose.models.landmark_net import (
    DEFAULT_CONFIG,
    PAPER_CONFIG,
    LandmarkNet,
    LandmarkNetConfig,
    box_iou,
    decode_landmarks,
    landmark_loss,
)
from ledgepose.train.autocast import BF16_MODES, choose_bf16
from ledgepose.types import LANDMARK_CLASSES

__all__ = ["TrainConfig", "load_folder", "augment_batch", "evaluate", "train", "train_head",
           "cli"]

_IMAGE_EXT = (".jpg", ".jpeg", ".png", ".bmp")


@dataclass(frozen=True)
class TrainConfig:
    """Training recipe.

    Args:
        epochs: passes over the training set (upper bound when ``max_minutes`` is set).
        batch_size: images per step.
        lr: peak learning rate (AdamW); weight_decay: AdamW decay.
        warmup_steps: linear warm-up length.
        ema_decay: decay of the weight average that is validated and saved.
        max_minutes: wall-clock budget (``None``: none).
        exposure, saturation: HSV jitter factors ``f`` (scale in ``[1/f, f]``), darknet's 1.5.
        hue: hue shift range in turns (darknet: 0.1).
        score_threshold: below it a prediction counts as "no landmark" in validation.
        seed: torch / numpy seed.
        bf16: bfloat16 autocast for the forward pass with channels-last tensors (weights,
            loss and optimiser stay float32): ``"auto"`` (measured on the model at the start,
            :func:`ledgepose.train.autocast.choose_bf16`: 2-3x faster with AMX, many times
            slower without AVX-512 BF16), ``"on"`` or ``"off"``.
    """

    epochs: int = 30
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 5e-4
    warmup_steps: int = 300
    ema_decay: float = 0.998
    max_minutes: float | None = None
    exposure: float = 1.5
    saturation: float = 1.5
    hue: float = 0.1
    score_threshold: float = 0.25
    seed: int = 0
    bf16: str = "auto"


# ----------------------------------------------------------------------------- data
def load_folder(folder: str | Path, size_px: int = 224, limit: int | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Load a labelImg folder into memory.

    Returns:
        ``images (N, 3, S, S)`` uint8 RGB, ``boxes (N, 4)`` float32 xyxy in image units [0, 1]
        (zeros for negatives), ``classes (N,)`` int64 (``-1``: no landmark).

    Raises:
        ValueError: the folder has no images, or a label file is malformed (named).
    """
    from ledgepose.data import read_labels

    root = Path(folder)
    img_dir = root / "images" if (root / "images").is_dir() else root
    paths = sorted(p for p in img_dir.iterdir() if p.suffix.lower() in _IMAGE_EXT)[:limit]
    if not paths:
        raise ValueError(f"no images ({', '.join(_IMAGE_EXT)}) found in {img_dir}")
    images = np.empty((len(paths), size_px, size_px, 3), np.uint8)
    boxes = np.zeros((len(paths), 4), np.float32)
    classes = np.full(len(paths), -1, np.int64)
    for i, path in enumerate(paths):
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"could not read image {path}")
        h, w = bgr.shape[:2]
        images[i] = resize_square(bgr, size_px)[..., ::-1]
        b, c = read_labels(path, w, h, LANDMARK_CLASSES)
        if len(c):
            boxes[i] = np.clip(b[0] / np.array([w, h, w, h], np.float32), 0, 1)
            classes[i] = c[0]
    return (torch.from_numpy(images).permute(0, 3, 1, 2).contiguous(), torch.from_numpy(boxes),
            torch.from_numpy(classes))


# ----------------------------------------------------------------------------- augmentation
_RGB_TO_YIQ = torch.tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322],
                            [0.211, -0.523, 0.312]])


def _colour_jitter(x: torch.Tensor, cfg: TrainConfig, gen: torch.Generator) -> torch.Tensor:
    """darknet's exposure / saturation / hue jitter on ``(B, 3, H, W)`` RGB in [0, 1].

    One 3x3 colour matrix per image: exposure scales all channels (exactly HSV's value scale),
    saturation scales the chroma and hue rotates it in YIQ space (a linear stand-in for the HSV
    scale / shift that is 100x cheaper than kornia's HSV round trip on this CPU).
    """
    b = x.shape[0]

    def factor(f: float) -> torch.Tensor:
        return torch.exp((torch.rand(b, generator=gen) * 2 - 1) * math.log(f))

    theta = (torch.rand(b, generator=gen) * 2 - 1) * cfg.hue * 2 * math.pi
    sat, exp = factor(cfg.saturation), factor(cfg.exposure)
    c, s = torch.cos(theta) * sat, torch.sin(theta) * sat
    mid = torch.zeros(b, 3, 3)
    mid[:, 0, 0] = 1
    mid[:, 1, 1], mid[:, 1, 2], mid[:, 2, 1], mid[:, 2, 2] = c, -s, s, c
    m = torch.linalg.inv(_RGB_TO_YIQ) @ mid @ _RGB_TO_YIQ * exp.view(b, 1, 1)
    return torch.einsum("bij,bjhw->bihw", m, x).clamp(0, 1)


def _flip_turn(x: torch.Tensor, boxes: torch.Tensor, gen: torch.Generator
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """Random horizontal / vertical flips and transposition (square inputs), boxes moved along.

    Every landmark design is mirror-symmetric, so labels are unchanged; the fake stays
    asymmetric under any flip. Returns new tensors.
    """
    x, boxes = x.clone(), boxes.clone()
    draws = torch.rand(x.shape[0], 3, generator=gen) < 0.5
    for i, (hf, vf, tr) in enumerate(draws.tolist()):
        img, (x1, y1, x2, y2) = x[i], boxes[i].tolist()
        if hf:
            img, (x1, x2) = img.flip(-1), (1 - x2, 1 - x1)
        if vf:
            img, (y1, y2) = img.flip(-2), (1 - y2, 1 - y1)
        if tr:
            img, (x1, y1, x2, y2) = img.transpose(-1, -2), (y1, x1, y2, x2)
        if hf or vf or tr:
            x[i] = img.clone()
        boxes[i] = torch.tensor([x1, y1, x2, y2])
    return x, boxes


def _blur_noise(x: torch.Tensor, gen: torch.Generator, p: float = 0.25) -> torch.Tensor:
    """Gaussian blur (one sigma in [0.3, 1.2] px per batch) on a random quarter of the images
    and Gaussian noise (sigma up to 0.03) on another (in place; only the chosen ones cost)."""
    from kornia.filters import gaussian_blur2d

    pick = (torch.rand(x.shape[0], generator=gen) < p).nonzero().flatten()
    if len(pick):
        sigma = 0.3 + 0.9 * float(torch.rand(1, generator=gen))
        x[pick] = gaussian_blur2d(x[pick], (5, 5), (sigma, sigma))
    pick = (torch.rand(x.shape[0], generator=gen) < p).nonzero().flatten()
    if len(pick):
        std = 0.03 * torch.rand(len(pick), 1, 1, 1, generator=gen)
        x[pick] += std * torch.randn(x[pick].shape, generator=gen)
    return x.clamp_(0, 1)


def augment_batch(images_u8: torch.Tensor, boxes: torch.Tensor, cfg: TrainConfig,
                  gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """uint8 ``(B, 3, S, S)`` + boxes ``(B, 4)`` -> augmented float ``(B, 3, S, S)`` in [0, 1]
    and the moved boxes."""
    x, boxes = _flip_turn(images_u8, boxes, gen)
    x = x.float().div_(255)
    x = _colour_jitter(x, cfg, gen)
    x = _blur_noise(x, gen)
    return x.contiguous(), boxes


# ----------------------------------------------------------------------------- evaluation
@torch.inference_mode()
def evaluate(model: torch.nn.Module, images_u8: torch.Tensor, boxes: torch.Tensor,
             classes: torch.Tensor, score_threshold: float = 0.25, batch_size: int = 128
             ) -> dict[str, float]:
    """Accuracy (label right and IoU >= 0.5, score above threshold) on landmark frames, mean
    IoU, and the rejection rate (score below threshold) on frames without a landmark."""
    model.eval()
    raws = []
    for i in range(0, len(images_u8), batch_size):
        x = (images_u8[i:i + batch_size].float() / 255).contiguous(
            memory_format=torch.channels_last)
        raws.append(model(x).float())
    return _metrics(torch.cat(raws), boxes, classes, score_threshold)


def _metrics(raw: torch.Tensor, boxes: torch.Tensor, classes: torch.Tensor,
             score_threshold: float) -> dict[str, float]:
    pb, ps, pcs = decode_landmarks(raw)
    pc = pcs.argmax(-1)
    pos = classes >= 0
    iou = box_iou(pb, boxes)
    ok = pos & (pc == classes) & (iou >= 0.5) & (ps >= score_threshold)
    res = {"accuracy": float(ok[pos].float().mean()) if pos.any() else float("nan"),
           "mean_iou": float(iou[pos].mean()) if pos.any() else float("nan")}
    res["rejection"] = float((ps[~pos] < score_threshold).float().mean()) if (~pos).any() else 1.0
    return res


class _Ema:
    """Exponential moving average of weights and buffers, with the usual warm-up of the decay
    (``min(decay, (1 + n) / (10 + n))``) so that early, far-off weights fade out quickly."""

    def __init__(self, model: torch.nn.Module, decay: float) -> None:
        self.module = copy.deepcopy(model).eval()
        self.decay, self.n = decay, 0

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        d = min(self.decay, (1 + self.n) / (10 + self.n))
        self.n += 1
        ours = list(self.module.parameters()) + list(self.module.buffers())
        theirs = list(model.parameters()) + list(model.buffers())
        for e, p in zip(ours, theirs, strict=True):
            if e.is_floating_point():
                e.mul_(d).add_(p.detach(), alpha=1 - d)
            else:
                e.copy_(p)


def _lr_factor(progress: float, step: int, warmup: int) -> float:
    warm = min(1.0, (step + 1) / max(1, warmup))
    return warm * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))


def _save(path: Path, ema: torch.nn.Module, net_cfg: LandmarkNetConfig, epoch: int,
          metrics: dict) -> None:
    weights = {k: v.contiguous() for k, v in ema.state_dict().items()}
    state = {"model": weights, "config": asdict(net_cfg), "epoch": epoch, "metrics": metrics}
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def train(train_data: tuple, val_data: tuple, net_cfg: LandmarkNetConfig, cfg: TrainConfig,
          out_dir: str | Path, log=print, init: str | Path | None = None
          ) -> tuple[LandmarkNet, dict]:
    """Train; returns the EMA model and its best validation metrics.

    Writes ``last.pt`` each epoch and ``best.pt`` on the best validation accuracy (ties: IoU)
    to ``out_dir``; each holds ``{"model", "config", "epoch", "metrics"}``. ``init``: start
    from these weights (a ``best.pt`` / ``last.pt`` or a shipped ``.pt``; its network
    config must equal ``net_cfg``), e.g. to fine-tune.

    Raises:
        ValueError: ``init`` is missing, unreadable, or of another network configuration.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    images, boxes, classes = train_data
    model = LandmarkNet(net_cfg)
    if init is not None:
        state, init_cfg = load_weights(init)
        if init_cfg != net_cfg:
            raise ValueError(f"init weights {init} are a {init_cfg}, not the {net_cfg} "
                             "being trained")
        model.load_state_dict({k: v for k, v in state.items() if k != "n_averaged"})
        log(f"initialised from {init}")
    model = model.to(memory_format=torch.channels_last)
    px = net_cfg.input_px
    use_bf16, _ = choose_bf16(cfg.bf16, model, (min(cfg.batch_size, 16), 3, px, px), log)
    ema = _Ema(model, cfg.ema_decay)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = len(images) // cfg.batch_size
    total = steps_per_epoch * cfg.epochs
    budget_s = cfg.max_minutes * 60 if cfg.max_minutes else float("inf")
    t0, step, best, best_key = time.time(), 0, {}, (-1.0, -1.0)
    for epoch in range(cfg.epochs):
        model.train()
        perm = torch.randperm(len(images), generator=gen)
        for i in range(steps_per_epoch):
            idx = perm[i * cfg.batch_size:(i + 1) * cfg.batch_size]
            x, b = augment_batch(images[idx], boxes[idx], cfg, gen)
            progress = max(step / total, (time.time() - t0) / budget_s)
            for g in opt.param_groups:
                g["lr"] = cfg.lr * _lr_factor(progress, step, cfg.warmup_steps)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
                raw = model(x.contiguous(memory_format=torch.channels_last))
            parts = landmark_loss(raw.float(), b, classes[idx])
            opt.zero_grad(set_to_none=True)
            parts["loss"].backward()
            opt.step()
            ema.update(model)
            step += 1
            if step % 50 == 0:
                el = time.time() - t0
                log(f"epoch {epoch} step {step}/{total} loss {parts['loss'].item():.4f} "
                    + " ".join(f"{k} {v.item():.3f}" for k, v in parts.items() if k != "loss")
                    + f" lr {opt.param_groups[0]['lr']:.2e} {step * cfg.batch_size / el:.1f} img/s"
                    f" elapsed {el / 60:.1f} min")
            if progress >= 1.0:
                break
        metrics = evaluate(ema.module, *val_data, score_threshold=cfg.score_threshold)
        metrics["train_loss"] = float(parts["loss"].detach())
        metrics.update(epoch=epoch, step=step, minutes=(time.time() - t0) / 60)
        log("val " + json.dumps(metrics))
        _save(out / "last.pt", ema.module, net_cfg, epoch, metrics)
        key = (metrics["accuracy"], metrics["mean_iou"])
        if key > best_key:
            best_key, best = key, metrics
            _save(out / "best.pt", ema.module, net_cfg, epoch, metrics)
        if progress >= 1.0:
            break
    return ema.module, best


@torch.inference_mode()
def _features(model: LandmarkNet, images_u8: torch.Tensor, flip: bool = False,
              batch_size: int = 64, use_bf16: bool = True) -> torch.Tensor:
    """C4 features ``(N, 6272)`` of uint8 images, optionally mirrored, stored as bfloat16
    (half the memory) whether or not they are computed under bf16 autocast."""
    model.eval()
    out = []
    for i in range(0, len(images_u8), batch_size):
        x = images_u8[i:i + batch_size].float() / 255
        x = (x.flip(-1) if flip else x).contiguous(memory_format=torch.channels_last)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
            f = model.c4(model.c3(model.c2(model.c1(x))))
        out.append(f.flatten(1).to(torch.bfloat16))
    return torch.cat(out)


def _head(model: LandmarkNet, f: torch.Tensor) -> torch.Tensor:
    h = torch.nn.functional.leaky_relu(model.fc1(f), 0.1)
    return model.d1(model.drop(h)).view(f.shape[0], 7, 7, -1)


def train_head(backbone: str | Path, train_data: tuple, val_data: tuple,
               net_cfg: LandmarkNetConfig, cfg: TrainConfig, out_dir: str | Path,
               log=print) -> tuple[LandmarkNet, dict]:
    """Train only FC1 + D1 of a ``net_cfg`` network on the frozen C1-C4 of a trained checkpoint.

    The cheap way to give the paper's FC-4096 size a fair-ish row in the benchmark when there
    is no CPU time to train it end to end: C4 features of the training images and their
    mirror images are computed once, then the head is trained on them (no other
    augmentation). Writes ``best.pt`` / ``last.pt`` like :func:`train`.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    if not Path(backbone).is_file():
        raise ValueError(f"--head-only-from: no such checkpoint {backbone}")
    ck = torch.load(backbone, map_location="cpu", weights_only=True)
    model = LandmarkNet(net_cfg).to(memory_format=torch.channels_last)
    state = ck.get("model", {}) if isinstance(ck, dict) else {}
    convs = {k: v for k, v in state.items() if k.split(".")[0] in ("c1", "c2", "c3", "c4")}
    missing = model.load_state_dict(convs, strict=False).missing_keys
    if not convs or any(not k.startswith(("fc1", "d1")) for k in missing):
        raise ValueError(f"{backbone} does not hold the conv layers C1-C4 of a LandmarkNet")
    images, boxes, classes = train_data
    px = net_cfg.input_px
    use_bf16, _ = choose_bf16(cfg.bf16, model, (min(cfg.batch_size, 16), 3, px, px), log)
    t0 = time.time()
    feats = torch.cat([_features(model, images, use_bf16=use_bf16),
                       _features(model, images, flip=True, use_bf16=use_bf16)])
    fboxes = torch.cat([boxes, torch.stack([1 - boxes[:, 2], boxes[:, 1], 1 - boxes[:, 0],
                                            boxes[:, 3]], -1)])
    fclasses = torch.cat([classes, classes])
    vfeats = _features(model, val_data[0], use_bf16=use_bf16)
    log(f"features of {len(feats)} training and {len(vfeats)} validation images in "
        f"{time.time() - t0:.0f} s")
    params = list(model.fc1.parameters()) + list(model.d1.parameters())
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps = len(feats) // cfg.batch_size
    total, budget_s = steps * cfg.epochs, (cfg.max_minutes or 1e9) * 60
    t0, step, best, best_key = time.time(), 0, {}, (-1.0, -1.0)
    for epoch in range(cfg.epochs):
        model.train()
        perm = torch.randperm(len(feats), generator=gen)
        for i in range(steps):
            idx = perm[i * cfg.batch_size:(i + 1) * cfg.batch_size]
            progress = max(step / total, (time.time() - t0) / budget_s)
            for g in opt.param_groups:
                g["lr"] = cfg.lr * _lr_factor(progress, step, cfg.warmup_steps)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
                raw = _head(model, feats[idx].float())
            loss = landmark_loss(raw.float(), fboxes[idx], fclasses[idx])["loss"]
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
        model.eval()
        with torch.inference_mode():
            raw = torch.cat([_head(model, vfeats[i:i + 256].float())
                             for i in range(0, len(vfeats), 256)])
        metrics = _metrics(raw, val_data[1], val_data[2], cfg.score_threshold)
        metrics.update(epoch=epoch, step=step, minutes=(time.time() - t0) / 60,
                       train_loss=float(loss.detach()), head_only_from=str(backbone))
        log("val " + json.dumps(metrics))
        _save(out / "last.pt", model, net_cfg, epoch, metrics)
        if (metrics["accuracy"], metrics["mean_iou"]) > best_key:
            best_key, best = (metrics["accuracy"], metrics["mean_iou"]), metrics
            _save(out / "best.pt", model, net_cfg, epoch, metrics)
        if progress >= 1.0:
            break
    return model, best


def cli(argv: list[str]) -> int:
    """``ledgepose train landmarks --data DIR --val DIR --out RUN [--fc N | --paper] ...``."""
    p = argparse.ArgumentParser(prog="ledgepose train landmarks",
                                description="Train the RGB landing-landmark network.")
    p.add_argument("--data", required=True, nargs="+",
                   help="training folders (labelImg layout), concatenated")
    p.add_argument("--val", required=True, help="validation folder (labelImg layout)")
    p.add_argument("--out", required=True, help="run folder for checkpoints")
    p.add_argument("--fc", type=int, default=DEFAULT_CONFIG.fc_features, help="FC1 width")
    p.add_argument("--paper", action="store_true", help="the paper's FC-4096 configuration")
    p.add_argument("--epochs", type=int, default=TrainConfig.epochs)
    p.add_argument("--batch-size", type=int, default=TrainConfig.batch_size)
    p.add_argument("--lr", type=float, default=TrainConfig.lr)
    p.add_argument("--max-minutes", type=float, default=None)
    p.add_argument("--limit", type=int, default=None,
                   help="use only the first N images of each training folder")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--bf16", choices=BF16_MODES, default="auto",
                   help="bfloat16 autocast: auto (measured at the start), on, off")
    p.add_argument("--fp32", dest="bf16", action="store_const", const="off",
                   help="the same as --bf16 off")
    p.add_argument("--head-only-from", default=None,
                   help="train only FC1 + D1 on the frozen conv layers of this checkpoint")
    p.add_argument("--weights-out", default=None,
                   help="also write the best model as shipped weights (.pt) + manifest entry")
    p.add_argument("--init", default=None,
                   help="start from these weights (best.pt / last.pt / models/weights/*.pt)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    net_cfg = PAPER_CONFIG if args.paper else LandmarkNetConfig(fc_features=args.fc)
    cfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                      max_minutes=args.max_minutes, seed=args.seed, bf16=args.bf16)
    t0 = time.time()
    try:
        parts = [load_folder(d, net_cfg.input_px, args.limit) for d in args.data]
        val_data = load_folder(args.val, net_cfg.input_px)
    except (ValueError, FileNotFoundError) as exc:
        print(f"ledgepose train landmarks: {exc}", flush=True)
        return 2
    train_data = tuple(torch.cat(t) for t in zip(*parts, strict=True))
    del parts
    print(f"loaded {len(train_data[0])} training images from {len(args.data)} folders and "
          f"{len(val_data[0])} validation images in {time.time() - t0:.0f} s; "
          f"config {asdict(net_cfg)}; recipe {asdict(cfg)}",
          flush=True)
    log = lambda s: print(s, flush=True)  # noqa: E731
    try:
        if args.head_only_from:
            _, best = train_head(args.head_only_from, train_data, val_data, net_cfg, cfg,
                                 args.out, log=log)
        else:
            _, best = train(train_data, val_data, net_cfg, cfg, args.out, log=log,
                            init=args.init)
    except ValueError as exc:
        print(f"ledgepose train landmarks: {exc}", flush=True)
        return 2
    print("best " + json.dumps(best), flush=True)
    if args.weights_out:
        from ledgepose.landmarks import export_weights

        recipe = {**asdict(cfg), "train_images": len(train_data[0]),
                  "data": [str(d) for d in args.data]}
        path = export_weights(Path(args.out) / "best.pt", args.weights_out, recipe=recipe)
        print(f"wrote {path}", flush=True)
    return 0
