"""A learned ranking of the pair search's candidates (beyond the paper).

The hand-made score of :mod:`ledgepose.geometry.search` (a product of factors) puts the right
pair first less often than it has it: measured with the shipped detector's boxes on 142
rendered 382 x 288 frames (seeds 800000..800149), the right pair (orientation < 2 deg, width
< 10 %) was among the scored candidates in 88 % of the crops but ranked first in 53 %. A
small network that reads the same evidence -- every factor, plus where each candidate stands
among the others of its crop (its rank, its score and contrast relative to the best, whether
it is the widest) -- gives each candidate the probability that it is the ledge. The search
then takes the candidate with the highest ranking logit (trained listwise: the candidates of
a crop compete in a softmax). The chosen pair keeps its hand-made score as its score: as a
threshold against false poses it worked better than the ranker's own calibrated confidence
(:meth:`PairRanker.confidence`, kept in the pair's terms as ``ranker_confidence``). Measured
with ``ledgepose bench pipeline --n 150 --negatives 50 --seed 800000`` (tuning seeds), success
at <= 5 % false poses: 40.7 % with the hand-made score of the ranker's pick, 18.0 % with the
confidence, 26.7 % without the ranker; at <= 20 %: 49.3, 42.0 and 49.3 % (previous
detector). With the shipped detector the bench's 300 + 100 frames give 50.0 % success and 13 %
false poses, against 41.3 % and 20 % before the ranker and the detector's third stage.

Known weakness: it learned the renderer's scenes. On the drawn test frame of
``tests/test_geometry_estimate.py`` (a 14 px ledge beside a parallel 12 px pipe that is
brighter than the ledge, in a box that is not tight) it takes the pipe at every angle, where
the hand-made score takes the ledge; ``SearchConfig(use_ranker=False)`` restores the
hand-made ranking for scenes unlike the renderer's.

Trained by ``ledgepose train pair-ranker`` on rendered frames the detector never saw, with
true, loose and detector boxes; shipped as ``models/weights/pair_ranker.json`` (plain JSON: the
feature names, their normalisation and the weights). :data:`FEATURES` documents each input.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FEATURES", "pair_features", "PairRanker", "default_ranker", "ship_ranker"]

_TERMS = ("centrality", "coverage", "prior", "width", "fit", "contrast", "homogeneity", "sides")

#: Inputs of the ranker, one row per candidate pair of a crop.
FEATURES: tuple[str, ...] = (
    *(f"log_{t}" for t in _TERMS),   # log of each factor of the hand-made score (0 if absent)
    "has_prior", "has_fit",          # whether an angle prior / a tight-box test was given
    "support", "c", "bump",          # stations passing, median contrast, opposite polarity
    "log_w_over_lo", "log_hi_over_w",  # the width inside the expected pixel range
    "overlap_over_long", "overlap_over_short",  # how much of each line the pair uses
    "log_overlap_over_diag",         # the overlap against the box diagonal
    "rank_frac",                     # rank by the hand-made score, 0 best .. 1 last
    "log_score_rel",                 # log(score / best score of the crop)
    "contrast_rel",                  # c / largest c of the crop
    "width_rank_frac",               # 0 narrowest .. 1 widest candidate of the crop
    "log_n_candidates",
    "log_fit_rel", "log_centrality_rel",  # fit / centrality against the best of the crop
)


def pair_features(lines: np.ndarray, i: np.ndarray, j: np.ndarray, width: np.ndarray,
                  overlap: np.ndarray, terms: dict[str, np.ndarray],
                  width_range_px: tuple[float, float],
                  box: tuple[float, ...] | None) -> np.ndarray:
    """``(C, len(FEATURES))`` float64 features of the candidates of one crop.

    Args:
        lines: ``(N, 4)`` merged lines of the crop; ``i``, ``j`` the candidates' line indices.
        width, overlap: ``(C,)`` pixel separation and common length of each candidate.
        terms: the search's per-candidate factors (``contrast``, ``fit``, ... and ``c``,
            ``support``, ``polarity``).
        width_range_px: the expected width range; ``box`` the detector box (crop pixels).
    """
    c_n = len(width)
    eps = 1e-9
    cols = []
    for t in _TERMS:
        v = terms.get(t)
        cols.append(np.zeros(c_n) if v is None else np.log(np.clip(v, 1e-9, None)))
    cols += [np.full(c_n, float("prior" in terms)), np.full(c_n, float("fit" in terms))]
    cols += [terms.get("support", np.zeros(c_n)), terms.get("c", np.zeros(c_n)),
             np.abs(terms.get("polarity", np.zeros(c_n)))]
    lo, hi = max(width_range_px[0], 1.0), max(width_range_px[1], 1.0)
    w = np.maximum(width, eps)
    cols += [np.log(w / lo), np.log(hi / w)]
    length = np.hypot(lines[:, 2] - lines[:, 0], lines[:, 3] - lines[:, 1])
    li, lj = length[i], length[j]
    cols += [overlap / np.maximum(np.maximum(li, lj), eps),
             overlap / np.maximum(np.minimum(li, lj), eps)]
    diag = np.hypot(box[2] - box[0], box[3] - box[1]) if box is not None else float(
        np.max(length) if len(length) else 1.0)
    cols.append(np.log(np.maximum(overlap, eps) / max(diag, eps)))
    score = np.ones(c_n)
    for t in _TERMS:
        if t in terms:
            score = score * terms[t]
    order = np.argsort(-score, kind="stable")
    rank = np.empty(c_n)
    rank[order] = np.arange(c_n)
    cols.append(rank / max(c_n - 1, 1))
    cols.append(np.log(np.maximum(score, 1e-12) / max(float(score.max()), 1e-12)))
    c = terms.get("c", np.zeros(c_n))
    cols.append(c / max(float(c.max()), eps))
    wr = np.empty(c_n)
    wr[np.argsort(width, kind="stable")] = np.arange(c_n)
    cols.append(wr / max(c_n - 1, 1))
    cols.append(np.full(c_n, np.log(c_n)))
    for t in ("fit", "centrality"):  # relative: a loose box leaves every fit at the floor
        v = np.log(np.clip(terms[t], 1e-9, None)) if t in terms else np.zeros(c_n)
        cols.append(v - v.max())
    return np.stack(cols, 1)


class PairRanker:
    """A two-layer perceptron over :data:`FEATURES`: ``P(candidate is the ledge)``.

    Args:
        mean, std: ``(F,)`` feature normalisation.
        w1 ``(F, H)``, b1 ``(H,)``, w2 ``(H,)``, b2 scalar: the weights (ReLU hidden layer);
            their output is a ranking logit.
        calibration: ``(a, b, c)``: the probability that a crop's top candidate is the
            ledge is ``sigmoid(a * top + b * (top - second) + c)`` of its two best logits.
        features: the feature names the weights were trained with (must equal
            :data:`FEATURES`).
        meta: the training recipe and measured numbers (kept in the JSON).
    """

    def __init__(self, mean: Any, std: Any, w1: Any, b1: Any, w2: Any, b2: float,
                 features: tuple[str, ...] = FEATURES, meta: dict[str, Any] | None = None,
                 calibration: tuple[float, float, float] = (1.0, 0.0, 0.0)):
        if tuple(features) != FEATURES:
            raise ValueError(f"pair ranker was trained on features {list(features)}, this "
                             f"version computes {list(FEATURES)}")
        self.mean, self.std = np.asarray(mean, np.float64), np.asarray(std, np.float64)
        self.w1, self.b1 = np.asarray(w1, np.float64), np.asarray(b1, np.float64)
        self.w2, self.b2 = np.asarray(w2, np.float64), float(b2)
        if self.w1.shape != (len(FEATURES), len(self.b1)) or self.w2.shape != self.b1.shape:
            raise ValueError(f"pair ranker weights have inconsistent shapes: w1 "
                             f"{self.w1.shape}, b1 {self.b1.shape}, w2 {self.w2.shape}")
        if len(calibration) != 3:
            raise ValueError(f"pair ranker calibration must be (a, b, c), got {calibration}")
        self.calibration = tuple(float(v) for v in calibration)
        self.meta = meta or {}

    def logits(self, x: np.ndarray) -> np.ndarray:
        z = (np.asarray(x, np.float64) - self.mean) / self.std
        return np.maximum(z @ self.w1 + self.b1, 0.0) @ self.w2 + self.b2

    def confidence(self, logits: np.ndarray) -> float:
        """Probability that the crop's top candidate (of these ``(C,)`` logits) is the ledge."""
        lg = np.sort(np.asarray(logits, np.float64))[::-1]
        top, margin = lg[0], (lg[0] - lg[1]) if len(lg) > 1 else 10.0
        a, b, c = self.calibration
        return float(1.0 / (1.0 + np.exp(-np.clip(a * top + b * margin + c, -50, 50))))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``(C, F)`` features -> ``(C,)`` ranking logits (higher: more likely the ledge)."""
        return self.logits(x)

    def to_dict(self) -> dict[str, Any]:
        return {"features": list(FEATURES), "mean": self.mean.tolist(),
                "std": self.std.tolist(), "w1": self.w1.tolist(), "b1": self.b1.tolist(),
                "w2": self.w2.tolist(), "b2": self.b2, "calibration": list(self.calibration),
                "meta": self.meta}

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> PairRanker:
        """Read a ranker JSON; ``ValueError`` naming the file when it is missing or bad."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
            return cls(d["mean"], d["std"], d["w1"], d["b1"], d["w2"], d["b2"],
                       tuple(d["features"]), d.get("meta"),
                       tuple(d.get("calibration", (1.0, 0.0, 0.0))))
        except FileNotFoundError:
            raise ValueError(f"pair ranker file not found: {path}") from None
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ValueError) and "trained on features" in str(exc):
                raise
            raise ValueError(f"pair ranker file {path} is not a ranker JSON: {exc}") from None


