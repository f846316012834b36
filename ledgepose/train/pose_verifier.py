"""Training of the pose verifier (:mod:`ledgepose.verifier`).

``ledgepose train pose-verifier [--n N --negatives M --seed S] [--val-n ...] [--members K]
[--patch [--no-wide] [--patch-members P] [--patch-epochs E] [--patch-channels C1,C2,C3]
[--patch-hidden H] [--bf16 auto|on|off]] [--alternatives K] [--workers W]
[--cache F.npz] [--out F]``:

1. renders ``N`` frames with a ledge and ``M`` without (``render_scene(S + i)``, every
   camera preset in turn, ``--presets`` to choose) and the validation frames from
   ``--val-seed``;
2. runs the shipped pipeline (onnxruntime detector, no verifier, no score threshold) on each
   with its true camera and altitude, and keeps the pose of each of the best three
   detections with its features (:func:`ledgepose.verifier.pose_features`) and whether it
   is right (orientation within 2 deg and width within 10 % of the truth; every pose on a
   frame without a ledge is wrong; ``--workers`` processes share the frames, with the same
   result); with ``--alternatives K`` (default 1) also the poses of the pair search's next
   ``K - 1`` pairs of each box, which the pipeline's verifier chooses among
   (``PipelineConfig.pair_alternatives``);
3. fits ``--members`` perceptrons (full-batch Adam on the logistic loss, seeds 0, 1, ...;
   their mean probability is the verifier's); with ``--patch`` also ``--patch-members``
   small CNNs that read each pose's strip patch and its wide patch (``--no-wide``: the
   strip patch alone) beside its features
   (:func:`fit_patch_verifier`; the patches are collected in step 2), whose mean
   probability is combined with the perceptrons' (geometric mean); and picks its
   threshold on the validation frames: the lowest that lets through at most
   ``--max-false`` of the frames without a ledge;
4. prints, on the validation frames, success (a right pose returned) against false poses
   for thresholds on the detector x geometry score and on the verifier, with the pose
   the pipeline returns: the box ranked first by detector x geometry, and of its pairs
   the one scored highest (:func:`frame_picks`).

Use seeds that no benchmark uses (pipeline bench 900000+, tuning 800000+).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

# a pose is right by the pipeline bench's criterion (orientation and width tolerances)
from ledgepose.bench.pipeline import pose_is_right
from ledgepose.train.autocast import BF16_MODES, choose_bf16

__all__ = ["collect", "fit_verifier", "fit_patch_verifier", "frame_picks", "rates_at",
           "choose_threshold", "threshold_for", "cli"]

_MAX_RANK = 3
_CHUNK = 50  # frames per task of collect(workers > 1)
#: Every camera preset, in turn (the verifier's inputs differ between sensors).
PRESETS = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80", "flir-lepton-3.5",
           "flir-boson-640")


def collect(n: int, negatives: int, seed: int, estimator: Any = None,
            presets: tuple[str, ...] = PRESETS, progress: bool = True, workers: int = 1,
            patches: bool = False, detector: str | Path | None = None,
            alternatives: int = 1, contexts: Any = None) -> dict[str, np.ndarray]:
    """Poses of rendered frames (``render_scene(seed + i, preset=presets[i % len(presets)],
    negative=i >= n)``): ``features (R, F)``, ``label (R,)`` (right pose), ``frame (R,)``,
    ``rank (R,)`` (the box's), ``alt (R,)`` (which of the box's pairs: 0 the pair search's
    best, up to ``alternatives - 1``), ``raw (R,)`` (detector x geometry score), with
    ``patches`` also ``patch (R, rows, cols)`` (:func:`ledgepose.verifier.strip_patch`,
    float32; with several ``contexts`` ``(R, C, rows, cols)``, one channel per ``(k, px)``
    context, default the strip patch's alone), and per frame ``positive (n + negatives,)``.

    ``workers > 1`` splits the frames between that many spawned processes (each with its own
    shipped estimator on one thread; ``estimator`` must then be ``None``); the result is the
    same as one process gives, in frame order. ``detector``: a training weights file
    (``best.pt``) whose detections the estimator uses instead of the shipped detector's
    (:func:`candidate_estimator`), to fit a verifier for a detector not shipped yet.
    """
    total = n + negatives
    if workers > 1:
        if estimator is not None:
            raise ValueError("collect: pass estimator=None with workers > 1 (each worker "
                             "loads the shipped estimator)")
        from ledgepose.workers import spawn_map

        # chunks of frames, in order, so that progress comes back as they finish; each
        # worker loads the shipped estimator on one thread
        chunks = [list(range(a, min(a + _CHUNK, total))) for a in range(0, total, _CHUNK)]
        rows, t0 = [], time.time()
        jobs = [(fs, n, seed, None, presets, False, patches, detector, alternatives,
                 contexts) for fs in chunks]
        for k, part in enumerate(spawn_map(_collect_frames, jobs, workers), 1):
            rows += part
            if progress and (k % 5 == 0 or k == len(chunks)):
                print(f"  {chunks[k - 1][-1] + 1}/{total} frames, {len(rows)} poses, "
                      f"{time.time() - t0:.0f} s", flush=True)
    else:
        rows = _collect_frames(range(total), n, seed, estimator, presets, progress, patches,
                               detector, alternatives, contexts)
    if not rows:
        raise ValueError("no poses were collected")
    feats, labels, frames, ranks, alts, raws, strips = zip(*rows, strict=True)
    out = {"features": np.stack(feats), "label": np.array(labels), "frame": np.array(frames),
           "rank": np.array(ranks), "alt": np.array(alts), "raw": np.array(raws),
           "positive": np.arange(total) < n}
    if patches:
        out["patch"] = np.stack(strips).astype(np.float32)
    return out


def candidate_estimator(detector: str | Path | None = None, threads: int = 1,
                        alternatives: int = 1) -> Any:
    """The estimator poses are collected with: the shipped one (onnxruntime, every pose
    returned, no verifier), with the detector of the weights file ``detector`` in place of
    the shipped detector when given (at the shipped detector's thresholds), measuring
    the pair search's best ``alternatives`` pairs of each box."""
    from ledgepose.detector import LedgeDetector
    from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig, default_geometry_config

    est = LedgePoseEstimator.from_pretrained(
        runtime="onnx", config=PipelineConfig(min_score=0.0), verify_poses=False,
        threads=threads,
        geometry_config=replace(default_geometry_config(), alternatives=alternatives))
    if detector is not None:
        est.detector = LedgeDetector.from_weights(detector, runtime="onnx",
                                                  config=replace(est.detector.config,
                                                                 threads=threads))
    return est


def _collect_frames(frames: Any, n: int, seed: int, estimator: Any,
                    presets: tuple[str, ...], progress: bool, patches: bool = False,
                    detector: str | Path | None = None, alternatives: int = 1,
                    contexts: Any = None) -> list[tuple]:
    """``(features, right, frame, rank, alt, raw score, strip patch or None)`` of each pose
    of the frames ``frames`` (``estimator``: one from :func:`candidate_estimator`)."""
    from ledgepose.pipeline import box_poses
    from ledgepose.synth.thermal import render_scene
    from ledgepose.verifier import STRIP_CONTEXT, context_patches, pose_features

    ctx = contexts or [STRIP_CONTEXT]

    if estimator is None:
        estimator = candidate_estimator(detector, threads=1, alternatives=alternatives)
    t0 = time.time()
    rows: list[tuple] = []
    frames = list(frames)
    for done, f in enumerate(frames, 1):
        sc = render_scene(seed + f, preset=presets[f % len(presets)], negative=f >= n)
        _, dbg = estimator(sc.frame, camera=sc.camera, altitude_m=sc.altitude_m, all=True,
                           return_debug=True)
        for r, (det, pose, g) in enumerate(zip(dbg.refined, dbg.poses, dbg.geometry,
                                               strict=False)):
            if r >= _MAX_RANK:
                break
            if pose is None:
                continue
            for a, (p, pair, edges, fit_sigmas) in enumerate(box_poses(pose, det, g)):
                x = pose_features(det, p, pair, g["width_range_px"], r, sc.frame.shape,
                                  fit_sigmas)
                if x is None:
                    continue
                right = sc.ledge is not None and pose_is_right(
                    p.orientation_deg, p.width_m, sc.ledge.orientation_deg, sc.ledge.width_m)
                strip = context_patches(sc.frame, edges, (sc.camera.cx, sc.camera.cy),
                                        ctx) if patches else None
                rows.append((x, right, f, r, a, float(p.score), strip))
        if progress and done % 250 == 0:
            print(f"  {done}/{len(frames)} frames, {len(rows)} poses, {time.time() - t0:.0f} s",
                  flush=True)
    return rows


def fit_verifier(data: dict[str, np.ndarray], hidden: int = 16, epochs: int = 1500,
                 lr: float = 1e-2, weight_decay: float = 1e-3, seed: int = 0,
                 meta: dict[str, Any] | None = None, members: int = 1) -> Any:
    """A :class:`ledgepose.verifier.PoseVerifier` fitted to collected poses: ``members``
    networks (seeds ``seed``, ``seed + 1``, ...), each by full-batch Adam on the logistic
    loss; the threshold stays 0.5 until :func:`choose_threshold`."""
    from ledgepose.verifier import PoseVerifier

    if not (isinstance(members, int) and members >= 1):
        raise ValueError(f"members must be an integer >= 1, got {members!r}")
    x = data["features"].astype(np.float64)
    mean, std = x.mean(0), x.std(0) + 1e-9
    xt = torch.tensor((x - mean) / std)
    yt = torch.tensor(data["label"].astype(np.float64))
    nets = []
    for m in range(members):
        torch.manual_seed(seed + m)
        net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], hidden), torch.nn.ReLU(),
                                  torch.nn.Linear(hidden, 1)).double()
        opt = torch.optim.Adam(net.parameters(), lr, weight_decay=weight_decay)
        for _ in range(epochs):
            opt.zero_grad()
            loss = torch.nn.functional.binary_cross_entropy_with_logits(net(xt)[:, 0], yt)
            loss.backward()
            opt.step()
        nets.append([t.detach().numpy() for t in (net[0].weight.T, net[0].bias,
                                                  net[2].weight[0], net[2].bias[0])])
    w1, b1, w2, b2 = (np.stack(a) for a in zip(*nets, strict=True))
    return PoseVerifier(mean, std, w1, b1, w2, b2, meta=meta)


