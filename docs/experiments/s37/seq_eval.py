"""The ledge tracker on collected flight sequences (`seq_collect.py`): per frame, is the
estimate right (orientation error < 2 deg and width error < 10 %), wrong, or missing, for
the estimator alone at its threshold and the tracker over every pose (or those scored at
least MIN), under a few settings.

usage: python seq_eval.py SEQ.json [SEQ2.json ...]
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace

import numpy as np

from ledgepose.bench.track import _judge
from ledgepose.bench.track import _pose as pose_of
from ledgepose.track import TrackerConfig, track_poses

THRESHOLD = 0.5008  # the shipped verifier's


def judge(orient: float | None, width: float | None, truth: dict) -> str:
    return _judge(orient, width, truth)[0]


def evaluate(seqs: list[dict], cfg: TrackerConfig | None) -> dict[str, float]:
    counts = {"right": 0, "wrong": 0, "none": 0}
    per_seq = []
    for s in seqs:
        poses = [pose_of(f["pose"]) for f in s["frames"]]
        right = 0
        if cfg is None:
            outs = [(p.orientation_deg, p.width_m) if p is not None and p.score >= THRESHOLD
                    else (None, None) for p in poses]
        else:
            states = track_poses(s["t"], poses, cfg)
            outs = [(st.orientation_deg, st.width_m) if st is not None else (None, None)
                    for st in states]
        for (o, w), f in zip(outs, s["frames"], strict=True):
            j = judge(o, w, f["truth"])
            counts[j] += 1
            right += j == "right"
        per_seq.append(right / len(s["frames"]))
    n = sum(counts.values())
    return {**{k: v / n for k, v in counts.items()},
            "seq_right_p10": float(np.percentile(per_seq, 10)),
            "seqs_half_right": float(np.mean(np.asarray(per_seq) >= 0.5))}


def main() -> None:
    seqs = [s for p in sys.argv[1:] for s in json.load(open(p))]
    base = TrackerConfig()
    rows = {"estimator alone, its threshold": None, "tracker (defaults)": base}
    for m in (0.2, 0.35, 0.5):
        rows[f"tracker, min_score {m}"] = replace(base, min_score=m)
    for g in (3.0, 5.0):
        rows[f"tracker, gate {g}"] = replace(base, gate=g)
    for e in (-2.0, 2.0):
        rows[f"tracker, min_evidence {e}"] = replace(base, min_evidence=e)
    for h in (3,):
        rows[f"tracker, confirm_hits {h}"] = replace(base, confirm_hits=h)
    for sc in (1.0, 2.5):
        rows[f"tracker, sigma_scale {sc}"] = replace(base, sigma_scale=sc)
    print(f"{len(seqs)} sequences, {sum(len(s['frames']) for s in seqs)} frames")
    print("| | right | wrong | none | 10th pct of a sequence's right | sequences >= 50 % right |")
    print("|---|---|---|---|---|---|")
    for name, cfg in rows.items():
        r = evaluate(seqs, cfg)
        print(f"| {name} | {r['right']:.1%} | {r['wrong']:.1%} | {r['none']:.1%} | "
              f"{r['seq_right_p10']:.1%} | {r['seqs_half_right']:.1%} |")


if __name__ == "__main__":
    main()
