"""Training of the cross-section re-ranking (:mod:`ledgepose.geometry.cross_section`).

``ledgepose train cross-section --n N --seed S --detector-n M --detector-seed T ...``:

1. renders ``N`` scenes ``render_scene(scene_seed(S, i), negative=False)`` (random camera
   presets, as ``ledgepose bench geometry`` renders its scenes, other seeds) searched in
   their true box, and ``M`` frames ``render_scene(T + i, preset=...)`` (the pipeline
   bench's three 382 x 288 lenses in turn) searched in the shipped detector's best box with
   its angle prior and the pipeline's geometry settings
   (:func:`ledgepose.pipeline.default_geometry_config`);
2. keeps, for each, the profile across the search's best pair
   (:func:`ledgepose.geometry.cross_section.cross_section`), the offsets of the two true
   edges in it, and the offsets and rightness (orientation < 2 deg, width < 10 %) of the
   search's best ``--candidates`` pairs (re-ranking off, every candidate measured);
3. fits :class:`ledgepose.models.cross_section_net.CrossSectionNet` to put each true edge's
   probability at its offset (cross-entropy over the offsets, AdamW, one-cycle schedule,
   gain and noise augmentation, fixed seed);
4. chooses ``rank_weight`` (:func:`ledgepose.geometry.cross_section.rerank_order`) on the
   validation scenes (the same two kinds, other seeds): the weight with the most right
   first pairs over both kinds, and reports the right first pairs before / after.

Without ``--out`` the model is shipped as ``models/weights/cross_section.pt`` and listed in
the manifest. The default seeds are used by no benchmark or other trainer (geometry bench
``scene_seed(0, i)``; pipeline bench 900000+; tuning 800000, held out 950000 / 960000;
the pose verifier 1400000-1708000; the detector's fine-tune 2000000+).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

# the pipeline bench's success criterion and its 382 x 288 presets (the three Optris lenses)
from ledgepose.bench.pipeline import _PRESETS_382 as _PRESETS
from ledgepose.bench.pipeline import pose_is_right

__all__ = ["collect", "collect_rows", "cached_sets", "collected_sets", "true_box_scenes",
           "detector_scenes", "candidates_estimator",
           "add_scene_set_arguments", "scene_set_error", "fit", "rank_scores", "choose_rank_weight",
           "cli"]

_CHUNK = 40
_RANK_WEIGHTS = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)
_EST: Any = None


def _right(pose: Any, truth: Any) -> bool:
    """:func:`ledgepose.bench.pipeline.pose_is_right` of a pose and a scene's ledge."""
    return pose_is_right(pose.orientation_deg, pose.width_m, truth.orientation_deg,
                         truth.width_m)


def _row(sc: Any, pose: Any, dbg: dict[str, Any], k: int) -> tuple | None:
    """``(profile, true offsets, candidate offsets (k, 2), right (k,), n)`` of one search."""
    from ledgepose.geometry.cross_section import cross_section, line_offsets, pair_angle_deg

    if pose is None or dbg.get("pair") is None:
        return None
    b = np.asarray(dbg["box_crop"], np.float64)
    center = 0.5 * (b[:2] + b[2:])
    pairs = [dbg["pair"]] + [a["pair"] for a in dbg["alternatives"]]
    poses = [pose] + [a["pose"] for a in dbg["alternatives"]]
    prof, normal = cross_section(dbg["crop_image"], center, pair_angle_deg(pairs[0].edges),
                                 dbg["nadir_crop"])
    truth = np.asarray(sc.ledge.edges, np.float64) - np.tile(dbg["crop_origin"], 2)
    offs = np.full((k, 2), np.nan)
    right = np.zeros(k, bool)
    for j, (pair, p) in enumerate(zip(pairs, poses, strict=True)):
        offs[j] = line_offsets(pair.edges, center, normal)
        right[j] = _right(p, sc.ledge)
    return prof, line_offsets(truth, center, normal), offs, right, len(pairs)


