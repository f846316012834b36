"""Ledge frames right (at any score) with one estimator and not the other, from two bench
JSONs of the same frames (every pose returned).

usage: python flips.py A.json B.json"""

import json
import sys

import numpy as np

a, b = (np.array([p["ok"] for p in json.load(open(f))["results"][0]["per_frame"]
                  if p["positive"]]) for f in sys.argv[1:3])
if a.shape != b.shape:
    sys.exit(f"the two files hold different numbers of ledge frames ({a.size}, {b.size})")
print(f"right: {a.sum()} / {b.sum()}; only A {(a & ~b).sum()}, only B {(b & ~a).sum()}")
