"""Training of the pair-search ranker (:mod:`ledgepose.geometry.ranker`).

``ledgepose train pair-ranker --n N --seed S --val-n M --val-seed T [--workers W] --out F.json``:

1. renders ``N`` scenes (:func:`ledgepose.synth.thermal.render_scene` with seeds ``S, S+1,
   ...``, every camera preset in turn, a ledge in each);
2. runs the geometry stage on each, once with the true box (geometry's default config, as
   ``ledgepose bench geometry``; with ``--with-prior`` once more with the true angle +
   N(0, 3 deg) as the angle prior, as its ``geometry_truthprior`` row), once with a loose
   box around it (10-60 %
   larger per side; the pipeline's config) and once per detector box of the shipped
   detector (the pipeline's config and the detector's angle prior, as
   :class:`LedgePoseEstimator`), with the hand-made ranking, and keeps every image-scored
   candidate pair with its features (:func:`ledgepose.geometry.ranker.pair_features`) and
   whether it is the ledge (orientation within 2 deg and width within 10 % of the truth);
3. fits a two-layer perceptron, listwise (the candidates of a crop compete in a softmax;
   AdamW, fixed seed), calibrates its output into a probability, and reports, on the ``M``
   validation scenes, how often the top candidate is the ledge with the hand-made score and
   with the ranker. With ``--patches`` the candidates' strip patches are collected too and
   the patch ranker (:class:`ledgepose.geometry.ranker.PatchRanker`, a small CNN) is fitted
   on mini-batches of crops instead (``--out`` then ends in ``.pt``; measured against the
   perceptron in :mod:`ledgepose.geometry.ranker`, not shipped).

Use seeds that no benchmark uses (the benchmarks: geometry ``scene_seed(0, i)``, pipeline
900000+, tuning 800000+).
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

__all__ = ["collect", "fit_ranker", "top1", "cli"]

_ORIENT_TOL_DEG = 2.0
_WIDTH_TOL = 0.10
_PRESETS = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80", "flir-lepton-3.5",
            "flir-boson-640")


def _labels(cands: dict[str, Any], orientation_deg: float, width_px: float) -> np.ndarray:
    d = np.abs((cands["orientation_deg"] - orientation_deg + 90.0) % 180.0 - 90.0)
    return (d < _ORIENT_TOL_DEG) & (np.abs(cands["width_px"] - width_px)
                                    < _WIDTH_TOL * width_px)


def _draws(n: int, seed: int, with_prior: bool) -> list[tuple[float | None, np.ndarray]]:
    """Per scene the random draws of :func:`collect` (prior noise, loose-box growth), in the
    order one generator seeded with ``seed`` gives them, so workers give the same crops."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        noise = float(rng.normal(0.0, 3.0)) if with_prior else None
        out.append((noise, rng.uniform(0.1, 0.6, 4)))
    return out


def _scene_crops(ks: list[int], seed: int, detector: Any, patches: bool,
                 draws: list[tuple[float | None, np.ndarray]]) -> list[list[tuple]]:
    """Per scene ``seed + k`` (``k`` in ``ks``, ``draws`` theirs) the searched crops:
    ``(features, label, hand, kind, patches | None)`` each. ``detector == "shipped"``: load
    the shipped detector here (a worker process)."""
    from ledgepose.geometry import GeometryConfig, estimate
    from ledgepose.geometry.segments import grow_box
    from ledgepose.pipeline import default_geometry_config
    from ledgepose.synth.thermal import render_scene

    if isinstance(detector, str):
        from ledgepose.detector import LedgeDetector

        detector = LedgeDetector.from_pretrained(runtime="onnx", threads=1)
    g_true = GeometryConfig()
    g_true = replace(g_true, search=replace(g_true.search, use_ranker=False))
    g_det = default_geometry_config()
    g_det = replace(g_det, search=replace(g_det.search, use_ranker=False))
    if patches:
        g_true = replace(g_true, search=replace(g_true.search, keep_patches=True))
        g_det = replace(g_det, search=replace(g_det.search, keep_patches=True))
    out = []
    for k, (noise, grow) in zip(ks, draws, strict=True):
        sc = render_scene(seed + k, preset=_PRESETS[k % len(_PRESETS)], negative=False)
        led = sc.ledge
        jobs = [(led.box, g_true, None, 0)]
        if noise is not None:
            jobs.append((led.box, g_true, float(led.orientation_deg + noise) % 180.0, 3))
        # a box that is not tight (grow: 4 fractions in 0.1-0.6, one per side), so that
        # the ranker learns to do without the box fit
        jobs.append((grow_box(led.box, grow, sc.frame.shape), g_det, None, 2))
        if detector is not None:
            jobs += [(d.box, g_det, d.angle_deg, 1) for d in detector(sc.frame)[:3]]
        crops = []
        for box, cfg, prior, kind in jobs:
            _, dbg = estimate(sc.frame, box, camera=sc.camera, altitude_m=sc.altitude_m,
                              config=cfg, prior_deg=prior, return_debug=True)
            pair = dbg["pair"]
            if pair is None or not pair.candidates:
                continue
            c = pair.candidates
            crops.append((c["features"], _labels(c, led.orientation_deg, led.width_px),
                          c["score"], kind,
                          c["patches"].astype(np.float16) if patches else None))
        out.append(crops)
    return out


