"""``ledgepose train rerank-rule``: fit the cross-section re-ranking's learned rule.

1. renders ``N`` scenes ``render_scene(scene_seed(S, i))`` searched in their true box and
   ``M`` frames ``render_scene(T + i, preset=...)`` (the pipeline bench's three 382x288
   lenses) searched in the shipped detector's best box with its angle prior and the
   pipeline's geometry settings, as ``ledgepose train cross-section`` does;
2. runs the geometry stage with the shipped cross-section model kept in the search's order
   (``CrossSectionModel.keep_order``), the search's best ``candidates`` pairs all finished
   and measured, and records what the re-ranking saw of each candidate
   (:func:`ledgepose.geometry.rerank_rule.rule_features`, computed where the stage computes
   them) and whether the candidate's pose is right (orientation < 2 deg, width < 10 %);
3. fits :class:`ledgepose.geometry.rerank_rule.RerankRule` listwise: a softmax over each
   box's candidates, maximising the probability of its right ones (boxes with none right
   do not count);
4. counts, on validation sets of other seeds, the boxes whose first candidate is right in
   the search's order, by the model's current rule and by the fitted rule, and writes the
   shipped cross-section model with the rule attached (or ships it).

Use other seeds than the cross-section network's own training scenes: their profile
scores are better than on new scenes, and a rule fitted there trusts them too much.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
import torch

__all__ = ["collect", "fit_rule", "first_right", "cli"]


def _estimate_rows(scenes: Any, cfg: Any, k: int) -> list[tuple]:
    """``(features (k, F), scores (k,), right (k,), count)`` of each ``(scene, box,
    prior)``, the shipped model kept in the search's order."""
    from ledgepose.geometry import estimate
    from ledgepose.geometry.cross_section import default_cross_section_model
    from ledgepose.geometry.rerank_rule import RULE_FEATURES
    from ledgepose.train.cross_section import _right

    model = default_cross_section_model()
    if model is None:
        raise ValueError("train rerank-rule: no cross-section model is shipped")
    keep = model.keep_order
    model.keep_order = True
    rows = []
    try:
        for sc, box, prior in scenes:
            pose, dbg = estimate(sc.frame, box, camera=sc.camera, altitude_m=sc.altitude_m,
                                 config=cfg, prior_deg=prior, return_debug=True)
            info = dbg.get("cross_section") or {}
            if pose is None or "features" not in info:
                continue
            poses = [pose] + [a["pose"] for a in dbg["alternatives"]]
            c = min(len(poses), len(info["features"]), k)
            feats = np.zeros((k, len(RULE_FEATURES)))
            feats[:c] = info["features"][:c]
            scores = np.full(k, -np.inf)
            scores[:c] = info["scores"][:c]
            right = np.zeros(k, bool)
            right[:c] = [_right(p, sc.ledge) for p in poses[:c]]
            rows.append((feats, scores, right, c))
    finally:
        model.keep_order = keep
    return rows


def _true_rows(seed: int, indices: list[int], k: int) -> list[tuple]:
    from ledgepose.geometry import GeometryConfig
    from ledgepose.train.cross_section import all_pairs_config, true_box_scenes

    cfg = all_pairs_config(GeometryConfig(), k, cross_section_candidates=k)
    return _estimate_rows(true_box_scenes(seed, indices), cfg, k)


def _detector_rows(seed: int, indices: list[int], k: int) -> list[tuple]:
    from ledgepose.train.cross_section import (
        all_pairs_config,
        candidates_estimator,
        detector_scenes,
    )

    cfg = all_pairs_config(candidates_estimator().geometry_config, k,
                           cross_section_candidates=k)
    return _estimate_rows(detector_scenes(seed, indices), cfg, k)


def collect(n: int, seed: int, kind: str = "true", candidates: int = 8, workers: int = 1,
            progress: bool = True) -> dict[str, np.ndarray]:
    """What the re-ranking saw of ``n`` scenes of ``kind`` (``"true"`` or ``"detector"``,
    see the module doc): ``features (R, K, F)``, ``scores (R, K)`` (profile scores),
    ``right (R, K)``, ``count (R,)``; R <= n (scenes without a pose or a box are left out).
    """
    from ledgepose.train.cross_section import collect_rows

    rows = collect_rows(_true_rows, _detector_rows, n, seed, kind, candidates, workers,
                        progress)
    f, s, r, c = zip(*rows, strict=True)
    return {"features": np.stack(f), "scores": np.stack(s), "right": np.stack(r),
            "count": np.array(c)}


