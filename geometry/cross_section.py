"""A learned re-ranking of the pair search's best candidates from the crop's cross-section
(beyond the paper).

The pair search (:mod:`ledgepose.geometry.search`) scores each candidate pair on what lies
at and between its two lines; its learned ranker (:mod:`ledgepose.geometry.ranker`) adds
how the candidate stands among the others of its crop. Neither looks at the whole
cross-section at once, and that is where a ledge differs from the pipes, seams, gutters and
wall bands beside it: roof on one side, ground on the other, the wall on the side facing the
image's nadir point. Measured on the geometry bench's kind of scenes (true boxes, seed 1,
500 scenes), the search's best pair is right in 84.8 % of them and one of its best eight in
95.2 %.

:func:`cross_section` samples the working crop along lines parallel to the best pair,
one line per pixel of offset from the box centre (:data:`PROFILE_BINS` offsets, the nadir
side first), and summarises each line (:data:`CHANNELS`). :class:`CrossSectionModel`'s
network (:class:`ledgepose.models.cross_section_net.CrossSectionNet`) turns the profile into
each edge's log-probability per offset; a candidate's profile score is the sum of the two
at its lines' offsets. :func:`rerank_order` orders the candidates by that score minus
``rank_weight`` times their rank in the search's order (the search's ranking still
counts: on the shipped model's validation scenes in the detector's boxes the right first
pairs were 67.8 % in the search's order, 72.8 % by the profile alone, 75.7 % at the chosen
weight 1.5). A candidate whose lines lie outside the profile keeps its place behind the
others; when the search's first one does, the order is left as it is. The search calls it
(``find_ledges(reorder=...)``) on the candidates before its wall split and edge move, so
only the pairs kept are finished.

Measured (``ledgepose bench geometry --n 500 --seed 0``, twenty-fifth session): success
85.4 -> 88.2 %, width error p95 42.6 -> 26.6 %, +3.6 ms a crop; through the pipeline, every
pose returned, right / false poses at the verifier's threshold on 1600 + 1600 frames of
seeds 800000 / 950000 / 960000: 998 / 50 -> 1026 / 49 (``docs/experiments/s25``).

Trained by ``ledgepose train cross-section`` (:mod:`ledgepose.train.cross_section`) on
rendered scenes (true boxes and the shipped detector's boxes); shipped as
``models/weights/cross_section.pt`` (``torch.load(weights_only=True)``; listed with its
sha256, recipe and measured numbers as ``cross_section`` in the manifest).
``GeometryConfig(cross_section=False)`` turns it off. Like every learned part here it learned
the renderer's scenes.

A model file may also hold a learned rule (:mod:`ledgepose.geometry.rerank_rule`, fitted by
``ledgepose train rerank-rule`` to the network it is shipped with): when it does and the
search passes the candidates' factors, the rule orders them instead of the profile score
minus ``rank_weight`` per place.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PROFILE_BINS", "ALONG_SAMPLES", "CHANNELS", "cross_section", "line_offsets",
           "pair_angle_deg", "rank_order", "CrossSectionModel", "rerank_order",
           "default_cross_section_model", "ship_cross_section_model", "joint_best"]

#: Offsets sampled across the pair: ``PROFILE_BINS`` lines one pixel apart, offsets
#: ``-PROFILE_BINS / 2 .. PROFILE_BINS / 2 - 1`` px from the centre.
PROFILE_BINS = 192
#: Points sampled along each line, evenly over the crop's diagonal (those outside the crop
#: do not count).
ALONG_SAMPLES = 96
#: Channels of a profile, per offset: the median along the line inside the crop, the medians
#: of its first / middle / last third (an occluder or a ledge end covers one of them), the
#: standard deviation along it (texture), the fraction of the line inside the crop (0 where
#: nothing was sampled: the other channels are 0 there). Intensities are centred on the
#: median of all the samples inside the crop and scaled by their 10-90 % range.
CHANNELS: tuple[str, ...] = ("median", "median_third_1", "median_third_2", "median_third_3",
                             "std", "inside")


def _row_median(a: np.ndarray) -> np.ndarray:
    """Median of each row of ``a`` over its finite entries (NaN where none); one sort (NaN
    sorts last) instead of ``np.nanmedian``, which is several times slower here."""
    cnt = np.isfinite(a).sum(axis=1)
    srt = np.sort(a, axis=1)
    r = np.arange(len(a))
    lo = np.maximum((cnt - 1) // 2, 0)
    hi = np.minimum(cnt // 2, a.shape[1] - 1)
    return np.where(cnt > 0, 0.5 * (srt[r, lo] + srt[r, hi]), np.nan)


def pair_angle_deg(edges: Any) -> float:
    """Direction of a pair's two ``(u1, v1, u2, v2)`` edges, ``[0, 180)`` deg (the mean of
    the two directions, each taken modulo 180)."""
    e = np.asarray(edges, np.float64).reshape(2, 4)
    a = np.arctan2(e[:, 3] - e[:, 1], e[:, 2] - e[:, 0])
    return float(np.degrees(0.5 * np.angle(np.exp(2j * a).sum())) % 180.0)


def cross_section(image: Any, center: Any, angle_deg: float, nadir_px: Any = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The crop's profile across direction ``angle_deg`` through ``center``.

    Args:
        image: ``(H, W)`` float image (the geometry stage's working crop).
        center: ``(u, v)`` pixel of offset 0 (the box centre).
        angle_deg: direction of the lines sampled (the pair's axis), image pixels.
        nadir_px: ``(u, v)`` where the plane normal through the camera meets the image, same
            pixels; the profile runs from the nadir side (negative offsets) outwards. ``None``:
            the normal ``(-sin, cos)`` of the angle as it is.

    Returns:
        ``(profile, normal)``: ``(len(CHANNELS), PROFILE_BINS)`` float32 (column ``i`` is
        the line at offset ``i - PROFILE_BINS // 2`` px from ``center`` along ``normal``)
        and the unit ``(2,)`` normal (see :func:`line_offsets`).
    """
    import cv2

    img = np.asarray(image, np.float32)
    if img.ndim != 2 or min(img.shape) < 2:
        raise ValueError(f"cross_section: image must be (H, W) with H, W >= 2, got "
                         f"{img.shape}")
    c = np.asarray(center, np.float64).reshape(2)
    th = np.radians(float(angle_deg))
    t = np.array([np.cos(th), np.sin(th)])
    n = np.array([-t[1], t[0]])
    if nadir_px is not None and float((np.asarray(nadir_px, np.float64) - c) @ n) > 0:
        n = -n
    h, w = img.shape
    diag = float(np.hypot(h, w))
    u = (np.arange(ALONG_SAMPLES) + 0.5) / ALONG_SAMPLES * diag - diag / 2
    d = np.arange(PROFILE_BINS) - PROFILE_BINS / 2
    gx = (c[0] + d[:, None] * n[0] + u[None, :] * t[0]).astype(np.float32)
    gy = (c[1] + d[:, None] * n[1] + u[None, :] * t[1]).astype(np.float32)
    s = cv2.remap(img, gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                  borderValue=float("nan"))
    inside = np.isfinite(s)
    vals = s[inside]
    p10, p50, p90 = np.percentile(vals, [10, 50, 90]) if len(vals) else (0.0, 0.0, 1.0)
    s = (s - p50) / max(float(p90 - p10), 1e-4)
    third = ALONG_SAMPLES // 3
    med = _row_median(s)
    thirds = [_row_median(s[:, k * third:(k + 1) * third if k < 2 else ALONG_SAMPLES])
              for k in range(3)]
    cnt = inside.sum(axis=1)
    z = np.where(inside, s, 0.0)
    mean = z.sum(axis=1) / np.maximum(cnt, 1)
    std = np.sqrt(np.where(inside, (z - mean[:, None]) ** 2, 0.0).sum(axis=1)
                  / np.maximum(cnt, 1))
    rows = cnt > 0
    ch = [np.where(rows & np.isfinite(x), x, 0.0) for x in (med, *thirds, std)]
    ch.append(cnt / ALONG_SAMPLES)
    return np.stack(ch).astype(np.float32), n


