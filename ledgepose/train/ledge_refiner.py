"""Training of the ledge box refiner (:mod:`ledgepose.models.ledge_refiner`).

``ledgepose train ledge-refiner --data DIR --val-data DIR --out RUN``. Samples are cut from
labelled frames (YOLO txt or VOC XML beside the images, as for ``train ledge``): around each
labelled ledge, boxes jittered the way a detector errs (every side moved by a Gaussian of
15 % of the box size, or 35 % for a third of them, plus 4 px), labelled with the true box;
and boxes of random size and place that miss every ledge (IoU < 0.2), labelled "no ledge".
The crops are cut once (uint8) and augmented per batch (flips, transposition, inversion).
Validation: the same kind of samples from ``--val-data`` with a fixed seed; the checkpoint
with the best mean IoU of the refined boxes is ``best.pt``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ledgepose.data import read_labels
from ledgepose.io import read_frame, to_scalar
from ledgepose.models.ledge_refiner import (
    LedgeRefiner,
    LedgeRefinerConfig,
    crop_box,
    crop_region,
    ledge_refiner_loss,
    to_crop,
)
from ledgepose.train.autocast import BF16_MODES, choose_bf16
from ledgepose.train.ledge_data import list_images

__all__ = ["jitter_boxes", "random_boxes", "build_samples", "train_ledge_refiner", "box_iou"]


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of xyxy boxes, element-wise ``(N, 4), (N, 4) -> (N,)``, or ``(N, 4), (M, 4) ->
    (N, M)`` when ``b`` has another length."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    pair = len(a) != len(b)
    if pair:
        a, b = a[:, None], b[None]
    iw = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    ih = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = iw * ih
    area = lambda x: (x[..., 2] - x[..., 0]) * (x[..., 3] - x[..., 1])  # noqa: E731
    return inter / np.maximum(area(a) + area(b) - inter, 1e-9)


def _clip(b: np.ndarray, w: int, h: int) -> np.ndarray:
    b = b.copy()
    b[..., [0, 2]] = np.clip(b[..., [0, 2]], -0.5, w - 0.5)
    b[..., [1, 3]] = np.clip(b[..., [1, 3]], -0.5, h - 0.5)
    return b


def jitter_boxes(box: np.ndarray, n: int, rng: np.random.Generator, w: int, h: int
                 ) -> np.ndarray:
    """``n`` boxes around ``box`` as a detector misses it (clipped to the frame, >= 4 px)."""
    bw, bh = box[2] - box[0], box[3] - box[1]
    scale = np.where(rng.random((n, 1)) < 1 / 3, 0.35, 0.15)
    size = np.array([bw, bh, bw, bh])
    out = box[None] + rng.normal(0, 1, (n, 4)) * scale * size + rng.normal(0, 4.0, (n, 4))
    out = _clip(out, w, h)
    out[:, 2] = np.maximum(out[:, 2], out[:, 0] + 4)
    out[:, 3] = np.maximum(out[:, 3], out[:, 1] + 4)
    return out


def random_boxes(n: int, rng: np.random.Generator, w: int, h: int, avoid: np.ndarray,
                 max_iou: float = 0.2) -> np.ndarray:
    """Up to ``n`` boxes of random size and place with IoU < ``max_iou`` to every ``avoid``."""
    out = []
    for _ in range(20 * n):
        if len(out) == n:
            break
        bw = math.exp(rng.uniform(math.log(12), math.log(w)))
        bh = math.exp(rng.uniform(math.log(12), math.log(h)))
        x0, y0 = rng.uniform(-0.5, w - 0.5 - bw * 0.5), rng.uniform(-0.5, h - 0.5 - bh * 0.5)
        b = _clip(np.array([x0, y0, x0 + bw, y0 + bh]), w, h)
        if b[2] - b[0] < 6 or b[3] - b[1] < 6:
            continue
        if len(avoid) and box_iou(b[None], avoid).max() >= max_iou:
            continue
        out.append(b)
    return np.array(out, np.float64).reshape(-1, 4)


def build_samples(root: str | Path, cfg: LedgeRefinerConfig, per_ledge: int = 6,
                  negatives: int = 2, seed: int = 0, limit: int | None = None,
                  progress: bool = True, detector: Any = None,
                  match_iou: float = 0.1) -> dict[str, np.ndarray]:
    """Cut refiner samples from a labelled folder.

    With a ``detector`` (``frame -> list[Detection]``, e.g. the shipped
    :class:`ledgepose.LedgeDetector`), its boxes on every frame are samples too: a box with
    IoU >= ``match_iou`` to a labelled ledge learns that ledge's box, any other box is "no
    ledge" (the detector's own false positives, the ones the pipeline must drop). Use frames
    the detector was not trained on, or its boxes are better than they will be in use.

    Returns:
        dict of ``x (N, 2, h, w) uint8``, ``in_frac (N, 4)``, ``true_frac (N, 4)`` (zeros for
        "no ledge"), ``is_ledge (N,)``, ``in_box``/``true_box`` (frame px, for IoU) and
        ``frame (N,)`` indices, ``source (N,)`` (0 jittered, 1 random, 2 detector box).
    """
    rng = np.random.default_rng(seed)
    paths = list_images(root)[:limit]
    xs, fin, ftrue, lab, bin_, btrue, fidx, source = [], [], [], [], [], [], [], []
    t0 = time.time()
    for k, path in enumerate(paths):
        frame = to_scalar(read_frame(path), str(path)).astype(np.float32)
        frame = np.nan_to_num(frame, nan=float(np.nanmedian(frame)))
        h, w = frame.shape
        boxes, _ = read_labels(path, w, h, ("ledge",))
        boxes = _clip(np.asarray(boxes, np.float64).reshape(-1, 4), w, h)
        items = []
        for tb in boxes:
            for jb in jitter_boxes(tb, per_ledge, rng, w, h):
                items.append((jb, tb, 1.0, 0))
        for rb in random_boxes(negatives, rng, w, h, boxes):
            items.append((rb, np.zeros(4), 0.0, 1))
        if detector is not None:
            for d in detector(frame):
                db = _clip(np.asarray(d.box, np.float64), w, h)
                # against every labelled box (box_iou pairs element-wise when the counts match)
                iou = box_iou(np.repeat(db[None], len(boxes), 0), boxes) if len(boxes) \
                    else np.zeros(1)
                m = int(np.argmax(iou))
                if len(boxes) and iou[m] >= match_iou:
                    items.append((db, boxes[m], 1.0, 2))
                else:
                    items.append((db, np.zeros(4), 0.0, 2))
        for jb, tb, y, src in items:
            reg = crop_region(jb, cfg)[0]
            xs.append(np.rint(crop_box(frame, reg, cfg) * 255).astype(np.uint8))
            fin.append(to_crop(jb, reg)[0])
            # a box far too small cannot show where the ledge ends: the target stops a
            # quarter crop beyond the crop's edge (the refiner then moves that way)
            ftrue.append(np.clip(to_crop(tb, reg)[0], -0.25, 1.25) if y else np.zeros(4))
            lab.append(y)
            bin_.append(jb)
            btrue.append(tb)
            fidx.append(k)
            source.append(src)
        if progress and (k + 1) % 2000 == 0:
            print(f"  cut {k + 1}/{len(paths)} frames, {len(xs)} samples, "
                  f"{time.time() - t0:.0f} s", flush=True)
    if not xs:
        raise ValueError(f"no samples could be cut from {root}")
    return {"x": np.stack(xs), "in_frac": np.array(fin, np.float32),
            "true_frac": np.array(ftrue, np.float32), "is_ledge": np.array(lab, np.float32),
            "in_box": np.array(bin_), "true_box": np.array(btrue), "frame": np.array(fidx),
            "source": np.array(source, np.int8)}


def _augment(x: torch.Tensor, fin: torch.Tensor, ftrue: torch.Tensor, g: torch.Generator
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Random horizontal / vertical flips and transposition (per batch), intensity inversion
    (per sample): the box fractions follow the image."""
    def flip_x(f: torch.Tensor) -> torch.Tensor:
        return torch.stack([1 - f[:, 2], f[:, 1], 1 - f[:, 0], f[:, 3]], 1)

    def flip_y(f: torch.Tensor) -> torch.Tensor:
        return torch.stack([f[:, 0], 1 - f[:, 3], f[:, 2], 1 - f[:, 1]], 1)

    r = torch.rand(4, generator=g)
    if r[0] < 0.5:
        x, fin, ftrue = x.flip(-1), flip_x(fin), flip_x(ftrue)
    if r[1] < 0.5:
        x, fin, ftrue = x.flip(-2), flip_y(fin), flip_y(ftrue)
    if r[2] < 0.5 and x.shape[-1] == x.shape[-2]:
        x = x.transpose(-1, -2)
        fin, ftrue = fin[:, [1, 0, 3, 2]], ftrue[:, [1, 0, 3, 2]]
    inv = torch.rand(x.shape[0], generator=g) < 0.2
    if inv.any():
        x = x.clone()
        x[inv, 0] = (1 - x[inv, 0]) * x[inv, 1]
    return x, fin, ftrue