def true_box_scenes(seed: int, indices: Any) -> Any:
    """``(scene, its true box, None)`` of ``render_scene(scene_seed(seed, i))`` for each
    index: the geometry bench's kind of scene, searched without an angle prior. Shared by
    this trainer and ``train rerank-rule``."""
    from ledgepose.synth.thermal import render_scene, scene_seed

    for i in indices:
        sc = render_scene(scene_seed(seed, i), negative=False)
        yield sc, sc.ledge.box, None


def candidates_estimator() -> Any:
    """The shipped estimator whose detector and geometry settings the detector-box scenes
    use (:func:`ledgepose.train.pose_verifier.candidate_estimator`, one thread), made once a
    process."""
    global _EST
    if _EST is None:
        from ledgepose.train.pose_verifier import candidate_estimator

        _EST = candidate_estimator(threads=1)
    return _EST


def detector_scenes(seed: int, indices: Any) -> Any:
    """``(scene, the shipped detector's best box, its angle)`` of ``render_scene(seed + i)``
    on the pipeline bench's three 382x288 lenses in turn, for each index whose frame has a
    detection. Shared by this trainer and ``train rerank-rule``."""
    from ledgepose.synth.thermal import render_scene

    det = candidates_estimator().detector
    for i in indices:
        sc = render_scene(seed + i, preset=_PRESETS[i % len(_PRESETS)], negative=False)
        dets = det(sc.frame)
        if dets:
            yield sc, dets[0].box, dets[0].angle_deg


def _search_rows(scenes: Any, cfg: Any, k: int) -> list[tuple]:
    """:func:`_row` of each ``(scene, box, prior)`` searched with ``cfg``."""
    from ledgepose.geometry import estimate

    rows = []
    for sc, box, prior in scenes:
        pose, dbg = estimate(sc.frame, box, camera=sc.camera, altitude_m=sc.altitude_m,
                             config=cfg, prior_deg=prior, return_debug=True)
        r = _row(sc, pose, dbg, k)
        if r is not None:
            rows.append(r)
    return rows


def _true_box_rows(seed: int, indices: list[int], k: int) -> list[tuple]:
    from ledgepose.geometry import GeometryConfig

    return _search_rows(true_box_scenes(seed, indices),
                        all_pairs_config(GeometryConfig(), k, cross_section=False), k)


def _detector_rows(seed: int, indices: list[int], k: int) -> list[tuple]:
    return _search_rows(detector_scenes(seed, indices),
                        all_pairs_config(candidates_estimator().geometry_config, k,
                                         cross_section=False), k)


def all_pairs_config(base: Any, k: int, **fields: Any) -> Any:
    """``base`` (a :class:`ledgepose.geometry.GeometryConfig`) measuring the pair search's
    best ``k`` pairs however far their scores fall below the first (as the trainers'
    searches do), with ``fields`` changed too."""
    return replace(base, alternatives=k,
                   search=replace(base.search, alternative_max_gap=np.inf), **fields)


def collect_rows(true_fn: Any, detector_fn: Any, n: int, seed: int, kind: str,
                 candidates: int, workers: int, progress: bool) -> list[tuple]:
    """The rows ``fn(seed, indices, candidates)`` gives for ``n`` scenes of ``kind``
    (``true_fn`` for ``"true"``, ``detector_fn`` for ``"detector"``), in chunks of scenes,
    on ``workers`` processes, with a progress line every 1000 scenes or so; ``ValueError``
    when none gives a row. Shared by this trainer and ``train rerank-rule``."""
    if kind not in ("true", "detector"):
        raise ValueError(f"kind must be 'true' or 'detector', got {kind!r}")
    fn = true_fn if kind == "true" else detector_fn
    chunks = [list(range(a, min(a + _CHUNK, n))) for a in range(0, n, _CHUNK)]
    rows: list[tuple] = []
    t0 = time.time()
    if workers > 1:
        from ledgepose.workers import spawn_map

        parts = spawn_map(fn, [(seed, c, candidates) for c in chunks], workers)
    else:
        parts = (fn(seed, c, candidates) for c in chunks)
    for j, part in enumerate(parts, 1):
        rows += part
        if progress and (j % 25 == 0 or j == len(chunks)):
            print(f"  {kind} boxes: {chunks[j - 1][-1] + 1}/{n} scenes, {len(rows)} kept, "
                  f"{time.time() - t0:.0f} s", flush=True)
    if not rows:
        raise ValueError(f"collect: none of the {n} scenes (seed {seed}) gave a pose")
    return rows