def fit_rule(data: dict[str, np.ndarray], hidden: int = 32, epochs: int = 40,
             lr: float = 1e-2, batch: int = 256, seed: int = 0) -> Any:
    """A :class:`ledgepose.geometry.rerank_rule.RerankRule` fitted listwise on ``data``
    (:func:`collect`, kinds concatenated); ``hidden`` 0: a linear rule."""
    from ledgepose.geometry.rerank_rule import RerankRule

    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    k = data["features"].shape[1]
    valid = np.arange(k)[None] < data["count"][:, None]
    right = data["right"] & valid
    keep = right.any(1)
    if keep.sum() < 2:
        raise ValueError(f"fit_rule: only {int(keep.sum())} boxes with a right candidate")
    x = torch.as_tensor(data["features"][keep], dtype=torch.float32)
    v = torch.as_tensor(valid[keep])
    y = torch.as_tensor(right[keep])
    f = x.shape[-1]
    net = (torch.nn.Linear(f, 1) if hidden == 0 else
           torch.nn.Sequential(torch.nn.Linear(f, hidden), torch.nn.ReLU(),
                               torch.nn.Linear(hidden, 1)))
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=1e-4)
    for _ in range(epochs):
        perm = torch.randperm(len(x), generator=g)
        for b in range(0, len(x), batch):
            i = perm[b:b + batch]
            logp = torch.log_softmax(net(x[i]).squeeze(-1).masked_fill(~v[i], -1e9), -1)
            loss = -torch.logsumexp(logp.masked_fill(~y[i], -1e9), -1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    lin = [m for m in (net if hidden else [net]) if isinstance(m, torch.nn.Linear)]
    return RerankRule([(m.weight.detach().double().numpy().T, m.bias.detach().double().numpy())
                       for m in lin])


def first_right(data: dict[str, np.ndarray], rule: Any, rank_weight: float) -> dict[str, int]:
    """Boxes of ``data`` whose first candidate is right: in the search's order, by the
    profile score minus ``rank_weight`` per place, by ``rule``; and with any right."""
    from ledgepose.geometry.cross_section import rank_order

    k = data["features"].shape[1]
    valid = np.arange(k)[None] < data["count"][:, None]
    right = data["right"] & valid
    s = np.where(valid, rule.scores(data["features"]), -np.inf)
    old = [rank_order(data["scores"][r, :data["count"][r]], rank_weight)[0]
           for r in range(len(s))]
    return {"boxes": int(len(s)), "search": int(right[:, 0].sum()),
            "profile_rule": int(right[np.arange(len(s)), old].sum()),
            "learned_rule": int(right[np.arange(len(s)), s.argmax(1)].sum()),
            "any": int(right.any(1).sum())}


def _parser() -> argparse.ArgumentParser:
    from ledgepose.train.cross_section import add_scene_set_arguments

    p = argparse.ArgumentParser(prog="ledgepose train rerank-rule",
                                description="Fit the cross-section re-ranking's learned rule "
                                            "on rendered scenes (the shipped network).")
    add_scene_set_arguments(p, {"n": 4000, "seed": 4300000, "detector_n": 12000,
                                "detector_seed": 4400000, "val_n": 500, "val_seed": 4500000,
                                "val_detector_n": 1000, "val_detector_seed": 4600000},
                            "keep the collected candidates here (reused when present)")
    p.add_argument("--hidden", type=int, default=32, help="hidden units (0: a linear rule)")
    p.add_argument("--epochs", type=int, default=40)
    return p


def cli(argv: list[str]) -> int:
    """``ledgepose train rerank-rule [--n N] [--detector-n M] ... [--out F.pt]``."""
    args = _parser().parse_args(argv)
    prog = "ledgepose train rerank-rule"
    from ledgepose.train.cross_section import collected_sets, scene_set_error

    if scene_set_error(args, prog, args.hidden >= 0, "--hidden at least 0"):
        return 2
    import cv2

    from ledgepose.geometry.cross_section import (
        CrossSectionModel,
        default_cross_section_model,
        ship_cross_section_model,
    )
    from ledgepose.weights import save_or_ship

    base = default_cross_section_model()
    if base is None:
        print(f"{prog}: no cross-section model is shipped (ledgepose train cross-section)")
        return 2
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    data = collected_sets(args, collect)
    train = [d for name, d in data.items() if name.startswith("train")]
    rule = fit_rule({k: np.concatenate([d[k] for d in train]) for k in train[0]},
                    hidden=args.hidden, epochs=args.epochs)
    report = {name[4:]: first_right(d, rule, base.rank_weight) for name, d in data.items()
              if name.startswith("val")}
    rule.meta = {"command": f"{prog} " + " ".join(argv), "validation": report,
                 "recipe": {k: v for k, v in vars(args).items() if k not in ("cache", "out")},
                 "train_boxes": {name: int(len(d["count"])) for name, d in data.items()
                                 if name.startswith("train")}}
    print(f"| validation boxes | boxes | first right: search's order | profile score - "
          f"{base.rank_weight:g} x place | learned rule | any of the best {args.candidates} |")
    print("|---|---|---|---|---|---|")
    for name, r in report.items():
        print(f"| {name} | {r['boxes']} | {r['search']} | {r['profile_rule']} | "
              f"{r['learned_rule']} | {r['any']} |")
    model = CrossSectionModel(base.net, base.rank_weight, base.candidates, base.meta,
                              rule=rule)
    out = save_or_ship(model.save, args.out, "cross_section.pt", ship_cross_section_model)
    print(f"wrote {out}")
    print(json.dumps(report))
    return 0