def _predict(model: LedgeRefiner, x: np.ndarray, fin: np.ndarray, batch: int = 512
             ) -> tuple[np.ndarray, np.ndarray]:
    """Refined crop fractions and ledge probabilities of uint8 samples."""
    model.eval()
    frac, prob = [], []
    with torch.inference_mode():
        for i in range(0, len(x), batch):
            out = model(torch.from_numpy(x[i:i + batch]).float() / 255)
            frac.append(fin[i:i + batch] + out[:, :4].numpy())
            prob.append(torch.sigmoid(out[:, 4]).numpy())
    return np.concatenate(frac), np.concatenate(prob)


def evaluate(model: LedgeRefiner, val: dict[str, np.ndarray]) -> dict[str, float]:
    """Mean IoU with the truth of the input and the refined boxes (ledge samples), and the
    ledge/no-ledge accuracy at probability 0.5; the same for the detector-box samples alone
    (``det_*``) when there are any. ``score`` (what picks ``best.pt``) is the detector-box
    refined IoU when there are detector boxes, else the overall one."""
    from ledgepose.models.ledge_refiner import from_crop

    frac, prob = _predict(model, val["x"], val["in_frac"])
    pos = val["is_ledge"] > 0.5
    reg = crop_region(val["in_box"], model.config)
    refined = from_crop(frac, reg)
    out: dict[str, float] = {}
    src = val.get("source", np.zeros(len(pos), np.int8))
    for tag, sel in (("", np.ones(len(pos), bool)), ("det_", src == 2)):
        p = pos & sel
        if not p.any():
            continue
        iou_in = box_iou(val["in_box"][p], val["true_box"][p])
        iou_out = box_iou(refined[p], val["true_box"][p])
        out.update({f"{tag}iou_in": float(iou_in.mean()), f"{tag}iou_refined":
                    float(iou_out.mean()), f"{tag}iou_refined_median": float(np.median(iou_out)),
                    f"{tag}frac_iou_gt_0.85_in": float((iou_in > 0.85).mean()),
                    f"{tag}frac_iou_gt_0.85_refined": float((iou_out > 0.85).mean()),
                    f"{tag}ledge_accuracy": float(((prob[sel] > 0.5) == pos[sel]).mean())})
    out["score"] = out.get("det_iou_refined", out["iou_refined"])
    return out


