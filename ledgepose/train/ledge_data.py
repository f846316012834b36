"""Detection training data held in RAM: frames normalised and letterboxed once to the base
network size and stored as uint8, with padded box/angle targets in network pixels.

Sources: a folder of frames with YOLO txt or Pascal VOC XML labels (``ledgepose.data``;
ledge angles come from ``truth/<stem>.json`` when the folder was written by the thermal
renderer, otherwise they are unknown (NaN) and the angle loss skips them), or scenes rendered
on the fly by ``ledgepose.synth.thermal``.

Targets: ``(N, M, 6)`` rows ``(class, x1, y1, x2, y2, angle_deg)``; ``class = -1`` pads.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ledgepose.data import read_labels
from ledgepose.io import IMAGE_SUFFIXES, read_frame
from ledgepose.preprocess import PreprocessConfig, boxes_to_network, letterbox, normalize_batch

__all__ = ["DetectionSet", "encode_frame", "load_folder", "render_set", "split_set",
           "list_images", "pad_targets"]

_DEFAULT_PRE = PreprocessConfig()


@dataclass
class DetectionSet:
    """Frames and targets in RAM.

    Attributes:
        images: ``(N, 1, H, W)`` uint8 (normalised x 255, letterboxed).
        targets: ``(N, M, 6)`` float32, network pixels (see module docstring).
        families: scene family per frame (``""`` when unknown), for held-out splits.
        names: file name or ``"seed<k>"`` per frame.
    """

    images: torch.Tensor
    targets: torch.Tensor
    families: list[str]
    names: list[str]

    def __len__(self) -> int:
        return int(self.images.shape[0])

    def subset(self, idx: Sequence[int] | np.ndarray) -> DetectionSet:
        idx = [int(i) for i in idx]
        return DetectionSet(self.images[idx], self.targets[idx],
                            [self.families[i] for i in idx], [self.names[i] for i in idx])

    def batch(self, idx: Sequence[int] | torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Float images in [0, 1] and targets for the given indices."""
        idx = torch.as_tensor(idx, dtype=torch.int64)
        return self.images[idx].float() / 255.0, self.targets[idx].clone()

    def boxes_wh(self) -> np.ndarray:
        """``(K, 2)`` widths/heights of all valid boxes (network pixels), for k-means."""
        t = self.targets.reshape(-1, 6)
        t = t[t[:, 0] >= 0]
        return (t[:, 3:5] - t[:, 1:3]).numpy()


def pad_targets(rows: Sequence[np.ndarray], m: int | None = None) -> torch.Tensor:
    """Stack per-frame ``(k_i, 6)`` rows into ``(N, M, 6)`` padded with -1."""
    m = max([len(r) for r in rows] + [1]) if m is None else m
    out = torch.full((len(rows), m, 6), -1.0)
    for i, r in enumerate(rows):
        if len(r):
            out[i, : len(r)] = torch.as_tensor(np.asarray(r, np.float32)[:m])
    return out


def encode_frame(frame: np.ndarray, boxes: np.ndarray, classes: np.ndarray,
                 angles_deg: np.ndarray, config: PreprocessConfig = _DEFAULT_PRE,
                 ) -> tuple[torch.Tensor, np.ndarray]:
    """One scalar frame + frame-pixel labels -> uint8 ``(1, H, W)`` network image and
    ``(k, 6)`` target rows in network pixels."""
    x = torch.from_numpy(np.ascontiguousarray(frame, np.float32))[None, None]
    x = normalize_batch(x, config.lo_pct, config.hi_pct)
    img, params = letterbox(x, config.input_hw, config.pad_value)
    u8 = (img[0] * 255.0 + 0.5).clamp(0, 255).to(torch.uint8)
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    if len(boxes) == 0:
        return u8, np.zeros((0, 6), np.float32)
    nb = boxes_to_network(torch.from_numpy(boxes)[None], params)[0].numpy()
    # Letterboxing scales both axes alike, so the angle is unchanged.
    rows = np.column_stack([np.asarray(classes, np.float32), nb,
                            np.asarray(angles_deg, np.float32)])
    return u8, rows


