"""Choosing the landmark refiner's two thresholds on validation scenes
(``ledgepose train landmark-thresholds``).

The detector accepts a frame's first look when the refiner's class probability reaches
``refiner_threshold`` and, failing that, its best tile look at ``tile_threshold`` (with the
shipped ``fallback_proposals = 1``). Both answers are recorded once per frame, at threshold 0
(any class but ``reject``), so every pair of thresholds is then scored offline, exactly as the
detector would combine them (:func:`threshold_grid`; the test compares it with the detector).

The rule (:func:`select_thresholds`): the most accurate pair that accepts none of the
validation negatives (fake and empty scenes) and whose lower neighbour on the grid (both
thresholds ``margin`` lower) accepts none either, so the choice does not sit right above one
negative's probability. Validation only: never the bench's seed.
"""
from __future__ import annotations

import argparse
import copy
import json
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ledgepose.types import LANDMARK_CLASSES

__all__ = ["GRID", "candidate_detector", "load_scenes", "refiner_outcomes", "threshold_grid",
           "select_thresholds", "cli"]

GRID = tuple(round(0.5 + 0.05 * i, 2) for i in range(10))  # 0.50 .. 0.95


def load_scenes(source: str | Path, frames: bool = True
                ) -> tuple[list[dict[str, Any]], list[np.ndarray] | None]:
    """Rows (``file``, ``label``, ``box``) and RGB frames of one validation source: a
    ``ledgepose synth landmarks`` folder, or ``levels:SEED``, the landmark bench's scene mix
    (:func:`ledgepose.bench.landmarks.make_scenes`: 60 boards per brightness 10..90, 100 fakes,
    100 empty scenes) at another seed than the bench's. ``frames=False``: a folder's frames
    are not read (``None``; rendered sources always come with theirs)."""
    from ledgepose.train.landmark_refiner import _read_rgb, read_truth

    text = str(source)
    if text.startswith("levels:"):
        from ledgepose.bench.landmarks import make_scenes

        seed = int(text.split(":", 1)[1])
        frames, truths = make_scenes(60, 100, seed, 100)
        rows = [{"file": f"{text}/{i}",
                 "label": LANDMARK_CLASSES.index(t.kind) if t.kind in LANDMARK_CLASSES else -1,
                 "box": list(t.box) if t.kind in LANDMARK_CLASSES else None}
                for i, t in enumerate(truths)]
        return rows, frames
    rows = read_truth(source)
    return rows, [_read_rgb(source, row) for row in rows] if frames else None


def refiner_outcomes(detector: Any, sources: Sequence[str | Path], batch_size: int = 32,
                     log=print) -> list[dict[str, Any]]:
    """Per frame: the first look's answer and the tile look's answer, each
    ``[probability, right, label]`` or ``None``.

    Args:
        detector: a :class:`ledgepose.LandmarkDetector` with a refiner and tiles (its own
            thresholds are not used: both looks are recorded at 0, on shallow copies).
        sources: see :func:`load_scenes`.

    Returns:
        dicts with ``set``, ``file``, ``label`` (-1: no board), ``first``, ``tile``; "right"
        is the label and IoU >= 0.5 with the truth.
    """
    from ledgepose.landmarks import is_right
    from ledgepose.train.landmark_refiner import _read_rgb

    if detector.refiner is None or not detector.tile_fraction:
        raise ValueError("the detector has no tile look (no refiner, or tile_fraction 0)")
    if detector.fallback_proposals > 1:  # its extra chances depend on the threshold itself
        raise ValueError(f"fallback_proposals {detector.fallback_proposals} cannot be scored "
                         f"offline; the grid needs fallback_proposals = 1 (the shipped one)")
    tiles = copy.copy(detector)  # the sessions and networks are shared, not rebuilt
    tiles.refiner_threshold = tiles.tile_threshold = 0.0
    first = copy.copy(tiles)
    first.tile_fraction = 0.0  # the first look alone
    out = []
    t0 = time.time()
    for source in sources:
        rows, frames = load_scenes(source, frames=False)
        for s in range(0, len(rows), batch_size):
            chunk = rows[s:s + batch_size]
            # a folder is read a batch at a time
            fr = frames[s:s + batch_size] if frames is not None else \
                [_read_rgb(source, row) for row in chunk]
            looks: list[Any] = [None] * len(fr)
            tiles._tiles(looks, fr, {})  # the tile look alone, as if the first found nothing
            for row, a, b in zip(chunk, first.batch(fr), looks, strict=True):
                def answer(found, row=row):
                    if found is None:
                        return None
                    ok = is_right(found.label, found.box, row["label"], row["box"])
                    return [float(found.score), bool(ok), found.label]
                out.append({"set": str(source), "file": row["file"], "label": row["label"],
                            "first": answer(a), "tile": answer(b)})
        log(f"  {source}: {len(rows)} scenes, {time.time() - t0:.0f} s")
    return out