def train_ledge_refiner(train: dict[str, np.ndarray], val: dict[str, np.ndarray], out: str | Path,
                        cfg: LedgeRefinerConfig | None = None, epochs: int = 30,
                        batch: int = 256, lr: float = 2e-3, max_minutes: float = 30.0,
                        threads: int = 1, seed: int = 0, recipe: dict[str, Any] | None = None,
                        progress: bool = True, bf16: str = "auto") -> dict[str, Any]:
    """Train on cut samples; writes ``best.pt`` / ``last.pt`` and ``history.json`` to ``out``.

    The schedule is a cosine over ``epochs`` or ``max_minutes``, whichever ends first (the
    time budget is projected from the first epoch). ``bf16``: bfloat16 autocast of the forward
    pass, ``"auto"`` (measured, :func:`ledgepose.train.autocast.choose_bf16`), ``"on"``,
    ``"off"``."""
    cfg = cfg or LedgeRefinerConfig()
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model = LedgeRefiner(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    x = torch.from_numpy(train["x"])
    use_bf16, _ = choose_bf16(bf16, model, (min(batch, 64), *x.shape[1:]),
                              print if progress else (lambda *a: None))
    fin, ftrue = torch.from_numpy(train["in_frac"]), torch.from_numpy(train["true_frac"])
    lab = torch.from_numpy(train["is_ledge"])
    n = len(x)
    steps_per_epoch = max(n // batch, 1)
    total = epochs * steps_per_epoch
    history, best, step, t0 = [], -1.0, 0, time.time()
    for epoch in range(epochs):
        model.train()
        perm = torch.randperm(n, generator=g)
        sums: dict[str, float] = {}
        for b in range(steps_per_epoch):
            idx = perm[b * batch:(b + 1) * batch]
            xb, fi, ft = _augment(x[idx].float() / 255, fin[idx], ftrue[idx], g)
            frac_done = max(step / total, (time.time() - t0) / (60 * max_minutes))
            for grp in opt.param_groups:
                grp["lr"] = lr * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(frac_done, 1))))
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
                pred = model(xb)
            parts = ledge_refiner_loss(pred.float(), fi, ft, lab[idx])
            opt.zero_grad(set_to_none=True)
            parts["loss"].backward()
            opt.step()
            step += 1
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
        metrics = evaluate(model, val)
        rec = {"epoch": epoch + 1, "step": step, "minutes": (time.time() - t0) / 60,
               **{k: v / steps_per_epoch for k, v in sums.items()}, **metrics}
        history.append(rec)
        payload = {"model": asdict(cfg), "state_dict": model.state_dict(), "metrics": metrics,
                   "recipe": recipe or {}, "epoch": epoch + 1}
        torch.save(payload, out / "last.pt")
        if metrics["score"] > best:
            best = metrics["score"]
            torch.save(payload, out / "best.pt")
        (out / "history.json").write_text(json.dumps(history, indent=1))
        if progress:
            print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                           for k, v in rec.items()), flush=True)
        if (time.time() - t0) / 60 >= max_minutes:
            break
    return {"best_score": best, "history": history}


