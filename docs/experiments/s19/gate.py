"""Which frames need the second pair measured? Per frame of a bench set (the bench's cache,
the same frames as alt_eval.sh's runs), the ranker's logit gap between the best two pairs
of the box the pipeline returns (with one pair per box). Then the pipeline's answer with
two pairs, every second pair offered
(alt_SEED_alt2_nogap.json) where the gap is below G and with one (alt_SEED_alt1.json)
elsewhere, for several G: right / false poses at the verifier's threshold.
usage: python gate.py CACHE.npz N NEG SEED DIR"""
import sys

import numpy as np
from runs import load

from ledgepose.bench.pipeline import _cached_set
from ledgepose.camera import Camera
from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig

cache, n, neg, seed, d = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5]
data = _cached_set(cache, n, neg, int(seed))
est = LedgePoseEstimator.from_pretrained(threads=1, config=PipelineConfig(
    min_score=0.0, pair_alternatives=1))
gap = np.full(len(data["frames"]), np.nan)
for i in range(len(data["frames"])):
    c = data["cameras"][i]
    cam = Camera(**{k: v for k, v in c.items() if k != "dist"}, dist=tuple(c["dist"]))
    _, dbg = est(data["frames"][i], camera=cam, altitude_m=float(data["altitude_m"][i]),
                 return_debug=True)
    if dbg.chosen is None:
        continue
    cand = dbg.geometry[dbg.chosen]["pair"].candidates
    if not cand:
        continue
    sc = np.sort(cand["score"][np.isfinite(cand["score"])])[::-1]
    gap[i] = sc[0] - sc[1] if len(sc) > 1 else np.inf
pos, sc, ok = load([f"{d}/alt_{seed}_{k}.json" for k in ("alt1", "alt2_nogap")])
thr = 0.497
print(f"frames with a pose: {int((~np.isnan(gap)).sum())}; gap quantiles "
      f"{np.nanpercentile(gap[np.isfinite(gap)], [10, 25, 50, 75, 90]).round(2)}")
print("gate G | right | false | frames measuring the second pair")
for g in (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, np.inf):
    use = np.where(gap < g, 1, 0)
    s, o = sc[use, np.arange(len(pos))], ok[use, np.arange(len(pos))]
    print(f"{g} | {int((o & pos & (s >= thr)).sum())} | {int((~pos & (s >= thr)).sum())} | "
          f"{int((gap < g).sum())}")
