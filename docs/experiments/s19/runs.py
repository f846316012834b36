"""Per-frame results of several bench-pipeline JSONs of the same frames, side by side:
``positive (F,)``, ``score (R, F)`` (-1 where no pose came back) and ``ok (R, F)``."""
import json

import numpy as np


def load(paths):
    runs = [json.load(open(p))["results"][0]["per_frame"] for p in paths]
    pos = np.array([p["positive"] for p in runs[0]])
    score = np.array([[-1.0 if p["score"] is None else p["score"] for p in r] for r in runs])
    ok = np.array([[bool(p["ok"]) for p in r] for r in runs])
    return pos, score, ok