def threshold_grid(outcomes: Sequence[dict[str, Any]], refiner_values: Sequence[float] = GRID,
                   tile_values: Sequence[float] = GRID) -> list[dict[str, Any]]:
    """Accuracy on the boards and negatives accepted for every (refiner, tile) pair."""
    n_lm = sum(r["label"] >= 0 for r in outcomes)
    rows = []
    for rt in refiner_values:
        for tt in tile_values:
            ok = accepted = 0
            for r in outcomes:
                f, t = r["first"], r["tile"]
                pick = f if f is not None and f[0] >= rt else None
                if pick is None and t is not None and t[0] >= tt:
                    pick = t
                if pick is None:
                    continue
                if r["label"] >= 0:
                    ok += bool(pick[1])
                else:
                    accepted += 1
            rows.append({"refiner": float(rt), "tile": float(tt), "right": ok,
                         "accuracy": ok / max(n_lm, 1), "neg_accepted": accepted,
                         "n_lm": n_lm, "n_neg": len(outcomes) - n_lm})
    return rows


def select_thresholds(grid: Sequence[dict[str, Any]], margin: float = 0.05
                      ) -> dict[str, Any] | None:
    """The rule (module docstring): ties go to the lower thresholds; ``None`` when no pair
    qualifies."""
    at = {(round(g["refiner"], 4), round(g["tile"], 4)): g for g in grid}
    ok = []
    for (r, t), g in at.items():
        lower = at.get((round(r - margin, 4), round(t - margin, 4)))
        if g["neg_accepted"] == 0 and lower is not None and lower["neg_accepted"] == 0:
            ok.append(g)
    return max(ok, key=lambda g: (g["right"], -g["refiner"] - g["tile"])) if ok else None


def _candidate_manifest(refiner: str | Path | None, network: str | Path | None = None) -> Path:
    """A temporary copy of the shipped manifest whose refiner is ``refiner`` and whose network
    is ``network`` (checkpoints; ``None``: the shipped one), every setting kept."""
    from ledgepose.landmarks import read_manifest, weights_dir, write_shipped
    from ledgepose.train.landmark_refiner import ship_refiner
    from ledgepose.weights import write_manifest

    for what, path in (("refiner", refiner), ("network", network)):
        if path is not None and not Path(path).is_file():
            raise ValueError(f"no {what} checkpoint at {path}")
    tmp = Path(tempfile.mkdtemp(prefix="ledgepose-thresholds-"))
    man = tmp / "landmarks_manifest.json"
    what, path = "network", network
    try:
        data = read_manifest()
        entry = data["models"][data["default"]]
        if network is None:
            shutil.copy(weights_dir() / entry["file"], tmp / entry["file"])
        else:  # the shipped refiner file is found among the shipped weights
            entry.update(write_shipped(network, tmp / entry["file"])[1])
        write_manifest(man, data)
        if refiner is not None:
            what, path = "refiner", refiner
            sub = entry["refiner"]
            ship_refiner(refiner, tmp / "candidate_refiner.pt", manifest=man,
                         score_threshold=sub["score_threshold"],
                         proposal_threshold=sub["proposal_threshold"], passes=sub["passes"],
                         fallback_proposals=sub["fallback_proposals"], tiles=sub["tiles"])
    except Exception as exc:  # a foreign or corrupt checkpoint: leave nothing behind
        shutil.rmtree(tmp, ignore_errors=True)
        raise ValueError(f"could not use {path} as a {what} checkpoint: {exc}") from None
    return man


