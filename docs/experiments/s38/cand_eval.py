"""The ledge tracker fed every pose the estimator weighed in a frame
(`LedgePoseEstimator.candidates`) instead of its one pose: a prototype of the association,
scored on `ledgepose bench track --json` reports (their frames hold `candidates`).

Variants (a subclass of the shipped tracker; `update` takes the frame's list):
- assoc: least score of a candidate that may correct a track it falls in the gate of;
- spawn: "top" (only the frame's best candidate may start a hypothesis, as with one pose)
  or "all" (every unassigned candidate scored at least min_score);
- floor: evidence of a candidate that is not the frame's best floored at 0 (a right
  alternative the verifier doubts does not count against its track).

The reports need the prototype: `git apply docs/experiments/s38/candidates.patch` (adds
`LedgePoseEstimator.candidates`), and in `ledgepose.bench.track.run_sequence` each frame's
row storing `"candidates": [c.to_dict() for c in cands]` from `est.candidates(...)`; then
`ledgepose bench track --seed S --json REPORT.json`. Neither is shipped (not kept, see the
README here).

usage: python cand_eval.py REPORT.json [REPORT2.json ...]
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace

from ledgepose.bench.track import _judge
from ledgepose.bench.track import _pose as pose_of
from ledgepose.track import LedgeTracker, TrackerConfig, _logit


class MultiTracker(LedgeTracker):
    def __init__(self, config, assoc=0.35, spawn="top", floor=False):
        super().__init__(config)
        self.assoc, self.spawn, self.floor = assoc, spawn, floor

    def update(self, t_s, poses):
        cfg = self.config
        self.t = t_s
        poses = [p for p in poses if p is not None]
        meas = [(p, self._measurement(p)) for p in poses if p.score >= self.assoc]
        for tr in self.tracks:
            tr.predict(t_s, cfg)
        top = max(poses, key=lambda p: p.score) if poses else None
        pairs = sorted((tr.distance(m[0]), i, j) for i, tr in enumerate(self.tracks)
                       for j, (_, m) in enumerate(meas))
        used_t, used_m, assigned = set(), set(), {}
        for d, i, j in pairs:
            if d > cfg.gate or i in used_t or j in used_m:
                continue
            used_t.add(i)
            used_m.add(j)
            assigned[i] = j
        tracks = list(self.tracks)
        for i, j in assigned.items():
            p, (z, c, s_c, raw) = meas[j]
            tr = tracks[i]
            ev = tr.evidence
            tr.correct(z, c, s_c, p.score, raw, cfg)
            if self.floor and p is not top:
                tr.evidence = ev + max(0.0, _logit(p.score, cfg.max_logit))
        for j, (p, (z, c, s_c, raw)) in enumerate(meas):
            if j in used_m or p.score < cfg.min_score:
                continue
            if self.spawn == "top" and p is not top:
                continue
            self.tracks.append(self._new(t_s, z, c, s_c, p.score, raw, cfg))
        self._prune_and_report(t_s)
        if self.reported is None:
            return None
        return self._state(self.reported, False, None)


def evaluate(seqs, make, use_cands=True):
    counts = {"right": 0, "wrong": 0, "none": 0}
    for s in seqs:
        tr = make()
        for t, f in zip(s["t"], s["frames"], strict=True):
            if use_cands:
                poses = [pose_of(c) for c in f["candidates"]]
            else:
                p = pose_of(f["pose"])
                poses = [] if p is None else [p]
            st = tr.update(t, poses)
            o, w = (None, None) if st is None else (st.orientation_deg, st.width_m)
            counts[_judge(o, w, f["truth"])[0]] += 1
    n = sum(counts.values())
    return {k: v / n for k, v in counts.items()}


def alone(seqs):
    counts = {"right": 0, "wrong": 0, "none": 0}
    for s in seqs:
        for f in s["frames"]:
            p = pose_of(f["pose"])
            ok = p is not None and p.score >= s["threshold"]
            o, w = (p.orientation_deg, p.width_m) if ok else (None, None)
            counts[_judge(o, w, f["truth"])[0]] += 1
    n = sum(counts.values())
    return {k: v / n for k, v in counts.items()}


def main():
    sets = {p: json.load(open(p))["data"] for p in sys.argv[1:]}
    base = TrackerConfig()
    rows = {"alone": None, "shipped (one pose)": ("one", base)}
    for assoc in (0.05, 0.2, 0.35):
        for spawn in ("top", "all"):
            for floor in (False, True):
                rows[f"cands assoc {assoc} spawn {spawn} floor {int(floor)}"] = (
                    (assoc, spawn, floor), base)
    extra = {"min_evidence 2": replace(base, min_evidence=2.0),
             "switch 2": replace(base, switch_margin=2.0),
             "tau 3": replace(base, evidence_tau_s=3.0)}
    for k, cfg in extra.items():
        rows[f"cands assoc 0.2 spawn top floor 1, {k}"] = ((0.2, "top", True), cfg)
    print("| row | " + " | ".join(f"{p.split('/')[-1]} right / wrong" for p in sets) + " |")
    print("|---|" + "---|" * len(sets))
    for name, spec in rows.items():
        cells = []
        for seqs in sets.values():
            if spec is None:
                r = alone(seqs)
            elif spec[0] == "one":
                r = evaluate(seqs, lambda c=spec[1]: MultiTracker(c, assoc=c.min_score),
                             use_cands=False)
            else:
                (a, sp, fl), cfg = spec
                r = evaluate(seqs, lambda a=a, sp=sp, fl=fl, cfg=cfg: MultiTracker(cfg, a, sp, fl))
            cells.append(f"{100 * r['right']:.1f} / {100 * r['wrong']:.1f}")
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