def collect(n: int, seed: int, detector: Any = None, progress: bool = True,
            with_prior: bool = False, patches: bool = False, workers: int = 1
            ) -> dict[str, np.ndarray]:
    """Candidates of ``n`` rendered scenes: ``features (R, F)``, ``label (R,)``, ``group (R,)``
    (one group per searched crop), ``hand (R,)`` (the hand-made score), ``kind (R,)``
    (0 true box, 1 detector box, 2 a loose box around the truth, 3 the true box with the
    true angle + N(0, 3 deg) as the prior); with ``patches`` also ``patches (R, rows, cols)``
    float16 (:func:`ledgepose.geometry.ranker.pair_patches`).

    ``workers > 1`` splits the scenes between that many spawned processes (one thread
    each); ``detector`` must then be ``None`` or ``"shipped"`` (each worker loads the
    shipped detector). The result is the same as one process gives, in scene order."""
    if workers > 1 and detector is not None and detector != "shipped":
        raise ValueError("collect: with workers > 1 pass detector=None or 'shipped' (each "
                         "worker loads the shipped detector)")
    draws = _draws(n, seed, with_prior)
    chunk = 25
    jobs = [(list(range(a, min(a + chunk, n))), seed, detector, patches,
             draws[a:a + chunk]) for a in range(0, n, chunk)]
    scenes: list[list[tuple]] = []
    t0 = time.time()

    def report(k: int) -> None:
        done = min(k * chunk, n)
        if progress and (done % 250 == 0 or done == n):
            crops = sum(len(c) for c in scenes)
            print(f"  {done}/{n} scenes, {crops} crops, {time.time() - t0:.0f} s", flush=True)

    if workers > 1:
        from ledgepose.workers import spawn_map

        for k, part in enumerate(spawn_map(_scene_crops, jobs, workers), 1):
            scenes += part
            report(k)
    else:
        if isinstance(detector, str):
            from ledgepose.detector import LedgeDetector

            detector = LedgeDetector.from_pretrained(runtime="onnx", threads=1)
        for k, job in enumerate(jobs, 1):
            scenes += _scene_crops(job[0], seed, detector, patches, job[4])
            report(k)
    crops = [c for sc in scenes for c in sc]
    if not crops:
        raise ValueError("no candidates were collected")
    feats, labels, hand, kinds, strips = zip(*crops, strict=True)
    out = {"features": np.concatenate(feats), "label": np.concatenate(labels),
           "group": np.concatenate([np.full(len(h), g) for g, h in enumerate(hand)]),
           "hand": np.concatenate(hand),
           "kind": np.concatenate([np.full(len(h), kd) for kd, h in zip(kinds, hand,
                                                                         strict=True)])}
    if patches:
        out["patches"] = np.concatenate(strips)
    return out


def top1(score: np.ndarray, data: dict[str, np.ndarray], kind: int | None = None) -> float:
    """Fraction of crops whose top-scoring candidate is the ledge (crops of ``kind`` only)."""
    sel = np.ones(len(score), bool) if kind is None else data["kind"] == kind
    g, s, y = data["group"][sel], score[sel], data["label"][sel]
    if len(g) == 0:
        return float("nan")
    order = np.lexsort((-s, g))
    first = np.concatenate([[True], g[order][1:] != g[order][:-1]])
    return float(y[order][first].mean())


