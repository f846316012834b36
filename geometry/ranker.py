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

A second kind, :class:`PatchRanker` (``ledgepose train pair-ranker --patches``), also reads
each candidate's strip patch (:func:`pair_patches`) with a small CNN
(:mod:`ledgepose.models.pair_ranker`). **Measured, not shipped:** trained on 2,500 scenes
(304,216 candidates, seeds 500000..502499, 6 epochs, 15 min on 2 cores), on 400 validation
scenes (seeds 600000..) it put the right pair first in 78.8 / 60.8 / 64.5 % of true /
detector / loose-box crops against the shipped perceptron's 78.5 / 58.4 / 64.2 %; on 300
rendered scenes with true boxes (geometry bench, tuning seeds 5 and 6) the geometry stage
succeeded in 77.7 and 78.3 % with it against 80.0 and 78.7 %; in the pipeline (150 + 50
tuning frames, seed 800000) it gave 48.0 % success at <= 5 % false poses against 47.3 % and
tripled the search's time (22.6 against 5.4 ms a frame, two runs on the shared host,
torch on one thread).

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

__all__ = ["FEATURES", "PATCH_HW", "pair_patches", "pair_features", "PairRanker", "PatchRanker",
           "load_ranker", "default_ranker", "ship_ranker"]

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


#: ``(rows, cols)`` of a candidate's strip patch (:func:`pair_patches`).
PATCH_HW: tuple[int, int] = (24, 32)


def sample_strips(image: np.ndarray, t: np.ndarray, along: np.ndarray,
                  across: np.ndarray) -> np.ndarray:
    """``(C, rows, cols)`` float32: ``image`` sampled (bilinear, border replicated) on each
    strip's own grid, pixel ``(i, j)`` of strip ``c`` at ``along[c, j] t_c + across[c, i] n_c``
    with ``n = (-t_y, t_x)``.

    The resampler behind the pair ranker's patches (:func:`pair_patches`) and the pose
    verifier's (:func:`ledgepose.verifier.strip_patch`); each chooses its own positions.

    Args:
        image: ``(H, W)`` scalar image.
        t: ``(C, 2)`` unit directions; ``along``: ``(C, cols)`` positions along ``t``;
            ``across``: ``(C, rows)`` positions along ``n`` (image pixels, centres at
            integers).
    """
    import cv2

    t = np.asarray(t, np.float64).reshape(-1, 2)
    n = np.stack([-t[:, 1], t[:, 0]], 1)
    c_n, rows, cols = len(t), across.shape[1], along.shape[1]
    x = along[:, None, :] * t[:, None, None, 0] + across[:, :, None] * n[:, None, None, 0]
    y = along[:, None, :] * t[:, None, None, 1] + across[:, :, None] * n[:, None, None, 1]
    return cv2.remap(np.ascontiguousarray(image, np.float32),
                     x.reshape(c_n * rows, cols).astype(np.float32),
                     y.reshape(c_n * rows, cols).astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).reshape(c_n, rows, cols)


def pair_patches(image: np.ndarray, t: np.ndarray, s0: np.ndarray, s1: np.ndarray,
                 rho_a: np.ndarray, rho_b: np.ndarray, nadir_px: Any = None,
                 hw: tuple[int, int] = PATCH_HW) -> np.ndarray:
    """``(C, rows, cols)`` float32 strip patches of candidate pairs, resampled into the pair's
    own frame so that every candidate looks alike whatever its angle, length and width.

    Columns run along the pair's overlap (``s0 .. s1`` along ``t``); rows run across it from
    one width beyond the first edge to one width beyond the second (the edges sit at 1/3
    and 2/3 of the rows, so each side shows as much context as the strip is wide). With
    ``nadir_px`` the rows are ordered from the side facing the nadir point outwards, so a
    wall (which perspective shows on the nadir side: its foot is farther from the camera)
    is always above the strip, in the first rows. Each patch is normalised to zero mean
    and unit standard deviation (+ 0.02).

    Args:
        image: ``(H, W)`` float image the candidates were found in (e.g. the unit crop).
        t: ``(C, 2)`` unit directions; ``s0``, ``s1`` ``(C,)`` the overlap along ``t``;
            ``rho_a``, ``rho_b`` ``(C,)`` the two edges' offsets along ``n = (-t_y, t_x)``
            (all in ``image`` pixels, centres at integers).
        nadir_px: ``(u, v)`` of the nadir point in the same frame, or ``None``.
    """
    rows, cols = hw
    c_n = len(s0)
    if c_n == 0:
        return np.zeros((0, rows, cols), np.float32)
    t = np.asarray(t, np.float64).reshape(c_n, 2)
    n = np.stack([-t[:, 1], t[:, 0]], 1)
    lo, hi = np.minimum(rho_a, rho_b), np.maximum(rho_a, rho_b)
    w = np.maximum(hi - lo, 1e-3)
    across = (np.arange(rows) + 0.5) / rows * 3.0 - 1.0          # -1 .. 2 widths from lo
    r = lo[:, None] + w[:, None] * across[None, :]                # (C, rows)
    if nadir_px is not None:
        rho_nadir = n @ np.asarray(nadir_px, np.float64).reshape(2)
        far = rho_nadir > 0.5 * (lo + hi)   # nadir on the high side: run rows high -> low
        r = np.where(far[:, None], (lo + hi)[:, None] - r, r)
    s = s0[:, None] + (s1 - s0)[:, None] * ((np.arange(cols) + 0.5) / cols)[None, :]
    v = sample_strips(image, t, s, r)
    v = v - v.mean(axis=(1, 2), keepdims=True)
    return (v / (v.std(axis=(1, 2), keepdims=True) + 0.02)).astype(np.float32)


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


