"""The LSD / FLD segments that the merge gets in the crops of the N slowest frames of a
`tail.py` output (the shipped estimator on the cached set), saved for `merge_cost.py`.

usage: python capture_segments.py CACHE.npz TAIL.json N OUT.npz
"""

from __future__ import annotations

import json
import sys

import numpy as np
import torch
from ledgepose.geometry import estimate  # noqa: F401  (the module is looked up below)
from tail import load

from ledgepose.batch import default_estimator


def main() -> None:
    torch.set_num_threads(1)
    frames, meta, cams = load(sys.argv[1])
    rows = json.load(open(sys.argv[2]))
    slow = np.argsort([r["ms"] for r in rows])[-int(sys.argv[3]):]
    mod = sys.modules["ledgepose.geometry.estimate"]
    merge, caps = mod.merge_segments, []

    def capture(segments, config=None):
        caps.append(np.asarray(segments).copy())
        return merge(segments, config)

    mod.merge_segments = capture
    est = default_estimator(runtime="onnx", threads=1)
    for i in slow:
        est(frames[i], camera=cams[i], altitude_m=meta["altitude_m"][i])
    np.savez(sys.argv[4], *caps)
    print(f"{len(caps)} crops, segments: {sorted(len(c) for c in caps)[-5:]} (largest)")


if __name__ == "__main__":
    main()
