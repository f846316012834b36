"""Right poses at equal numbers of false poses: the pose verifier alone against a logistic
fusion of its logit with the cross-section score of the returned pose (xs_feature.py's
files), fitted on one set and counted on the other.

usage: python fuse.py A.json B.json   (fits on A, counts on B, and the other way round)
"""

from __future__ import annotations

import json
import sys

import numpy as np

KS = (4, 8, 12, 16, 24)


def load(path: str) -> dict[str, np.ndarray]:
    rows = json.load(open(path))
    v = np.array([-1.0 if r["score"] is None else r["score"] for r in rows])
    xs = np.array([r.get("xs", np.nan) for r in rows])
    p = np.clip(v, 1e-4, 1 - 1e-4)
    return {"positive": np.array([r["positive"] for r in rows]),
            "ok": np.array([r["ok"] for r in rows]), "has": v >= 0,
            "x": np.stack([np.log(p / (1 - p)), np.nan_to_num(np.clip(xs, -30, 0), nan=-30.0),
                           np.ones(len(rows))], 1)}


def logistic(x: np.ndarray, y: np.ndarray, l2: float = 1.0, steps: int = 50) -> np.ndarray:
    """Newton's method on the L2-penalised log-loss (the intercept penalised too)."""
    w = np.zeros(x.shape[1])
    for _ in range(steps):
        p = 1.0 / (1.0 + np.exp(-x @ w))
        g = x.T @ (p - y) + l2 * w
        h = (x * (p * (1 - p))[:, None]).T @ x + l2 * np.eye(len(w))
        w -= np.linalg.solve(h, g)
    return w


def right_at(score: np.ndarray, d: dict[str, np.ndarray]) -> list[int]:
    neg = np.sort(score[~d["positive"] & d["has"]])[::-1]
    return [int((d["ok"] & d["has"] & (score > neg[k])).sum()) for k in KS if k < len(neg)]


def main() -> None:
    sets = [load(f) for f in sys.argv[1:3]]
    for a, b in ((0, 1), (1, 0)):
        tr, te = sets[a], sets[b]
        w = logistic(tr["x"][tr["has"]], tr["ok"][tr["has"]].astype(float))
        fused = np.where(te["has"], te["x"] @ w, -np.inf)
        print(f"fit on {sys.argv[1 + a]}, counted on {sys.argv[1 + b]}: right at {KS} false")
        print(f"  verifier alone {right_at(np.where(te['has'], te['x'][:, 0], -np.inf), te)}")
        print(f"  fused          {right_at(fused, te)} (weights {np.round(w, 3).tolist()})")


if __name__ == "__main__":
    main()