def _listwise_loss(s: torch.Tensor, g: torch.Tensor, y: torch.Tensor, n: int) -> torch.Tensor:
    """Mean over crops with a right candidate of ``-log sum_right softmax(s)`` (the crop's
    candidates compete; duplicates of the right pair all count as right)."""
    m = torch.full((n,), -1e9, dtype=s.dtype).scatter_reduce(0, g, s, "amax")
    e = torch.exp(s - m[g])
    den = torch.zeros(n, dtype=s.dtype).index_add_(0, g, e)
    num = torch.zeros(n, dtype=s.dtype).index_add_(0, g, e * y)
    ok = num > 0
    if not bool(ok.any()):
        return (s * 0.0).sum()  # no crop with a right candidate: nothing to learn
    return -(torch.log(num[ok] + 1e-30) - torch.log(den[ok])).mean()


def fit_ranker(data: dict[str, np.ndarray], hidden: int = 64, epochs: int = 1000,
               lr: float = 3e-3, weight_decay: float = 1e-3, seed: int = 0,
               meta: dict[str, Any] | None = None) -> Any:
    """A :class:`ledgepose.geometry.ranker.PairRanker` fitted to collected candidates.

    The network is trained *listwise* (full-batch AdamW on :func:`_listwise_loss`): what
    matters is which candidate of a crop wins, and a per-candidate loss (tried first) did
    not beat the hand-made score (validation top-1 73.6 vs 77.8 % on true boxes, 44.0 vs
    44.0 % on detector boxes), while this one did (82.4 / 57.7 % after 1000 epochs, 80.8 /
    56.5 % after 1500; measured without the loose-box crops and the last two features).
    Then :func:`calibrate` turns a crop's top logit and its margin into the probability that
    the top candidate is the ledge."""
    from ledgepose.geometry.ranker import PairRanker

    x = data["features"].astype(np.float64)
    mean, std = x.mean(0), x.std(0) + 1e-6
    xt = torch.tensor((x - mean) / std, dtype=torch.float32)
    yt = torch.tensor(data["label"].astype(np.float32))
    gt = torch.tensor(data["group"].astype(np.int64))
    n_groups = int(gt.max()) + 1
    torch.manual_seed(seed)
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], hidden), torch.nn.ReLU(),
                              torch.nn.Linear(hidden, 1))
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=weight_decay)
    for _ in range(epochs):
        opt.zero_grad()
        loss = _listwise_loss(net(xt)[:, 0], gt, yt, n_groups)
        loss.backward()
        opt.step()
    w1 = net[0].weight.detach().double().numpy().T
    b1 = net[0].bias.detach().double().numpy()
    w2 = net[2].weight.detach().double().numpy()[0]
    b2 = float(net[2].bias.detach()[0])
    ranker = PairRanker(mean, std, w1, b1, w2, b2, meta=meta)
    ranker.calibration = calibrate(ranker, data)
    return ranker