def cached_sets(sets: dict[str, tuple[int, int, str]], candidates: int, cache: Path | None,
                collect_set: Any) -> dict[str, dict[str, np.ndarray]]:
    """Each named ``(n, seed, kind)`` set collected by ``collect_set(n, seed, kind)`` (sets
    of 0 scenes left out), or read from ``cache`` when it holds the same sets; written to
    ``cache`` when given. Shared by this trainer and ``train rerank-rule``."""
    key = json.dumps([sets, candidates])
    data: dict[str, dict[str, np.ndarray]] = {}
    if cache is not None and cache.is_file() and str(np.load(cache)["key"]) == key:
        z = np.load(cache)
        for name in sets:
            if f"{name}/count" in z.files:
                data[name] = {k.split("/", 1)[1]: z[k] for k in z.files
                              if k.startswith(name + "/")}
        return data
    for name, (n, seed, kind) in sets.items():
        if n > 0:
            print(f"collecting {name} ({n} scenes)", flush=True)
            data[name] = collect_set(n, seed, kind)
    if cache is not None:
        np.savez(cache, key=key, **{f"{name}/{k}": v for name, d in data.items()
                                    for k, v in d.items()})
    return data


def collect(n: int, seed: int, kind: str = "true", candidates: int = 8, workers: int = 1,
            progress: bool = True) -> dict[str, np.ndarray]:
    """Profiles and candidates of ``n`` scenes of ``kind`` (``"true"``: true boxes,
    ``"detector"``: the shipped detector's best box; see the module doc): ``profile (R, C,
    L)``, ``y (R, 2)`` true offsets, ``offsets (R, K, 2)`` (NaN past ``count``), ``right
    (R, K)``, ``count (R,)``; R <= n (scenes without a pose or a box are left out)."""
    rows = collect_rows(_true_box_rows, _detector_rows, n, seed, kind, candidates, workers,
                        progress)
    prof, y, offs, right, count = zip(*rows, strict=True)
    return {"profile": np.stack(prof), "y": np.stack(y), "offsets": np.stack(offs),
            "right": np.stack(right), "count": np.array(count)}