def load_refiner(path: str | Path) -> LedgeRefiner:
    """A refiner from a ``best.pt`` / ``last.pt`` / shipped file (eval mode)."""
    return LedgeRefiner.from_payload(torch.load(path, map_location="cpu", weights_only=True))


def ship_ledge_refiner(checkpoint: str | Path, metrics: dict[str, Any],
                       recipe: dict[str, Any], out_dir: str | Path | None = None,
                       name: str | None = None) -> Path:
    """Copy a refiner checkpoint to the weights folder as ``ledge_refiner.pt`` and record it
    as the ``box_refiner`` sub-entry of the ledge detector's manifest entry (default entry
    unless ``name``)."""

    from ledgepose.detector import MANIFEST
    from ledgepose.weights import read_manifest, sha256_file, weights_dir, write_manifest

    out_dir = Path(out_dir) if out_dir else weights_dir()
    man_path = out_dir / MANIFEST
    man = read_manifest(man_path, "ledge detector")
    name = name or man["default"]
    if name not in man["models"]:
        raise ValueError(f"unknown ledge detector {name!r}; the manifest has "
                         f"{sorted(man['models'])}")
    payload = torch.load(checkpoint, map_location="cpu", weights_only=True)
    dst = out_dir / "ledge_refiner.pt"
    torch.save({"model": payload["model"], "state_dict": payload["state_dict"]}, dst)
    man["models"][name]["box_refiner"] = {
        "file": dst.name, "sha256": sha256_file(dst), "bytes": dst.stat().st_size,
        "architecture": "LedgeRefiner: 4 stride-2 conv stages + FC (ledgepose.models."
                        "ledge_refiner)", "config": payload["model"], "metrics": metrics,
        "training": recipe}
    write_manifest(man_path, man)
    return dst