def line_offsets(edges: Any, center: Any, normal: Any) -> np.ndarray:
    """``(2,)`` offsets (px along ``normal``, as the profile counts them) of two
    ``(u1, v1, u2, v2)`` lines where they pass nearest to ``center``, ascending."""
    e = np.asarray(edges, np.float64).reshape(2, 4)
    c = np.asarray(center, np.float64).reshape(2)
    nrm = np.asarray(normal, np.float64).reshape(2)
    out = []
    for x in e:
        p1, p2 = x[:2], x[2:]
        t = (p2 - p1) / max(float(np.linalg.norm(p2 - p1)), 1e-12)
        out.append(float((p1 + float((c - p1) @ t) * t - c) @ nrm))
    return np.sort(np.array(out))


class CrossSectionModel:
    """The cross-section network with its ranking rule.

    Args:
        net: a :class:`ledgepose.models.cross_section_net.CrossSectionNet` (eval mode).
        rank_weight: score subtracted per place in the search's order (:func:`rerank_order`).
        candidates: how many of the search's best pairs are re-ranked.
        meta: the training recipe and measured numbers.
        runtime: ``"onnx"`` (default) or ``"torch"`` (see :meth:`log_probs`).
        rule: a :class:`ledgepose.geometry.rerank_rule.RerankRule` ordering the candidates
            instead of ``rank_weight`` (when the search passes their factors), or ``None``.
        keep_order: compute everything (the rule's features too) but keep the search's
            order (for collecting training data).
    """

    def __init__(self, net: Any, rank_weight: float = 1.0, candidates: int = 8,
                 meta: dict[str, Any] | None = None, runtime: str = "onnx",
                 rule: Any = None, keep_order: bool = False) -> None:
        if runtime not in ("onnx", "torch"):
            raise ValueError(f"runtime must be 'onnx' or 'torch', got {runtime!r}")
        self.net = net.eval()
        self.rank_weight = float(rank_weight)
        self.candidates = int(candidates)
        self.meta = meta or {}
        self.runtime = runtime
        self.rule = rule
        self.keep_order = bool(keep_order)
        self._runner: Any = None

    def log_probs(self, profiles: np.ndarray) -> np.ndarray:
        """``(B, C, L)`` profiles -> ``(B, 2, L)`` float64 log-probabilities of the first /
        second edge at each offset. With ``runtime="onnx"`` the network runs in onnxruntime
        on one thread (exported on the first call; measured 0.24 ms a profile against 1.9
        ms in torch eager); should the export fail, in torch, with a warning."""
        x = np.ascontiguousarray(profiles, np.float32)
        runner = self._onnx() if self.runtime == "onnx" else None
        if runner is not None:
            z = runner.run({"profiles": x})[0].astype(np.float64)
        else:
            import torch

            with torch.inference_mode():
                z = self.net(torch.from_numpy(x)).double().numpy()
        from scipy.special import log_softmax

        return log_softmax(z, axis=-1)

    def _onnx(self) -> Any:
        if self._runner is None:
            from ledgepose.export import session_or_none

            self._runner = session_or_none(
                self.net, "cross_section.onnx",
                (1, self.net.config["in_channels"], PROFILE_BINS), "profiles", ("logits",),
                "cross-section model")
            if self._runner is None:
                self.runtime = "torch"
        return self._runner

    @staticmethod
    def pair_scores(log_probs: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """``(K,)`` profile scores of ``(K, 2)`` ascending offsets given one profile's
        ``(2, L)`` log-probabilities (linear between offsets; ``-inf`` outside the profile)."""
        pos = np.asarray(offsets, np.float64) + PROFILE_BINS / 2
        score = np.zeros(len(pos))
        for h in range(2):
            p = pos[:, h]
            ok = np.isfinite(p) & (p >= 0) & (p <= PROFILE_BINS - 1)
            lo = np.floor(np.where(ok, p, 0)).astype(int)
            hi = np.minimum(lo + 1, PROFILE_BINS - 1)
            fr = np.where(ok, p, 0) - lo
            v = log_probs[h, lo] * (1 - fr) + log_probs[h, hi] * fr
            score += np.where(ok, v, -np.inf)
        return score

    def save(self, path: str | Path) -> None:
        import torch

        torch.save({"kind": "cross_section", "channels": list(CHANNELS), "bins": PROFILE_BINS,
                    "along": ALONG_SAMPLES, "config": self.net.config,
                    "state_dict": self.net.state_dict(),
                    "rank_weight": self.rank_weight, "candidates": self.candidates,
                    "meta": self.meta,
                    "rule": None if self.rule is None else self.rule.to_dict()}, path)

    @classmethod
    def load(cls, path: str | Path) -> CrossSectionModel:
        """Read a model file (``weights_only``); ``ValueError`` naming the file when it is
        missing, unreadable, or made for other channels or lengths."""
        from ledgepose.models.cross_section_net import CrossSectionNet

        from ledgepose.weights import read_torch_kind

        d = read_torch_kind(path, "cross_section", "cross-section model")
        if (list(d.get("channels") or []) != list(CHANNELS) or d.get("bins") != PROFILE_BINS
                or d.get("along") != ALONG_SAMPLES):
            raise ValueError(f"cross-section model {path} was trained on profiles of "
                             f"{d.get('channels')} x {d.get('bins')} ({d.get('along')} along); "
                             f"this version computes {list(CHANNELS)} x {PROFILE_BINS} "
                             f"({ALONG_SAMPLES} along)")
        try:
            cfg = d["config"]
            net = CrossSectionNet(cfg["in_channels"], cfg["width"], tuple(cfg["dilations"]))
            net.load_state_dict(d["state_dict"])
        except (KeyError, TypeError, RuntimeError) as exc:
            raise ValueError(f"cross-section model {path}: cannot be read ({exc})") from None
        rule = None
        if d.get("rule") is not None:
            from ledgepose.geometry.rerank_rule import RerankRule

            try:
                rule = RerankRule.from_dict(d["rule"])
            except ValueError as exc:
                raise ValueError(f"cross-section model {path}: {exc}") from None
        return cls(net, d.get("rank_weight", 1.0), d.get("candidates", 8), d.get("meta"),
                   rule=rule)


def joint_best(log_probs: np.ndarray, width_range_px: Any) -> tuple[np.ndarray, float]:
    """The network's own best pair in one profile's ``(2, L)`` log-probabilities: the
    ascending offsets ``(2,)`` (px, as :func:`line_offsets` counts them) whose first-edge
    plus second-edge log-probability is highest with their separation inside
    ``width_range_px``, and that sum (``-inf`` when no separation fits)."""
    lo, hi = (float(v) for v in width_range_px)
    n = log_probs.shape[1]
    a = np.arange(n)
    sep = a[None, :] - a[:, None]
    s = np.where((sep >= lo) & (sep <= hi), log_probs[0][:, None] + log_probs[1][None, :],
                 -np.inf)
    i, j = divmod(int(np.argmax(s)), n)
    return np.array([i, j], np.float64) - n / 2, float(s[i, j])


def rerank_order(image: Any, edges: list[Any], box: Any, nadir_px: Any,
                 model: CrossSectionModel, terms: dict[str, np.ndarray] | None = None,
                 width_range_px: Any = None) -> tuple[list[int], dict[str, Any]]:
    """The order of the cross-section rule for the search's best candidates.

    Args:
        image: the working crop; ``box`` the box in its pixels (its centre is offset 0).
        edges: each candidate's ``(2, 4)`` edges (working-crop px), the search's order.
        nadir_px: as :func:`cross_section`.
        model: the :class:`CrossSectionModel`.
        terms: the search's factors of the candidates (``(K,)`` each, see
            :func:`ledgepose.geometry.rerank_rule.rule_features`) and ``width_range_px``
            its separations: with both, the rule's features are computed and, when the
            model has a rule and ``terms`` holds the learned ranker's ``ranker_logit``
            (the search ran it, as the rule's training searches did), the rule orders the
            candidates.

    Returns:
        ``(order, info)``: indices into ``edges``, best first, and ``info`` with ``order``,
        ``scores`` (profile scores, ``-inf`` outside the profile) and ``offsets`` (``(K,
        2)``, :func:`line_offsets`) of the input candidates, ``profile`` and ``normal``
        (:func:`cross_section`, across the first candidate), and with ``terms``
        ``features`` (``(K, F)``) and, with a rule, ``rule_scores``. Without a rule: with
        fewer than two candidates, or when the first lies outside the profile, the input
        order. With ``model.keep_order``, always the input order.
    """
    if len(edges) < 2:
        return list(range(len(edges))), {"order": list(range(len(edges)))}
    b = np.asarray(box, np.float64).reshape(4)
    center = 0.5 * (b[:2] + b[2:])
    prof, normal = cross_section(image, center, pair_angle_deg(edges[0]), nadir_px)
    lp = model.log_probs(prof[None])[0]
    offs = np.stack([line_offsets(e, center, normal) for e in edges])
    scores = model.pair_scores(lp, offs)
    info: dict[str, Any] = {"scores": scores, "offsets": offs, "profile": prof,
                            "normal": normal}
    order = None
    if terms is not None and width_range_px is not None:
        from ledgepose.geometry.rerank_rule import rule_features

        zero = np.zeros_like(lp[0])
        edge_lp = np.stack([model.pair_scores(np.stack([lp[0], zero]), offs),
                            model.pair_scores(np.stack([zero, lp[1]]), offs)], -1)
        feats = rule_features(scores, edge_lp, joint_best(lp, width_range_px)[1],
                              lp.max(axis=1), terms, width_range_px)
        info["features"] = feats
        # the rule was fitted on searches ranked by the learned ranker; without its logits
        # (``SearchConfig(use_ranker=False)``) the profile rule orders them
        if model.rule is not None and "ranker_logit" in terms:
            info["rule_scores"] = model.rule.scores(feats)
            order = [int(i) for i in np.argsort(-info["rule_scores"], kind="stable")]
    if order is None:
        order = rank_order(scores, model.rank_weight)
    if model.keep_order:
        order = list(range(len(edges)))
    info["order"] = order
    return order, info


def rank_order(scores: np.ndarray, rank_weight: float) -> list[int]:
    """The cross-section rule on candidates in the search's order with profile ``scores``
    ``(K,)`` (``-inf`` outside the profile): by score minus ``rank_weight`` x place (ties
    in the search's order), those outside the profile behind the others in their order;
    the search's order as it is when its first candidate lies outside."""
    scores = np.asarray(scores, np.float64)
    if not len(scores) or not np.isfinite(scores[0]):
        return list(range(len(scores)))
    inside = np.isfinite(scores)
    comb = scores - rank_weight * np.arange(len(scores))
    idx = np.nonzero(inside)[0]
    return ([int(idx[i]) for i in np.argsort(-comb[idx], kind="stable")]
            + [int(i) for i in np.nonzero(~inside)[0]])


@functools.lru_cache(maxsize=1)
def default_cross_section_model() -> CrossSectionModel | None:
    """The shipped model (the ``cross_section`` entry of ``models/weights/manifest.json``,
    sha256 checked), or ``None`` if none is shipped.

    Raises:
        ValueError: the file fails the manifest's sha256 (corrupt or modified).
    """
    from ledgepose.weights import listed_file

    path = listed_file("cross_section", "cross_section.pt", "cross-section model")
    return None if path is None else CrossSectionModel.load(path)


def ship_cross_section_model(path: str | Path, out_dir: str | Path | None = None) -> Path:
    """Copy a model file into the weights folder as ``cross_section.pt`` and list it (sha256,
    recipe, measured numbers) as ``cross_section`` in ``manifest.json``."""
    from ledgepose.weights import ship_listed_file, weights_dir

    out_dir = Path(out_dir) if out_dir else weights_dir()
    model = CrossSectionModel.load(path)
    fields = {"config": model.net.config, "rank_weight": model.rank_weight,
              "candidates": model.candidates, "training": model.meta.get("command"),
              "recipe": model.meta.get("recipe"),
              "validation": model.meta.get("validation"),
              "rule": None if model.rule is None else {
                  "hidden": [int(w.shape[1]) for w, _ in model.rule.layers[:-1]],
                  "training": model.rule.meta.get("command"),
                  "validation": model.rule.meta.get("validation")}}
    dst = ship_listed_file(path, out_dir, "cross_section.pt", "cross_section", fields)
    default_cross_section_model.cache_clear()
    return dst