@functools.lru_cache(maxsize=1)
def default_ranker() -> PairRanker | None:
    """The shipped ranker (``models/weights/pair_ranker.json``, listed with its sha256 as
    ``pair_ranker`` in ``manifest.json``), or ``None`` if not shipped.

    Raises:
        ValueError: the file fails the manifest's sha256 (corrupt or modified).
    """
    from ledgepose.weights import check_file, weights_dir

    path = weights_dir() / "pair_ranker.json"
    if not path.is_file():
        return None
    man_path = weights_dir() / "manifest.json"
    entry = json.loads(man_path.read_text()).get("pair_ranker") if man_path.is_file() else None
    check_file(path, (entry or {}).get("sha256") or None, f"pair ranker weights (listed in "
               f"{man_path})")
    return PairRanker.load(path)


def ship_ranker(path: str | Path, out_dir: str | Path | None = None) -> Path:
    """Copy a ranker JSON into the weights folder and list it (sha256, recipe, measured
    numbers) as ``pair_ranker`` in ``manifest.json``."""
    import shutil

    from ledgepose.weights import sha256_file, weights_dir, write_manifest

    out_dir = Path(out_dir) if out_dir else weights_dir()
    ranker = PairRanker.load(path)
    dst = out_dir / "pair_ranker.json"
    if Path(path).resolve() != dst.resolve():
        shutil.copyfile(path, dst)
    man_path = out_dir / "manifest.json"
    man = json.loads(man_path.read_text())
    man["pair_ranker"] = {"file": dst.name, "sha256": sha256_file(dst),
                          "bytes": dst.stat().st_size, "hidden": int(len(ranker.b1)),
                          "features": list(FEATURES), "training": ranker.meta.get("command"),
                          "validation": ranker.meta.get("validation")}
    write_manifest(man_path, man)
    default_ranker.cache_clear()
    return dst