def fit_patch_verifier(data: dict[str, np.ndarray], members: int = 3, epochs: int = 30,
                       lr: float = 2e-3, weight_decay: float = 1e-3, batch: int = 256,
                       seed: int = 0, workers: int = 1, meta: dict[str, Any] | None = None,
                       progress: bool = True, companion: Any = None,
                       contexts: Any = None, channels: tuple[int, int, int] = (16, 32, 64),
                       hidden: int = 64, bf16: str | bool = "auto") -> Any:
    """A :class:`ledgepose.verifier.PatchPoseVerifier` fitted to collected poses with
    patches (``collect(..., patches=True)``): ``members`` networks (seeds ``seed``, ``seed +
    1``, ...), each by AdamW with a one-cycle schedule (peak ``lr``) on the logistic loss
    for ``epochs`` passes, the patches flipped along the edges at random; ``workers``
    spawned processes fit members side by side (the same networks as one process);
    ``companion`` (a feature verifier, :func:`fit_verifier`) is combined with them (see
    :class:`ledgepose.verifier.PatchPoseVerifier`). ``contexts``: the strip contexts the
    patches were collected at (one channel each; default the strip patch's alone).
    ``channels`` / ``hidden``: each network's convolution and fully connected widths
    (:class:`ledgepose.models.pose_verifier.PoseVerifierNet`; the shipped 16, 32, 64 and
    64). The patches run channels-last (1.2-1.7x faster a step than contiguous on one core
    here, the same arithmetic); ``bf16``: bfloat16 autocast of the forward passes,
    ``"auto"`` (timed on one batch, :func:`ledgepose.train.autocast.choose_bf16`; 1.6-2x
    faster again with AMX), ``"on"`` or ``"off"``. The threshold stays 0.5 until
    :func:`choose_threshold`."""
    from ledgepose.models.pose_verifier import PoseVerifierNet
    from ledgepose.verifier import STRIP_CONTEXT, PatchPoseVerifier

    if not (isinstance(members, int) and members >= 1):
        raise ValueError(f"members must be an integer >= 1, got {members!r}")
    if "patch" not in data:
        raise ValueError("fit_patch_verifier needs poses collected with patches=True")
    contexts = list(contexts or [STRIP_CONTEXT])
    chans = 1 if data["patch"].ndim == 3 else data["patch"].shape[1]
    if chans != len(contexts):
        raise ValueError(f"the patches have {chans} channel(s) but {len(contexts)} "
                         f"context(s) were given")
    x = data["features"].astype(np.float64)
    mean, std = x.mean(0), x.std(0) + 1e-9
    channels = tuple(int(c) for c in channels)
    if len(channels) != 3 or min(channels) < 1 or int(hidden) < 1:
        raise ValueError(f"channels must be three positive widths and hidden positive, got "
                         f"{channels} and {hidden}")
    probe = PoseVerifierNet(x.shape[1], channels, int(hidden), in_channels=chans
                            ).to(memory_format=torch.channels_last)
    use_bf16, _ = choose_bf16(bf16, probe, (min(batch, len(x)), chans,
                                            *data["patch"].shape[-2:]),
                              extra=(torch.zeros(min(batch, len(x)), x.shape[1]),),
                              log=print if progress else lambda _m: None)
    jobs = [(x, data["patch"], data["label"], mean, std, epochs, lr, weight_decay, batch,
             seed + m, progress and workers <= 1, channels, int(hidden), use_bf16)
            for m in range(members)]
    if workers > 1:
        from ledgepose.workers import spawn_map

        states = list(spawn_map(_fit_patch_member, jobs, workers))
    else:
        states = [_fit_patch_member(*job) for job in jobs]
    nets = []
    for cfg, sd in states:
        net = PoseVerifierNet.from_config(cfg)
        net.load_state_dict(sd)
        nets.append(net)
    return PatchPoseVerifier(nets, mean, std, meta=meta, companion=companion,
                             contexts=contexts)