def _parser() -> Any:
    import argparse

    p = argparse.ArgumentParser(
        prog="ledgepose train ledge-refiner",
        description="Train the second-stage ledge box refiner on labelled thermal frames "
                    "(YOLO txt / VOC XML labels beside the images).")
    p.add_argument("--data", required=True, help="labelled training folder")
    p.add_argument("--val-data", required=True, help="labelled validation folder")
    p.add_argument("--out", default="runs/ledge_refiner", help="run folder")
    p.add_argument("--limit", type=int, default=None, help="use the first N training frames")
    p.add_argument("--per-ledge", type=int, default=8, help="jittered boxes per ledge")
    p.add_argument("--negatives", type=int, default=2, help="no-ledge boxes per frame")
    p.add_argument("--epochs", type=int, default=40)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--max-minutes", type=float, default=30.0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--bf16", choices=BF16_MODES, default="auto",
                   help="bfloat16 autocast: auto (measured at the start), on, off")
    p.add_argument("--extra-data", action="append", default=[],
                   help="more labelled folders (repeatable): jittered samples, and the shipped "
                        "detector's boxes with --detector-boxes")
    p.add_argument("--detector-boxes", action="store_true",
                   help="also learn from the shipped detector's boxes on --extra-data and "
                        "--val-data (frames it was not trained on): matched boxes learn the "
                        "true box, the others 'no ledge'")
    p.add_argument("--ship", action="store_true",
                   help="copy best.pt into models/weights and record it in the manifest")
    return p


def cli(argv: list[str]) -> int:
    """``ledgepose train ledge-refiner --data DIR --val-data DIR [--out RUN] [--ship]``."""
    args = _parser().parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = LedgeRefinerConfig()
    t0 = time.time()
    det = None
    if args.detector_boxes:
        from ledgepose.detector import LedgeDetector

        det = LedgeDetector.from_pretrained(runtime="onnx", threads=args.threads)
    try:
        val = build_samples(args.val_data, cfg, per_ledge=4, negatives=args.negatives,
                            seed=args.seed + 1, detector=det)
        parts = [build_samples(args.data, cfg, per_ledge=args.per_ledge,
                               negatives=args.negatives, seed=args.seed, limit=args.limit)]
        for k, extra in enumerate(args.extra_data):
            parts.append(build_samples(extra, cfg, per_ledge=args.per_ledge,
                                       negatives=args.negatives, seed=args.seed + 2 + k,
                                       limit=args.limit, detector=det))
        train = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    except ValueError as exc:
        print(f"ledgepose train ledge-refiner: {exc}")
        return 1
    print(f"{len(train['x'])} training samples ({int(train['is_ledge'].sum())} on ledges), "
          f"{len(val['x'])} validation samples, {time.time() - t0:.0f} s", flush=True)
    recipe = {"command": "ledgepose train ledge-refiner " + " ".join(argv),
              "train_samples": len(train["x"]), "val_samples": len(val["x"])}
    res = train_ledge_refiner(train, val, args.out, cfg, epochs=args.epochs, batch=args.batch,
                              lr=args.lr, max_minutes=args.max_minutes, threads=args.threads,
                              seed=args.seed, recipe=recipe, bf16=args.bf16)
    best = max(res["history"], key=lambda r: r["score"])
    print("best " + json.dumps(best))
    if args.ship:
        dst = ship_ledge_refiner(Path(args.out) / "best.pt", best, recipe)
        print(f"wrote {dst}")
    return 0
