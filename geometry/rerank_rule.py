"""A learned rule for the cross-section re-ranking (beyond the paper).

The shipped re-ranking (:mod:`ledgepose.geometry.cross_section`) orders the pair search's
best candidates by their profile score minus ``rank_weight`` per place in the search's
order: two numbers per candidate, where the search knows more (its learned ranker's logit,
the hand-made factors, the tight-box fit, the angle prior's factor) and the network more
(each edge's log-probability, how far the candidate is from the network's own best pair).
:class:`RerankRule` scores each candidate from all of them (:data:`RULE_FEATURES`) with a
small perceptron, fitted listwise (a softmax over a box's candidates, the likelihood of its
right ones) by ``ledgepose train rerank-rule`` (:mod:`ledgepose.train.rerank_rule`) on
rendered scenes the network never saw; the best-scoring candidate goes first.

Measured before it was built (``docs/experiments/s32``, the search's best eight pairs of
each box, the shipped network, 12,000 frames searched in the shipped detector's box for
fitting and 3,952 others for counting): the first candidate was right in 2,802 by the
shipped rule and 2,903 by a perceptron of 32 hidden units on these features (2,849 with
none, a linear rule).

It runs in numpy: eight candidates, a few dozen features, microseconds.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["RULE_FEATURES", "rule_features", "RerankRule"]

#: What the rule reads of each candidate (``(K,)`` each; :func:`rule_features`).
RULE_FEATURES: tuple[str, ...] = (
    "profile_score", "inside_profile", "first_edge_lp", "second_edge_lp", "place",
    "ranker_logit", "ranker_logit_gap", "log_hand_score", "log_fit", "has_fit", "contrast",
    "homogeneity", "sides", "centrality", "coverage", "width_term", "log_prior", "polarity",
    "log_width_rel", "profile_gap", "first_edge_gap", "second_edge_gap", "angle_to_first",
    "profile_place", "profile_best")

_FLOOR = -60.0      # profile scores below (or outside the profile) count as this
_EDGE_FLOOR = -30.0


def _floored(v: np.ndarray, floor: float) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return np.where(np.isfinite(v), np.maximum(v, floor), floor)


def rule_features(scores: np.ndarray, edge_lp: np.ndarray, joint_score: float,
                  edge_max: np.ndarray, terms: dict[str, np.ndarray],
                  width_range_px: Any) -> np.ndarray:
    """``(K, len(RULE_FEATURES))`` features of ``K`` candidates in the search's order.

    Args:
        scores: ``(K,)`` profile scores (``-inf`` outside the profile).
        edge_lp: ``(K, 2)`` each edge's log-probability at its offset (the two halves of
            ``scores``).
        joint_score: the network's best pair's score in the width range
            (:func:`ledgepose.geometry.cross_section.joint_best`).
        edge_max: ``(2,)`` each edge head's largest log-probability.
        terms: the search's factors of the candidates, ``(K,)`` each: ``ranker_logit``,
            ``hand`` (the hand-made score), ``fit``, ``contrast``, ``homogeneity``,
            ``sides``, ``centrality``, ``coverage``, ``width`` (the width prior's factor),
            ``prior``, ``polarity``, ``width_px`` and ``orientation_deg``; a missing or NaN
            one counts as neutral (``fit``, ``prior``: 1; the others 0).
        width_range_px: the separations the search allowed (px).
    """
    scores = np.asarray(scores, np.float64)
    k = len(scores)

    def term(name: str, neutral: float = 0.0) -> np.ndarray:
        v = terms.get(name)
        v = np.full(k, np.nan) if v is None else np.asarray(v, np.float64).reshape(k)
        return np.where(np.isfinite(v), v, neutral)

    inside = np.isfinite(scores)
    prof = _floored(scores, _FLOOR)
    lp = _floored(edge_lp, _EDGE_FLOOR).reshape(k, 2)
    logit = term("ranker_logit")
    fit = term("fit", np.nan)
    lo, hi = (float(v) for v in width_range_px)
    ang = term("orientation_deg")
    place = np.argsort(np.argsort(-np.where(inside, prof, -np.inf), kind="stable"),
                       kind="stable")
    cols = {
        "profile_score": prof / 10.0,
        "inside_profile": inside.astype(np.float64),
        "first_edge_lp": lp[:, 0] / 10.0,
        "second_edge_lp": lp[:, 1] / 10.0,
        "place": np.arange(k) / 4.0,
        "ranker_logit": logit / 5.0,
        "ranker_logit_gap": (logit - logit[0]) / 5.0 if k else logit,
        "log_hand_score": np.log(np.maximum(term("hand", 1e-4), 1e-4)) / 5.0,
        "log_fit": np.log(np.maximum(np.where(np.isfinite(fit), fit, 1.0), 1e-4)) / 5.0,
        "has_fit": np.isfinite(fit).astype(np.float64),
        "contrast": term("contrast"),
        "homogeneity": term("homogeneity"),
        "sides": term("sides"),
        "centrality": term("centrality"),
        "coverage": term("coverage"),
        "width_term": term("width"),
        "log_prior": np.log(np.maximum(term("prior", 1.0), 1e-4)) / 5.0,
        "polarity": term("polarity"),
        "log_width_rel": np.log(np.maximum(term("width_px", 1.0), 1e-3)
                                / np.sqrt(max(lo, 1.0) * hi)),
        "profile_gap": np.maximum(prof - float(joint_score), _FLOOR) / 10.0
        if np.isfinite(joint_score) else np.full(k, _FLOOR / 10.0),
        "first_edge_gap": (lp[:, 0] - float(edge_max[0])) / 10.0,
        "second_edge_gap": (lp[:, 1] - float(edge_max[1])) / 10.0,
        "angle_to_first": np.minimum(np.abs((ang - ang[0] + 90.0) % 180.0 - 90.0), 5.0)
        if k else ang,
        "profile_place": place / 4.0,
        "profile_best": (place == 0).astype(np.float64),
    }
    return np.stack([cols[n] for n in RULE_FEATURES], -1) if k else np.zeros(
        (0, len(RULE_FEATURES)))


class RerankRule:
    """A perceptron scoring candidates from :func:`rule_features` (numpy).

    Args:
        layers: ``[(W, b), ...]``, ``W (in, out)``; ReLU between layers, one output.
        features: the feature names it was fitted on (must be :data:`RULE_FEATURES`).
        meta: how it was fitted and what it measured.
    """

    def __init__(self, layers: list[tuple[Any, Any]], features: tuple[str, ...] = RULE_FEATURES,
                 meta: dict[str, Any] | None = None) -> None:
        if tuple(features) != RULE_FEATURES:
            raise ValueError(f"re-ranking rule fitted on features {list(features)}; this "
                             f"version computes {list(RULE_FEATURES)}")
        self.layers = [(np.asarray(w, np.float64), np.asarray(b, np.float64).reshape(-1))
                       for w, b in layers]
        dims = [len(RULE_FEATURES)] + [w.shape[1] for w, _ in self.layers]
        for (w, b), d in zip(self.layers, dims, strict=False):
            if w.ndim != 2 or w.shape[0] != d or b.shape != (w.shape[1],):
                raise ValueError(f"re-ranking rule: a layer of shape {w.shape} / {b.shape} "
                                 f"does not take {d} inputs")
        if dims[-1] != 1:
            raise ValueError(f"re-ranking rule: the last layer gives {dims[-1]} outputs, not 1")
        self.meta = meta or {}

    def scores(self, features: np.ndarray) -> np.ndarray:
        """``(..., F)`` features -> ``(...)`` scores (higher: more likely the ledge)."""
        x = np.asarray(features, np.float64)
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = np.maximum(x, 0.0)
        return x[..., 0]

    def to_dict(self) -> dict[str, Any]:
        import torch

        return {"features": list(RULE_FEATURES), "meta": self.meta,
                "layers": [[torch.as_tensor(w), torch.as_tensor(b)] for w, b in self.layers]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RerankRule:
        try:
            layers = [(np.asarray(w), np.asarray(b)) for w, b in d["layers"]]
            return cls(layers, tuple(d["features"]), d.get("meta"))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"re-ranking rule cannot be read ({exc})") from None