def _targets(y: torch.Tensor, bins: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Two-bin soft targets ``(R, 2, bins)`` of offsets ``y (R, 2)``, and which rows have
    both edges inside the profile."""
    pos = y + bins / 2
    ok = ((pos >= 0) & (pos <= bins - 1)).all(1)
    pos = pos.clamp(0, bins - 1 - 1e-4)
    lo = pos.floor().long()
    fr = pos - lo
    t = torch.zeros(len(y), 2, bins)
    t.scatter_(2, lo[..., None], (1 - fr)[..., None])
    t.scatter_add_(2, (lo + 1).clamp(max=bins - 1)[..., None], fr[..., None])
    return t, ok


def fit(data: dict[str, np.ndarray], epochs: int = 20, batch: int = 256, lr: float = 2e-3,
        width: int = 48, seed: int = 0, progress: bool = True) -> Any:
    """A :class:`ledgepose.models.cross_section_net.CrossSectionNet` fitted on ``data``'s
    profiles (:func:`collect`, kinds concatenated), in eval mode."""
    from ledgepose.geometry.cross_section import CHANNELS, PROFILE_BINS
    from ledgepose.models.cross_section_net import CrossSectionNet

    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    x = torch.as_tensor(data["profile"], dtype=torch.float32)
    t, ok = _targets(torch.as_tensor(data["y"], dtype=torch.float32), PROFILE_BINS)
    x, t = x[ok], t[ok]
    if len(x) < batch:
        batch = max(len(x), 1)
    if len(x) < 2:
        raise ValueError(f"fit: only {len(x)} scenes with both true edges in the profile")
    net = CrossSectionNet(len(CHANNELS), width)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    per = len(x) // batch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=epochs * per)
    t0 = time.time()
    for ep in range(epochs):
        net.train()
        perm = torch.randperm(len(x), generator=g)
        total = 0.0
        for b in range(per):
            i = perm[b * batch:(b + 1) * batch]
            xb = x[i] * torch.empty(len(i), 1, 1).uniform_(0.7, 1.4, generator=g)
            xb[:, :-1] += 0.02 * torch.randn(xb[:, :-1].shape, generator=g)
            loss = -(t[i] * torch.log_softmax(net(xb), -1)).sum(-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item()
        if progress:
            print(f"  epoch {ep + 1}/{epochs}: loss {total / per:.3f}, "
                  f"{time.time() - t0:.0f} s", flush=True)
    return net.eval()


def rank_scores(model: Any, data: dict[str, np.ndarray]) -> np.ndarray:
    """``(R, K)`` profile scores of ``data``'s candidates (``-inf`` outside the profile or
    past ``count``)."""
    lp = np.concatenate([model.log_probs(data["profile"][a:a + 512])
                         for a in range(0, len(data["profile"]), 512)])
    s = np.stack([model.pair_scores(lp[r], data["offsets"][r]) for r in range(len(lp))])
    return np.where(np.arange(s.shape[1])[None] < data["count"][:, None], s, -np.inf)


def _first_right(data: dict[str, np.ndarray], scores: np.ndarray, rank_weight: float) -> int:
    """How many of ``data``'s rows have their first candidate after
    :func:`ledgepose.geometry.cross_section.rank_order` right."""
    from ledgepose.geometry.cross_section import rank_order

    first = [rank_order(s, rank_weight)[0] for s in scores]
    return int(data["right"][np.arange(len(first)), first].sum())


def choose_rank_weight(model: Any, val: dict[str, dict[str, np.ndarray]],
                       weights: tuple[float, ...] = _RANK_WEIGHTS
                       ) -> tuple[float, dict[str, dict[str, float]]]:
    """The rank weight with the most right first pairs over all of ``val``'s kinds (ties:
    the larger weight, closer to the search's own order), and per kind the share of right
    first pairs before, after, and with any of the candidates right."""
    scores = {name: rank_scores(model, d) for name, d in val.items()}
    right = {name: {w: _first_right(d, scores[name], w) for w in weights}
             for name, d in val.items()}
    best = max(sorted(weights, reverse=True), key=lambda w: sum(r[w] for r in right.values()))
    report = {}
    for name, d in val.items():
        n = len(d["right"])
        report[name] = {"scenes": int(n), "first": float(d["right"][:, 0].mean()),
                        "reranked": right[name][best] / n, "any": float(d["right"].any(1).mean()),
                        **{f"reranked_w{w:g}": right[name][w] / n for w in weights}}
    return float(best), report


def add_scene_set_arguments(p: argparse.ArgumentParser, defaults: dict[str, int],
                            cache_help: str) -> None:
    """The scene-set options of this trainer and ``train rerank-rule``: ``--n``, ``--seed``,
    ``--detector-n``, ``--detector-seed``, ``--val-n``, ``--val-seed``,
    ``--val-detector-n``, ``--val-detector-seed`` (their ``defaults``, keyed by the
    attribute names), ``--candidates``, ``--workers``, ``--cache`` and ``--out``."""
    p.add_argument("--n", type=int, default=defaults["n"],
                   help="training scenes with true boxes")
    p.add_argument("--seed", type=int, default=defaults["seed"])
    p.add_argument("--detector-n", type=int, default=defaults["detector_n"],
                   help="training frames searched in the detector's box")
    p.add_argument("--detector-seed", type=int, default=defaults["detector_seed"])
    p.add_argument("--val-n", type=int, default=defaults["val_n"])
    p.add_argument("--val-seed", type=int, default=defaults["val_seed"])
    p.add_argument("--val-detector-n", type=int, default=defaults["val_detector_n"])
    p.add_argument("--val-detector-seed", type=int, default=defaults["val_detector_seed"])
    p.add_argument("--candidates", type=int, default=8, help="pairs re-ranked per box")
    p.add_argument("--workers", type=int, default=1, help="processes collecting scenes")
    p.add_argument("--cache", default=None, metavar="F.npz", help=cache_help)
    p.add_argument("--out", default=None, help="model file to write (.pt; default: ship it "
                                               "as models/weights/cross_section.pt)")


def scene_set_error(args: argparse.Namespace, prog: str, extra_ok: bool, extra: str) -> bool:
    """Print what is wrong with the options of :func:`add_scene_set_arguments` (the
    trainer's own condition ``extra_ok``, described by ``extra``, is checked with
    ``--workers`` and ``--epochs``) and return True; False when nothing is."""
    if min(args.n + args.detector_n, args.val_n + args.val_detector_n) < 10 or min(
            args.n, args.detector_n, args.val_n, args.val_detector_n) < 0:
        print(f"{prog}: --n + --detector-n and --val-n + --val-detector-n must be at least "
              f"10 (none negative)")
        return True
    if args.workers < 1 or args.candidates < 2 or args.epochs < 1 or not extra_ok:
        print(f"{prog}: --workers and --epochs must be at least 1, --candidates at least 2, "
              f"{extra}")
        return True
    if args.out and Path(args.out).suffix != ".pt":
        print(f"{prog}: --out must end in .pt, got {args.out}")
        return True
    return False


def collected_sets(args: argparse.Namespace, collect_set: Any
                   ) -> dict[str, dict[str, np.ndarray]]:
    """The four scene sets the options name (``train_true``, ``train_detector``,
    ``val_true``, ``val_detector``), collected by ``collect_set(n, seed, kind, candidates,
    workers)`` or read from ``--cache`` (:func:`cached_sets`)."""
    sets = {"train_true": (args.n, args.seed, "true"),
            "train_detector": (args.detector_n, args.detector_seed, "detector"),
            "val_true": (args.val_n, args.val_seed, "true"),
            "val_detector": (args.val_detector_n, args.val_detector_seed, "detector")}
    return cached_sets(sets, args.candidates, Path(args.cache) if args.cache else None,
                       lambda n, seed, kind: collect_set(n, seed, kind, args.candidates,
                                                         args.workers))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ledgepose train cross-section",
                                description="Fit the geometry stage's cross-section re-ranking "
                                            "on rendered scenes.")
    add_scene_set_arguments(p, {"n": 12000, "seed": 2500000, "detector_n": 12000,
                                "detector_seed": 3000000, "val_n": 500, "val_seed": 2600000,
                                "val_detector_n": 500, "val_detector_seed": 3100000},
                            "keep the collected profiles here (reused when present)")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--width", type=int, default=48,
                   help="channels of the network's convolutions (the shipped model: 48)")
    return p


def cli(argv: list[str]) -> int:
    """``ledgepose train cross-section [--n N] [--detector-n M] ... [--out F.pt]``."""
    args = _parser().parse_args(argv)
    prog = "ledgepose train cross-section"
    if scene_set_error(args, prog, args.width >= 4, "--width at least 4"):
        return 2
    import cv2

    from ledgepose.geometry.cross_section import CrossSectionModel, ship_cross_section_model
    from ledgepose.weights import save_or_ship

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    data = collected_sets(args, collect)
    train = [d for name, d in data.items() if name.startswith("train")]
    net = fit({k: np.concatenate([d[k] for d in train]) for k in ("profile", "y")},
              epochs=args.epochs, width=args.width)
    model = CrossSectionModel(net, 0.0, args.candidates)
    val = {name[4:]: d for name, d in data.items() if name.startswith("val")}
    weight, report = choose_rank_weight(model, val)
    model.rank_weight = weight
    model.meta = {"command": f"{prog} " + " ".join(argv), "validation": report,
                  "recipe": {k: v for k, v in vars(args).items() if k not in ("cache", "out")},
                  "train_scenes": {name: int(len(d["count"])) for name, d in data.items()
                                   if name.startswith("train")}}
    print(f"rank weight {weight:g}")
    print("| validation boxes | scenes | search's first pair right | re-ranked | any of "
          f"the best {args.candidates} |")
    print("|---|---|---|---|---|")
    for name, r in report.items():
        print(f"| {name} | {r['scenes']} | {100 * r['first']:.1f} % | "
              f"{100 * r['reranked']:.1f} % | {100 * r['any']:.1f} % |")
    out = save_or_ship(model.save, args.out, "cross_section.pt", ship_cross_section_model)
    print(f"wrote {out}")
    print(json.dumps(report))
    return 0