class PatchRanker:
    """:class:`PairRanker`'s job done by :class:`ledgepose.models.pair_ranker.PairPatchNet`,
    which also reads each candidate's strip patch (:func:`pair_patches`).

    Args:
        net: the network (put in eval mode).
        mean, std: ``(F,)`` feature normalisation.
        calibration: ``(a, b, c)`` as :class:`PairRanker`'s.
        meta: the training recipe and measured numbers (kept in the file).
    """

    #: :func:`ledgepose.geometry.search.find_ledge` passes the candidates' patches.
    needs_patches = True

    def __init__(self, net: Any, mean: Any, std: Any,
                 calibration: tuple[float, float, float] = (1.0, 0.0, 0.0),
                 meta: dict[str, Any] | None = None) -> None:
        self.net = net.eval()
        self.mean, self.std = np.asarray(mean, np.float64), np.asarray(std, np.float64)
        if self.mean.shape != (len(FEATURES),) or self.std.shape != self.mean.shape:
            raise ValueError(f"patch ranker normalisation has shape {self.mean.shape}, "
                             f"{self.std.shape}; expected ({len(FEATURES)},)")
        self.calibration = tuple(float(v) for v in calibration)
        self.meta = meta or {}

    def logits(self, x: np.ndarray, patches: np.ndarray) -> np.ndarray:
        """``(C, F)`` features + ``(C, rows, cols)`` patches -> ``(C,)`` ranking logits."""
        import torch

        z = (np.asarray(x, np.float64) - self.mean) / self.std
        with torch.inference_mode():
            out = self.net(torch.from_numpy(np.ascontiguousarray(patches, np.float32)),
                           torch.from_numpy(z.astype(np.float32)))
        return out.double().numpy()

    confidence = PairRanker.confidence

    def save(self, path: str | Path) -> None:
        import torch

        torch.save({"kind": "pair_patch_ranker", "features": list(FEATURES),
                    "patch_hw": list(PATCH_HW), "config": self.net.config,
                    "state_dict": self.net.state_dict(), "mean": self.mean.tolist(),
                    "std": self.std.tolist(), "calibration": list(self.calibration),
                    "meta": self.meta}, path)

    @classmethod
    def load(cls, path: str | Path) -> PatchRanker:
        """Read a patch ranker file; ``ValueError`` naming the file when it is missing, not
        a patch ranker, or made for other features or another patch size."""
        from ledgepose.models.pair_ranker import PairPatchNet

        from ledgepose.weights import read_torch_kind

        d = read_torch_kind(path, "pair_patch_ranker", "patch ranker", FEATURES, PATCH_HW)
        cfg = d["config"]
        net = PairPatchNet(cfg["n_features"], tuple(cfg["patch_hw"]), tuple(cfg["channels"]),
                           cfg["hidden"])
        net.load_state_dict(d["state_dict"])
        return cls(net, d["mean"], d["std"], tuple(d["calibration"]), d.get("meta"))


def load_ranker(path: str | Path) -> PairRanker | PatchRanker:
    """A ranker file: ``.json`` a :class:`PairRanker`, anything else a :class:`PatchRanker`."""
    return PairRanker.load(path) if Path(path).suffix == ".json" else PatchRanker.load(path)


@functools.lru_cache(maxsize=1)
def default_ranker() -> PairRanker | PatchRanker | None:
    """The shipped ranker (the file the ``pair_ranker`` entry of ``models/weights/
    manifest.json`` lists, sha256 checked; ``pair_ranker.json`` when the entry is missing),
    or ``None`` if none is shipped.

    Raises:
        ValueError: the file fails the manifest's sha256 (corrupt or modified).
    """
    from ledgepose.weights import listed_file

    path = listed_file("pair_ranker", "pair_ranker.json", "pair ranker weights")
    return None if path is None else load_ranker(path)


def ship_ranker(path: str | Path, out_dir: str | Path | None = None) -> Path:
    """Copy a ranker file (``.json`` :class:`PairRanker`, ``.pt`` :class:`PatchRanker`) into
    the weights folder as ``pair_ranker.json`` / ``pair_ranker.pt`` and list it (sha256,
    recipe, measured numbers) as ``pair_ranker`` in ``manifest.json``; the other kind's
    file, if there, is removed (one ranker is shipped)."""
    from ledgepose.weights import ship_listed_file, weights_dir

    out_dir = Path(out_dir) if out_dir else weights_dir()
    ranker = load_ranker(path)
    patch = isinstance(ranker, PatchRanker)
    fields: dict[str, Any] = {
        "kind": "patch" if patch else "mlp",
        "hidden": int(ranker.net.config["hidden"] if patch else len(ranker.b1)),
        "features": list(FEATURES), "training": ranker.meta.get("command"),
        "validation": ranker.meta.get("validation")}
    if patch:
        fields["patch_hw"] = list(PATCH_HW)
    dst = ship_listed_file(path, out_dir, "pair_ranker.pt" if patch else "pair_ranker.json",
                           "pair_ranker", fields)
    (out_dir / ("pair_ranker.json" if patch else "pair_ranker.pt")).unlink(missing_ok=True)
    default_ranker.cache_clear()
    return dst