def list_images(root: str | Path) -> list[Path]:
    """Image files of a dataset folder (``root/images/*`` if present, else ``root/*``), sorted."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"data folder not found: {root}")
    base = root / "images" if (root / "images").is_dir() else root
    files = sorted(p for p in base.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise ValueError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in {base}")
    return files


def _truth(path: Path) -> dict[str, Any] | None:
    cand = path.parent.parent / "truth" / f"{path.stem}.json"
    if not cand.is_file():
        return None
    return json.loads(cand.read_text())


def _truth_angle_family(truth: dict[str, Any] | None, n: int) -> tuple[np.ndarray, str]:
    if truth is None:
        return np.full(n, np.nan, np.float32), ""
    ledge = truth.get("ledge") or {}
    angle = ledge.get("orientation_deg", np.nan) if isinstance(ledge, dict) else np.nan
    return np.full(n, float(angle) if angle is not None else np.nan, np.float32), str(
        truth.get("family", ""))


def load_folder(root: str | Path, config: PreprocessConfig = _DEFAULT_PRE,
                class_names: Sequence[str] = ("ledge",)) -> DetectionSet:
    """Read a labelled folder (YOLO txt or VOC XML beside the images) into RAM."""
    imgs, rows, fams, names = [], [], [], []
    for path in list_images(root):
        frame = read_frame(path)
        h, w = frame.shape[:2]
        boxes, classes = read_labels(path, w, h, class_names)
        angles, family = _truth_angle_family(_truth(path), len(boxes))
        u8, r = encode_frame(frame, boxes, classes, angles, config)
        imgs.append(u8)
        rows.append(r)
        fams.append(family)
        names.append(path.name)
    return DetectionSet(torch.stack(imgs), pad_targets(rows), fams, names)


def _render_one(args: tuple[int, PreprocessConfig, dict[str, Any]]) -> tuple:
    from ledgepose.synth.thermal import render_scene

    seed, config, kwargs = args
    torch.set_num_threads(1)
    scene = render_scene(seed, **kwargs)
    if scene.ledge is None:
        boxes, angles = np.zeros((0, 4)), np.zeros(0)
    else:
        boxes = np.asarray(scene.ledge.box, np.float32)[None]
        angles = np.asarray([scene.ledge.orientation_deg], np.float32)
    u8, r = encode_frame(scene.frame, boxes, np.zeros(len(boxes)), angles, config)
    return u8, r, str(getattr(scene, "family", ""))


def render_set(seeds: Sequence[int], config: PreprocessConfig = _DEFAULT_PRE,
               workers: int = 1, **render_kwargs: Any) -> DetectionSet:
    """Render scenes ``render_scene(seed, **render_kwargs)`` for each seed into RAM."""
    jobs = [(int(s), config, render_kwargs) for s in seeds]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            out = list(pool.map(_render_one, jobs, chunksize=16))
    else:
        out = [_render_one(j) for j in jobs]
    return DetectionSet(torch.stack([o[0] for o in out]), pad_targets([o[1] for o in out]),
                        [o[2] for o in out], [f"seed{s}" for s in seeds])


def split_set(ds: DetectionSet, val_frac: float = 0.1, seed: int = 0,
              val_families: Sequence[str] = ()) -> tuple[DetectionSet, DetectionSet]:
    """Train/validation split: every frame of ``val_families`` plus a random ``val_frac`` of
    the rest goes to validation."""
    rng = np.random.default_rng(seed)
    fam = np.array([f in set(val_families) for f in ds.families])
    rest = np.flatnonzero(~fam)
    n_val = int(round(val_frac * len(rest)))
    pick = rng.permutation(rest)[:n_val]
    val = np.sort(np.concatenate([np.flatnonzero(fam), pick]))
    train = np.setdiff1d(np.arange(len(ds)), val)
    return ds.subset(train), ds.subset(val)