def _fit_patch_member(x: np.ndarray, patch: np.ndarray, label: np.ndarray, mean: np.ndarray,
                      std: np.ndarray, epochs: int, lr: float, weight_decay: float,
                      batch: int, seed: int, progress: bool,
                      channels: tuple[int, int, int] = (16, 32, 64), hidden: int = 64,
                      bf16: bool = False) -> tuple[dict, dict]:
    """One network of :func:`fit_patch_verifier`: ``(config, state_dict)``."""
    from ledgepose.models.pose_verifier import PoseVerifierNet
    from ledgepose.verifier import standardize_patches

    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    feats = torch.tensor((x - mean) / std, dtype=torch.float32)
    pt = torch.from_numpy(standardize_patches(patch))
    y = torch.tensor(np.asarray(label, np.float32))
    net = PoseVerifierNet(feats.shape[1], channels, hidden, in_channels=pt.shape[1]
                          ).to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(net.parameters(), lr, weight_decay=weight_decay)  # lr: OneCycle's
    per_epoch = (len(y) + batch - 1) // batch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=epochs * per_epoch)
    t0 = time.time()
    for ep in range(epochs):
        net.train()
        perm = torch.randperm(len(y), generator=g)
        for b in range(0, len(y), batch):
            idx = perm[b:b + batch]
            p = pt[idx]
            flip = torch.rand(len(idx), generator=g) < 0.5   # along the edges: same pose
            p = torch.where(flip[:, None, None, None], p.flip(3), p)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                logit = net(p.contiguous(memory_format=torch.channels_last), feats[idx])
            loss = torch.nn.functional.binary_cross_entropy_with_logits(logit.float(), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
        if progress and ((ep + 1) % 10 == 0 or ep + 1 == epochs):
            print(f"  network seed {seed}: epoch {ep + 1}/{epochs}, loss {loss.item():.3f}, "
                  f"{time.time() - t0:.0f} s", flush=True)
    net.eval()
    return net.config, {k: v.detach().clone() for k, v in net.state_dict().items()}


def frame_picks(score: np.ndarray, data: dict[str, np.ndarray]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame the pose the pipeline returns: of the box whose pose (the pair search's
    best, ``alt`` 0) has the best detector x geometry score, the pair that ``score`` rates
    highest (the first of ties; data without ``alt``: one pose per box). ``(score of it, it
    is right, frame has a ledge)``; frames without a pose score -inf."""
    n_frames = len(data["positive"])
    rows = len(data["frame"])
    alt = data["alt"] if "alt" in data else np.zeros(rows, int)
    # the box a row belongs to (without alternatives every row is a box of its own)
    group = data["rank"] if "alt" in data else np.arange(rows)
    best_raw = np.full(n_frames, -np.inf)
    box = np.full(n_frames, -1)
    for k in np.nonzero(alt == 0)[0]:
        f = int(data["frame"][k])
        if data["raw"][k] > best_raw[f]:
            best_raw[f], box[f] = data["raw"][k], group[k]
    pick_s = np.full(n_frames, -np.inf)
    pick_y = np.zeros(n_frames, bool)
    for k in range(rows):
        f = int(data["frame"][k])
        if group[k] == box[f] and score[k] > pick_s[f]:
            pick_s[f], pick_y[f] = score[k], data["label"][k]
    return pick_s, pick_y, data["positive"]


def rates_at(score: np.ndarray, data: dict[str, np.ndarray], threshold: float
             ) -> tuple[float, float]:
    """``(success, false)``: the fraction of ledge frames whose returned pose is right and
    scores >= ``threshold``, and of frames without a ledge that return a pose."""
    s, y, pos = frame_picks(score, data)
    keep = s >= threshold
    return float((keep & y & pos).sum() / max(pos.sum(), 1)), \
        float((keep & ~pos).sum() / max((~pos).sum(), 1))


def choose_threshold(score: np.ndarray, data: dict[str, np.ndarray], max_false: float
                     ) -> float:
    """The lowest threshold that lets through at most ``max_false`` of the frames without
    a ledge (:func:`threshold_for` of their picked scores)."""
    s, _, pos = frame_picks(score, data)
    return threshold_for(s[~pos], max_false)


def threshold_for(negative_scores: np.ndarray, max_false: float) -> float:
    """The lowest threshold that lets through at most ``max_false`` of frames without a ledge
    whose returned poses score ``negative_scores`` (``-inf``: no pose): just above the score
    of the first one it must stop; at most 1; 0 when none needs stopping."""
    neg = np.sort(np.asarray(negative_scores, np.float64))[::-1]
    k = int(math.floor(max_false * len(neg) + 1e-9))
    if k >= len(neg) or not np.isfinite(neg[k]):
        return 0.0
    return float(min(np.nextafter(neg[k], np.inf), 1.0))  # a probability of 1 cannot be stopped


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ledgepose train pose-verifier",
                                description="Fit the pose verifier on rendered frames.")
    p.add_argument("--n", type=int, default=2000, help="training frames with a ledge")
    p.add_argument("--negatives", type=int, default=4000, help="training frames without one")
    p.add_argument("--seed", type=int, default=810_000, help="first training render seed")
    p.add_argument("--val-n", type=int, default=500)
    p.add_argument("--val-negatives", type=int, default=2000)
    p.add_argument("--val-seed", type=int, default=820_000)
    p.add_argument("--hidden", type=int, default=16)
    p.add_argument("--epochs", type=int, default=1500)
    p.add_argument("--members", type=int, default=5,
                   help="networks averaged (training seeds 0, 1, ...); 1: a single network")
    p.add_argument("--patch", action="store_true",
                   help="fit the patch verifier (a .pt file): small CNNs that read each pose's "
                        "strip patch and features, combined with the --members perceptrons; "
                        "without it, the perceptrons alone (JSON)")
    p.add_argument("--patch-epochs", type=int, default=30,
                   help="passes over the poses for each patch network")
    p.add_argument("--patch-members", type=int, default=4,
                   help="patch networks averaged; the --members perceptrons are combined "
                        "with them (geometric mean of the two probabilities)")
    p.add_argument("--patch-channels", default="16,32,64", metavar="C1,C2,C3",
                   help="widths of each patch network's three convolutions")
    p.add_argument("--patch-hidden", type=int, default=64,
                   help="width of each patch network's fully connected layer")
    p.add_argument("--bf16", choices=BF16_MODES, default="auto",
                   help="bfloat16 autocast while fitting the patch networks: auto (timed on one "
                        "batch at the start; 1.6-2x faster a step with AMX), on or off")
    p.add_argument("--wide", action=argparse.BooleanOptionalAction, default=None,
                   help="with --patch (on by default there, as shipped): the networks also "
                        "read each pose's wide patch (6 w + 24 px of context beyond each "
                        "edge, against the strip patch's 2 w + 8) as a second channel; "
                        "--no-wide: the strip patch alone")
    p.add_argument("--presets", default=",".join(PRESETS),
                   help="camera presets the frames cycle through (default: all five)")
    p.add_argument("--max-false", type=float, default=0.02,
                   help="false poses (share of frames without a ledge) the threshold allows")
    p.add_argument("--alternatives", type=int, default=1, metavar="K",
                   help="also collect the poses of the pair search's next K - 1 pairs of each "
                        "box, which the pipeline's verifier chooses among "
                        "(PipelineConfig.pair_alternatives; default 1: the best pair only)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--workers", type=int, default=1,
                   help="processes rendering and running the pipeline (one thread each)")
    p.add_argument("--detector", default=None, metavar="BEST.PT",
                   help="collect the poses with this detector (a `train ledge` weights file) "
                        "instead of the shipped one; needs --out (not shipped)")
    p.add_argument("--cache", default=None, metavar="F.npz",
                   help="keep the collected poses here (reused when present)")
    p.add_argument("--out", default=None,
                   help="verifier file to write: .json, or with --patch any other suffix "
                        "(default: ship it into models/weights and the manifest)")
    return p


def poses_source(detector_sha256: str | None = None) -> str:
    """A fingerprint of what the poses are collected with: the shipped models the
    estimator loads (their manifest entries, the verifier's aside: it does not score them),
    the geometry and pipeline settings of :func:`candidate_estimator`, and the detector
    file's sha256 when one replaces the shipped detector. Two caches with the same
    fingerprint hold the same poses."""
    import hashlib

    from ledgepose.pipeline import PipelineConfig, default_geometry_config
    from ledgepose.verifier import FEATURES
    from ledgepose.weights import read_manifest, weights_dir

    manifest = read_manifest(weights_dir() / "manifest.json", "weights")
    manifest.pop("pose_verifier", None)
    text = json.dumps({"manifest": manifest, "features": list(FEATURES),
                       "geometry": repr(default_geometry_config()),
                       "pipeline": repr(PipelineConfig(min_score=0.0)),
                       "detector": detector_sha256}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _collect_cached(args: argparse.Namespace, detector_sha256: str | None = None
                    ) -> tuple[dict[str, np.ndarray], ...]:
    key = (f"{args.n}-{args.negatives}-{args.seed}-{args.val_n}-{args.val_negatives}-"
           f"{args.val_seed}-{args.presets}" + ("-patch" if args.patch else "")
           + ("-wide" if args.wide else "")
           + (f"-alt{args.alternatives}" if args.alternatives > 1 else "")
           + "-source-" + poses_source(detector_sha256))
    cache = Path(args.cache) if args.cache else None
    if cache is not None and cache.is_file():
        with np.load(cache) as z:
            if str(z["key"]) == key:
                return ({k[3:]: z[k] for k in z.files if k.startswith("tr_")},
                        {k[3:]: z[k] for k in z.files if k.startswith("va_")})
        print(f"--cache {cache}: it holds the poses of other frames, models or settings; "
              f"collecting again (it will be overwritten)", flush=True)
    est = candidate_estimator(args.detector, args.threads, args.alternatives) \
        if args.workers <= 1 else None
    det = None if est is not None else args.detector  # the workers load it themselves
    print(f"collecting poses of {args.n} + {args.negatives} training frames", flush=True)
    presets = tuple(args.presets.split(","))
    ctx = _contexts(args)
    tr = collect(args.n, args.negatives, args.seed, est, presets, workers=args.workers,
                 patches=args.patch, detector=det, alternatives=args.alternatives,
                 contexts=ctx)
    print(f"collecting poses of {args.val_n} + {args.val_negatives} validation frames",
          flush=True)
    va = collect(args.val_n, args.val_negatives, args.val_seed, est, presets,
                 workers=args.workers, patches=args.patch, detector=det,
                 alternatives=args.alternatives, contexts=ctx)
    if cache is not None:
        np.savez(cache, key=key, **{f"tr_{k}": v for k, v in tr.items()},
                 **{f"va_{k}": v for k, v in va.items()})
    return tr, va


def _contexts(args: argparse.Namespace) -> list[tuple[float, float]]:
    from ledgepose.verifier import STRIP_CONTEXT, WIDE_CONTEXT

    return [STRIP_CONTEXT, WIDE_CONTEXT] if args.wide else [STRIP_CONTEXT]


def cli(argv: list[str]) -> int:
    """``ledgepose train pose-verifier [--n N] [--negatives M] [--out F.json]``."""
    args = _parser().parse_args(argv)
    if args.n < 10 or args.negatives < 10 or args.val_n < 10 or args.val_negatives < 10:
        print("ledgepose train pose-verifier: --n, --negatives, --val-n and --val-negatives "
              "must be at least 10")
        return 2
    from ledgepose.camera import Camera

    unknown = [p for p in args.presets.split(",") if p not in Camera.presets()]
    if unknown or not args.presets:
        print(f"ledgepose train pose-verifier: unknown camera presets {unknown}; known: "
              f"{Camera.presets()}")
        return 2
    if args.workers < 1:
        print(f"ledgepose train pose-verifier: --workers must be at least 1, got {args.workers}")
        return 2
    if args.alternatives < 1:
        print(f"ledgepose train pose-verifier: --alternatives must be at least 1, got "
              f"{args.alternatives}")
        return 2
    if args.members < 1:
        print(f"ledgepose train pose-verifier: --members must be at least 1, got {args.members}")
        return 2
    if args.patch and (args.patch_epochs < 1 or args.patch_members < 1):
        print(f"ledgepose train pose-verifier: --patch-epochs and --patch-members must be at "
              f"least 1, got {args.patch_epochs} and {args.patch_members}")
        return 2
    try:
        args.patch_channels = tuple(int(c) for c in args.patch_channels.split(","))
    except ValueError:
        args.patch_channels = ()
    if len(args.patch_channels) != 3 or min(args.patch_channels) < 1 or args.patch_hidden < 1:
        print(f"ledgepose train pose-verifier: --patch-channels must be three positive "
              f"integers such as 16,32,64 and --patch-hidden positive, got "
              f"{','.join(map(str, args.patch_channels)) or 'not three integers'} and "
              f"{args.patch_hidden}")
        return 2
    if args.wide is not None and not args.patch:
        print("ledgepose train pose-verifier: --wide / --no-wide need --patch (the wide patch "
              "is read by the patch networks)")
        return 2
    args.wide = bool(args.patch if args.wide is None else args.wide)
    if args.out and (Path(args.out).suffix == ".json") == args.patch:
        print(f"ledgepose train pose-verifier: --out {args.out}: the patch verifier is a torch "
              f"file (not .json), the feature verifier a .json file")
        return 2
    if args.detector and not args.out:
        print("ledgepose train pose-verifier: --detector needs --out: a verifier fitted to an "
              "unshipped detector's poses is not shipped beside the shipped detector")
        return 2
    if args.detector and not Path(args.detector).is_file():
        print(f"ledgepose train pose-verifier: --detector {args.detector}: no such file")
        return 2
    if not 0.0 <= args.max_false < 1.0:
        print(f"ledgepose train pose-verifier: --max-false must lie in [0, 1), got "
              f"{args.max_false}")
        return 2
    torch.set_num_threads(args.threads)
    import cv2

    cv2.setNumThreads(args.threads)
    detector_sha = None
    if args.detector:
        from ledgepose.weights import sha256_file

        detector_sha = sha256_file(args.detector)
    tr, va = _collect_cached(args, detector_sha)
    meta = {"command": "ledgepose train pose-verifier " + " ".join(argv),
            "train_poses": len(tr["label"]), "train_right": int(tr["label"].sum()),
            "members": args.members, "alternatives": args.alternatives}
    if detector_sha:
        meta["detector_sha256"] = detector_sha
    ver = fit_verifier(tr, hidden=args.hidden, epochs=args.epochs, meta=meta,
                       members=args.members)
    if args.patch:
        print(f"fitting {args.patch_members} patch networks on {len(tr['label'])} poses",
              flush=True)
        meta["patch_members"] = args.patch_members
        ver = fit_patch_verifier(tr, members=args.patch_members, epochs=args.patch_epochs,
                                 workers=args.workers, meta=meta, companion=ver,
                                 contexts=_contexts(args), channels=args.patch_channels,
                                 hidden=args.patch_hidden, bf16=args.bf16)
        v_score = ver(va["features"], va["patch"])
    else:
        v_score = ver(va["features"])
    v_raw = va["raw"]
    ver.threshold = choose_threshold(v_score, va, args.max_false)
    rows = []
    for fp in (0.02, 0.05, 0.10, 0.20):
        t_raw, t_ver = choose_threshold(v_raw, va, fp), choose_threshold(v_score, va, fp)
        rows.append({"max_false": fp, "raw_threshold": t_raw,
                     "raw": rates_at(v_raw, va, t_raw), "verifier_threshold": t_ver,
                     "verifier": rates_at(v_score, va, t_ver)})
    ver.meta["validation"] = {"frames": [int(va["positive"].sum()),
                                         int((~va["positive"]).sum())], "rows": rows,
                              "threshold": ver.threshold, "max_false": args.max_false}
    print("| false poses allowed | det x geo: success / false | verifier: success / false |")
    print("|---|---|---|")
    for r in rows:
        print(f"| <= {100 * r['max_false']:.0f} % | {100 * r['raw'][0]:.1f} / "
              f"{100 * r['raw'][1]:.1f} % | {100 * r['verifier'][0]:.1f} / "
              f"{100 * r['verifier'][1]:.1f} % |")
    print(f"threshold (<= {100 * args.max_false:.0f} % false poses): {ver.threshold:.4g}")
    from ledgepose.verifier import ship_verifier
    from ledgepose.weights import save_or_ship

    out = save_or_ship(ver.save, args.out,
                       "pose_verifier.pt" if args.patch else "pose_verifier.json", ship_verifier)
    print(f"wrote {out}")
    print(json.dumps(ver.meta["validation"]))
    return 0