def candidate_detector(refiner: str | Path | None = None, threads: int = 2,
                       network: str | Path | None = None, **kwargs: Any) -> Any:
    """The shipped detector on onnxruntime with ``refiner`` (a training checkpoint or a
    shipped refiner file) in place of the shipped refiner and ``network`` (a ``ledgepose train
    landmarks`` checkpoint or shipped file) in place of the shipped network (``None``: the
    shipped one), every other setting (proposal threshold, passes, tiles, thresholds)
    shipped; ``kwargs`` go to :meth:`ledgepose.LandmarkDetector.from_pretrained` (e.g.
    ``refine=False``). With neither, the shipped detector itself (no temporary copy).

    Raises:
        ValueError: no such file, or not a checkpoint of that kind (no temporary files are
            left).
    """
    from ledgepose.landmarks import LandmarkDetector

    if refiner is None and network is None:
        return LandmarkDetector.from_pretrained(runtime="onnx", threads=threads, **kwargs)
    manifest = _candidate_manifest(refiner, network)
    try:
        return LandmarkDetector.from_pretrained(runtime="onnx", threads=threads,
                                                manifest=manifest, **kwargs)
    except (TypeError, KeyError, RuntimeError) as exc:  # e.g. a refiner given as the network
        raise ValueError(f"could not use {network} as the network: "
                         f"{type(exc).__name__}: {exc}") from None
    finally:  # the weights are in memory now: drop the temporary copy
        shutil.rmtree(manifest.parent, ignore_errors=True)


def cli(argv: list[str]) -> int:
    """``ledgepose train landmark-thresholds --val DIR|levels:SEED ... [--refiner CKPT]
    [--network CKPT]``."""

    p = argparse.ArgumentParser(prog="ledgepose train landmark-thresholds",
                                description="Choose the refiner and tile thresholds on "
                                            "validation scenes.")
    p.add_argument("--val", nargs="+", required=True,
                   help="ledgepose synth landmarks folders, or levels:SEED (the bench's mix)")
    p.add_argument("--refiner", default=None,
                   help="a refiner checkpoint to judge (default: the shipped refiner)")
    p.add_argument("--network", default=None,
                   help="a network checkpoint (ledgepose train landmarks) to judge with it "
                        "(default: the shipped network)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--json", default=None, help="write the grid and every outcome here")
    args = p.parse_args(argv)
    try:
        from ledgepose.bench.landmarks import BENCH_SEEDS

        for v in args.val:
            if v.startswith("levels:") and int(v[7:]) in BENCH_SEEDS:
                raise ValueError(f"{v} is one of the bench's own seeds {BENCH_SEEDS}; choose "
                                 "on another")
        det = candidate_detector(args.refiner, args.threads, args.network)
        res = refiner_outcomes(det, args.val, log=lambda s: print(s, flush=True))
    except (ValueError, FileNotFoundError) as exc:
        print(f"ledgepose train landmark-thresholds: {exc}")
        return 1
    grid = threshold_grid(res)
    best = select_thresholds(grid)
    n_lm = grid[0]["n_lm"]
    print(f"{len(res)} frames: {n_lm} boards, {len(res) - n_lm} negatives")
    print("| refiner \\ tile | " + " | ".join(f"{t:.2f}" for t in GRID) + " |")
    print("|---" * (len(GRID) + 1) + "|")
    for r in GRID:
        cells = [g for g in grid if g["refiner"] == r]
        print(f"| {r:.2f} | " + " | ".join(f"{100 * g['accuracy']:.2f} % ({g['neg_accepted']})"
                                           for g in cells) + " |")
    print("chosen: " + (json.dumps(best) if best else "none (every pair accepts a negative "
                                                       "or has a neighbour that does)"))
    if args.json:
        Path(args.json).write_text(json.dumps({"refiner": args.refiner,
                                               "network": args.network, "val": args.val,
                                               "grid": grid, "chosen": best,
                                               "outcomes": res}))
    return 0 if best else 1