def fit_patch_ranker(data: dict[str, np.ndarray], epochs: int = 6, groups_per_batch: int = 64,
                     lr: float = 2e-3, weight_decay: float = 1e-4, hidden: int = 64,
                     seed: int = 0, val: dict[str, np.ndarray] | None = None,
                     meta: dict[str, Any] | None = None, progress: bool = True) -> Any:
    """A :class:`ledgepose.geometry.ranker.PatchRanker` fitted to candidates collected with
    ``patches`` (:func:`collect`).

    Listwise like :func:`fit_ranker`, but on mini-batches of crops (AdamW, cosine learning
    rate, each patch flipped along the pair at random: the pair has no "along" direction).
    With ``val`` the validation top-1 (all crops) is printed after each epoch."""
    from ledgepose.geometry.ranker import PatchRanker
    from ledgepose.models.pair_ranker import PairPatchNet

    x = data["features"].astype(np.float64)
    mean, std = x.mean(0), x.std(0) + 1e-6
    xt = torch.tensor((x - mean) / std, dtype=torch.float32)
    pt = torch.from_numpy(np.ascontiguousarray(data["patches"]))  # float16, converted per batch
    yt = torch.tensor(data["label"].astype(np.float32))
    group = data["group"].astype(np.int64)
    order = np.argsort(group, kind="stable")
    bounds = np.searchsorted(group[order], np.arange(group.max() + 2))
    n_groups = int(group.max()) + 1
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = PairPatchNet(x.shape[1], tuple(data["patches"].shape[1:]), hidden=hidden)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=weight_decay)
    steps = epochs * int(np.ceil(n_groups / groups_per_batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps,
                                                pct_start=0.05)
    ranker = PatchRanker(net, mean, std, meta=meta)
    t0 = time.time()
    for ep in range(epochs):
        net.train()
        perm = rng.permutation(n_groups)
        total = 0.0
        for b in range(0, n_groups, groups_per_batch):
            gs = perm[b:b + groups_per_batch]
            idx = np.concatenate([order[bounds[g]:bounds[g + 1]] for g in gs])
            local = np.repeat(np.arange(len(gs)), [bounds[g + 1] - bounds[g] for g in gs])
            patches = pt[idx].float()
            flip = torch.from_numpy(rng.random(len(idx)) < 0.5)
            patches[flip] = patches[flip].flip(-1)
            out = net(patches, xt[idx])
            loss = _listwise_loss(out, torch.from_numpy(local), yt[idx], len(gs))
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(gs)
        net.eval()
        msg = f"  epoch {ep + 1}/{epochs}: loss {total / n_groups:.4f}"
        if val is not None:
            msg += f", validation top-1 {100 * top1(_logits(ranker, val), val):.1f} %"
        if progress:
            print(msg + f", {time.time() - t0:.0f} s", flush=True)
    ranker.calibration = calibrate(ranker, data)
    return ranker


def _logits(ranker: Any, data: dict[str, np.ndarray]) -> np.ndarray:
    """The ranker's logits of every collected candidate (in chunks for a patch ranker)."""
    if not getattr(ranker, "needs_patches", False):
        return ranker.logits(data["features"])
    n = len(data["label"])
    return np.concatenate([ranker.logits(data["features"][a:a + 8192],
                                         data["patches"][a:a + 8192].astype(np.float32))
                           for a in range(0, n, 8192)]) if n else np.zeros(0)


def _top_two(logit: np.ndarray, group: np.ndarray, label: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per crop: the top logit, its margin over the second, and whether the top is right."""
    order = np.lexsort((-logit, group))
    g, lg, y = group[order], logit[order], label[order]
    first = np.nonzero(np.concatenate([[True], g[1:] != g[:-1]]))[0]
    nxt = np.minimum(first + 1, len(g) - 1)
    single = (nxt == first) | (g[nxt] != g[first])
    margin = np.where(single, 10.0, lg[first] - lg[nxt])
    return lg[first], margin, y[first].astype(np.float64)


def calibrate(ranker: Any, data: dict[str, np.ndarray]) -> tuple[float, float, float]:
    """``(a, b, c)`` of :meth:`PairRanker.confidence`: a logistic fit (LBFGS) of "the crop's
    top candidate is the ledge" on its logit and its margin over the runner-up."""
    top, margin, right = _top_two(_logits(ranker, data), data["group"], data["label"])
    x = torch.tensor(np.stack([top, margin], 1))
    y = torch.tensor(right)
    w = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w], max_iter=200, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        opt.zero_grad()
        out = torch.nn.functional.binary_cross_entropy_with_logits(x @ w[:2] + w[2], y)
        out.backward()
        return out

    opt.step(closure)
    a, b, c = (float(v) for v in w.detach())
    return a, b, c


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ledgepose train pair-ranker",
                                description="Fit the learned ranking of the pair search's "
                                            "candidates on rendered scenes.")
    p.add_argument("--n", type=int, default=3000, help="training scenes")
    p.add_argument("--seed", type=int, default=500_000, help="first training render seed")
    p.add_argument("--val-n", type=int, default=600, help="validation scenes")
    p.add_argument("--val-seed", type=int, default=600_000, help="first validation seed")
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--epochs", type=int, default=1000)
    p.add_argument("--no-detector", action="store_true",
                   help="true boxes only (no detector boxes)")
    p.add_argument("--with-prior", action="store_true",
                   help="also search each true box with the true angle + N(0, 3 deg) as prior "
                        "(measured: truth-prior bench row 75.2 -> 78.0 %%, but on the bundled "
                        "sample it picked weaker pairs; not the shipped recipe)")
    p.add_argument("--patches", action="store_true",
                   help="train the patch ranker (a small CNN that also reads each candidate's "
                        "strip patch; ledgepose.models.pair_ranker) instead of the perceptron")
    p.add_argument("--patch-epochs", type=int, default=6, help="epochs of the patch ranker")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--workers", type=int, default=1,
                   help="processes collecting scenes (one thread each; same candidates)")
    p.add_argument("--cache", default=None, metavar="F.npz",
                   help="keep the collected candidates here (reused when present)")
    p.add_argument("--out", default=None, help="ranker JSON to write (default: the shipped "
                                               "models/weights/pair_ranker.json)")
    return p


