"""Training of the learned near-edge offset (:mod:`ledgepose.geometry.edge_offsets`).

``ledgepose train edge-offsets --n N --seed S --val-n M --val-seed T --workers W --out F.json``:

1. renders scenes ``render_scene(scene_seed(S, i), negative=False)`` for ``i < N`` (random
   camera presets, as ``ledgepose bench geometry`` renders its scenes, other seeds);
2. runs the geometry stage on each with the true box, camera and altitude and the learned
   offset off (:class:`ledgepose.geometry.estimate.GeometryConfig` otherwise default), and
   keeps, for every scene whose pair is right (orientation within 2 deg, each refined edge
   within 4 px of a different true edge), the features of its two edges
   (:func:`ledgepose.geometry.edge_offsets.edge_offset_features`) and the signed distance
   of the true near edge from the refined one along its outward normal (the target,
   clipped to +-3 px);
3. fits a perceptron (two ReLU hidden layers, Huber loss, AdamW, dropout, fixed seed) and
   reports on the ``M`` validation scenes the near edge's mean absolute error and the
   geometry bench's success criterion (orientation < 2 deg, width < 10 %) before and after
   the offset. The width after is estimated from the pixel widths (the truth's width in
   pixels against the refined width plus the offset), so it is a close estimate of what
   ``ledgepose bench geometry`` measures, not that bench.

Without ``--out`` the model is shipped as ``models/weights/edge_offsets.json`` and listed in
the manifest. The default seeds are used by no benchmark (geometry ``scene_seed(0, i)``,
pipeline 900000+).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["collect", "fit", "evaluate", "cli"]

_CLIP_PX = 3.0
_MATCH_PX = 4.0
_ORIENT_TOL_DEG = 2.0
_WIDTH_TOL = 0.10
_CHUNK = 40


def _scene_rows(seed: int, indices: list[int]) -> list[tuple]:
    """``(x, target, right, ok, width_px_refined, width_px_true, index)`` of each scene with
    a pose (geometry stage with the true box, learned offset off)."""
    from ledgepose.geometry.edge_offsets import edge_offset_features
    from ledgepose.geometry.estimate import GeometryConfig, estimate
    from ledgepose.synth.thermal import render_scene, scene_seed

    cfg = GeometryConfig(edge_offsets=False)
    rows = []
    for i in indices:
        sc = render_scene(scene_seed(seed, i), negative=False)
        t = sc.ledge
        pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                             config=cfg, return_debug=True)
        if pose is None or (sc.camera.has_distortion and not dbg["crop_undistorted"]):
            continue
        e = np.asarray(dbg["edges_crop"], np.float64)
        x, near, outward = edge_offset_features(dbg["crop_image"], e, dbg["nadir_crop"])
        truth = np.asarray(t.edges, np.float64) - np.tile(dbg["crop_origin"], 2)
        offs, which = [], []
        for k in (near, 1 - near):
            m = 0.5 * (e[k, :2] + e[k, 2:])
            best = (np.inf, -1)
            for j in range(2):
                a, b = truth[j, :2], truth[j, 2:]
                d = (b - a) / max(float(np.linalg.norm(b - a)), 1e-12)
                n = np.array([-d[1], d[0]])
                den = float(outward[k] @ n)
                if abs(den) > 1e-6:
                    s = float((a - m) @ n) / den  # m + s * outward lies on true edge j
                    if abs(s) < abs(best[0]):
                        best = (s, j)
            offs.append(best[0])
            which.append(best[1])
        d_or = abs((pose.orientation_deg - t.orientation_deg + 90.0) % 180.0 - 90.0)
        right = bool(d_or < _ORIENT_TOL_DEG and min(which) >= 0 and which[0] != which[1]
                     and max(abs(offs[0]), abs(offs[1])) < _MATCH_PX)
        ok = bool(d_or < _ORIENT_TOL_DEG and abs(pose.width_m - t.width_m) / t.width_m
                  < _WIDTH_TOL)
        rows.append((x, float(np.clip(offs[0], -_CLIP_PX, _CLIP_PX)) if right else 0.0,
                     right, ok, float(pose.width_px), float(t.width_px), i))
    return rows


def collect(n: int, seed: int, workers: int = 1, progress: bool = True
            ) -> dict[str, np.ndarray]:
    """Features and targets of ``n`` rendered scenes (see the module doc): ``x (R, F)``,
    ``y (R,)`` target px (0 where not right), ``right``, ``ok`` (bench success without the
    offset), ``w_est`` / ``w_true`` (pixel widths), ``index``; R <= n (scenes without a
    pose are left out). ``workers > 1``: spawned processes, same result in scene order."""
    chunks = [list(range(a, min(a + _CHUNK, n))) for a in range(0, n, _CHUNK)]
    rows: list[tuple] = []
    t0 = time.time()

    def report(k: int) -> None:
        if progress and (k % 10 == 0 or k == len(chunks)):
            print(f"  {chunks[k - 1][-1] + 1}/{n} scenes, {len(rows)} poses, "
                  f"{time.time() - t0:.0f} s", flush=True)

    if workers > 1:
        from ledgepose.workers import spawn_map

        for k, part in enumerate(spawn_map(_scene_rows, [(seed, c) for c in chunks], workers),
                                 1):
            rows += part
            report(k)
    else:
        for k, c in enumerate(chunks, 1):
            rows += _scene_rows(seed, c)
            report(k)
    if not rows:
        raise ValueError(f"collect: none of the {n} scenes (seed {seed}) gave a pose")
    x, y, right, ok, w_est, w_true, index = zip(*rows, strict=True)
    return {"x": np.stack(x), "y": np.array(y, np.float64), "right": np.array(right),
            "ok": np.array(ok), "w_est": np.array(w_est), "w_true": np.array(w_true),
            "index": np.array(index)}


def fit(data: dict[str, np.ndarray], hidden: int = 128, epochs: int = 200,
        weight_decay: float = 1e-2, dropout: float = 0.1, seed: int = 0,
        meta: dict[str, Any] | None = None) -> Any:
    """An :class:`ledgepose.geometry.edge_offsets.EdgeOffsetModel` fitted on the right
    pairs of ``data`` (:func:`collect`)."""
    from ledgepose.geometry.edge_offsets import EdgeOffsetModel

    m = data["right"]
    if m.sum() < 10:
        raise ValueError(f"fit: only {int(m.sum())} right pairs to learn from (need >= 10)")
    x, y = data["x"][m], data["y"][m]
    mu, sd = x.mean(0), x.std(0) + 1e-6
    g = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    f = x.shape[1]
    net = torch.nn.Sequential(torch.nn.Dropout(dropout), torch.nn.Linear(f, hidden),
                              torch.nn.ReLU(), torch.nn.Dropout(dropout),
                              torch.nn.Linear(hidden, hidden), torch.nn.ReLU(),
                              torch.nn.Linear(hidden, 1))
    opt = torch.optim.AdamW(net.parameters(), 2e-3, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    xt = torch.tensor((x - mu) / sd, dtype=torch.float32)
    yt = torch.tensor(y, dtype=torch.float32)[:, None]
    for _ in range(epochs):
        perm = torch.randperm(len(xt), generator=g)
        for b in range(0, len(xt), 256):
            i = perm[b:b + 256]
            loss = torch.nn.functional.huber_loss(net(xt[i]), yt[i], delta=0.5)
            opt.zero_grad()
            loss.backward()
            opt.step()
        sched.step()
    lin = [mod for mod in net if isinstance(mod, torch.nn.Linear)]
    layers = [(mod.weight.detach().double().numpy().T, mod.bias.detach().double().numpy())
              for mod in lin]
    return EdgeOffsetModel(mu, sd, layers, meta)


def evaluate(model: Any, data: dict[str, np.ndarray], max_shift_px: float = 3.0
             ) -> dict[str, float]:
    """Near-edge MAE (px, right pairs) and success before / after the offset (see the
    module doc for how the width after is estimated)."""
    shift = np.clip(model(data["x"]), -max_shift_px, max_shift_px)
    r = data["right"]
    w_after = data["w_est"] + shift
    ok_after = np.where(r, np.abs(w_after - data["w_true"]) / data["w_true"] < _WIDTH_TOL,
                        data["ok"])
    return {"scenes": int(len(r)), "right_pairs": int(r.sum()),
            "mae_before_px": float(np.abs(data["y"][r]).mean()),
            "mae_after_px": float(np.abs(data["y"][r] - shift[r]).mean()),
            "success_before": float(data["ok"].mean()), "success_after": float(ok_after.mean())}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ledgepose train edge-offsets",
                                description="Fit the learned near-edge offset of the geometry "
                                            "stage on rendered scenes.")
    p.add_argument("--n", type=int, default=24000, help="training scenes")
    p.add_argument("--seed", type=int, default=31, help="training dataset seed")
    p.add_argument("--val-n", type=int, default=1000, help="validation scenes")
    p.add_argument("--val-seed", type=int, default=32, help="validation dataset seed")
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--epochs", type=int, default=200)
    p.add_argument("--workers", type=int, default=1, help="processes collecting scenes")
    p.add_argument("--cache", default=None, metavar="F.npz",
                   help="keep the collected features here (reused when present)")
    p.add_argument("--out", default=None, help="model JSON to write (default: ship it as "
                                               "models/weights/edge_offsets.json)")
    return p


def cli(argv: list[str]) -> int:
    """``ledgepose train edge-offsets [--n N] [--seed S] [--workers W] [--out F.json]``."""
    args = _parser().parse_args(argv)
    prog = "ledgepose train edge-offsets"
    if args.n < 10 or args.val_n < 10:
        print(f"{prog}: --n and --val-n must be at least 10")
        return 2
    if args.workers < 1:
        print(f"{prog}: --workers must be at least 1, got {args.workers}")
        return 2
    if args.out and Path(args.out).suffix != ".json":
        print(f"{prog}: --out must end in .json, got {args.out}")
        return 2
    import cv2

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    key = f"{args.n}-{args.seed}-{args.val_n}-{args.val_seed}"
    cache = Path(args.cache) if args.cache else None
    if cache is not None and cache.is_file() and str(np.load(cache)["key"]) == key:
        z = np.load(cache)
        tr = {k[3:]: z[k] for k in z.files if k.startswith("tr_")}
        va = {k[3:]: z[k] for k in z.files if k.startswith("va_")}
    else:
        print(f"collecting {args.n} training scenes", flush=True)
        tr = collect(args.n, args.seed, args.workers)
        print(f"collecting {args.val_n} validation scenes", flush=True)
        va = collect(args.val_n, args.val_seed, args.workers)
        if cache is not None:
            np.savez(cache, key=key, **{f"tr_{k}": v for k, v in tr.items()},
                     **{f"va_{k}": v for k, v in va.items()})
    meta = {"command": f"{prog} " + " ".join(argv), "train_pairs": int(tr["right"].sum())}
    model = fit(tr, hidden=args.hidden, epochs=args.epochs, meta=meta)
    rows = {"train": evaluate(model, tr), "validation": evaluate(model, va)}
    model.meta["validation"] = rows["validation"]
    print("| scenes | right pairs | near-edge MAE before / after (px) | success before -> after |")
    print("|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name}, {r['scenes']} | {r['right_pairs']} | {r['mae_before_px']:.3f} / "
              f"{r['mae_after_px']:.3f} | {100 * r['success_before']:.1f} -> "
              f"{100 * r['success_after']:.1f} % |")
    from ledgepose.geometry.edge_offsets import ship_edge_model
    from ledgepose.weights import save_or_ship

    out = save_or_ship(model.save, args.out, "edge_offsets.json", ship_edge_model)
    print(f"wrote {out}")
    print(json.dumps(rows))
    return 0