def cli(argv: list[str]) -> int:
    """``ledgepose train pair-ranker [--n N] [--seed S] [--out F.json]``."""
    args = _parser().parse_args(argv)
    torch.set_num_threads(args.threads)
    import cv2

    cv2.setNumThreads(args.threads)
    if args.out and Path(args.out).suffix != (".pt" if args.patches else ".json"):
        print(f"ledgepose train pair-ranker: --out must end in "
              f"{'.pt' if args.patches else '.json'} for this ranker, got {args.out}")
        return 2
    if args.n < 10 or args.val_n < 10:
        print("ledgepose train pair-ranker: --n and --val-n must be at least 10")
        return 2
    if args.workers < 1:
        print(f"ledgepose train pair-ranker: --workers must be at least 1, got {args.workers}")
        return 2
    det: Any = None
    if not args.no_detector and args.workers > 1:
        det = "shipped"  # each worker loads it
    elif not args.no_detector:
        from ledgepose.detector import LedgeDetector

        det = LedgeDetector.from_pretrained(runtime="onnx", threads=args.threads)
    cache = Path(args.cache) if args.cache else None
    key = (f"{args.n}-{args.seed}-{args.val_n}-{args.val_seed}-{int(det is not None)}"
           f"-{int(args.with_prior)}" + ("-p" if args.patches else ""))
    if cache is not None and cache.is_file() and str(np.load(cache)["key"]) == key:
        z = np.load(cache)
        tr = {k[3:]: z[k] for k in z.files if k.startswith("tr_")}
        va = {k[3:]: z[k] for k in z.files if k.startswith("va_")}
    else:
        print(f"collecting candidates of {args.n} training scenes", flush=True)
        tr = collect(args.n, args.seed, det, with_prior=args.with_prior, patches=args.patches,
                     workers=args.workers)
        print(f"collecting candidates of {args.val_n} validation scenes", flush=True)
        va = collect(args.val_n, args.val_seed, det, with_prior=args.with_prior,
                     patches=args.patches, workers=args.workers)
        if cache is not None:
            np.savez(cache, key=key, **{f"tr_{k}": v for k, v in tr.items()},
                     **{f"va_{k}": v for k, v in va.items()})
    meta = {"command": "ledgepose train pair-ranker " + " ".join(argv),
            "train_crops": int(tr["group"].max() + 1), "train_candidates": len(tr["label"])}
    if args.patches:
        ranker = fit_patch_ranker(tr, epochs=args.patch_epochs, hidden=args.hidden, val=va,
                                  meta=meta)
    else:
        ranker = fit_ranker(tr, hidden=args.hidden, epochs=args.epochs, meta=meta)
    rows = {}
    for name, kind in (("true boxes", 0), ("true boxes + angle prior", 3), ("loose boxes", 2),
                       ("detector boxes", 1), ("all", None)):
        if kind is not None and not (va["kind"] == kind).any():
            continue  # crops of this kind were not collected (e.g. without --with-prior)
        rows[name] = {"hand_top1": top1(va["hand"], va, kind),
                      "ranker_top1": top1(_logits(ranker, va), va, kind),
                      "oracle": top1(va["label"].astype(float), va, kind)}
    ranker.meta["validation"] = rows
    print("| crops (validation) | hand-made top-1 | ranker top-1 | right pair among them |")
    print("|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {100 * r['hand_top1']:.1f} % | {100 * r['ranker_top1']:.1f} % | "
              f"{100 * r['oracle']:.1f} % |")
    from ledgepose.geometry.ranker import ship_ranker
    from ledgepose.weights import save_or_ship

    name = "pair_ranker.pt" if args.patches else "pair_ranker.json"
    out = save_or_ship(ranker.save, args.out, name, ship_ranker)
    print(f"wrote {out}")
    print(json.dumps(rows))
    return 0
