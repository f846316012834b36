"""What a `train pose-verifier --cache` file holds: poses collected (right), ledge frames
with a right pose among the best pair of each box (alternative 0) and among all collected
pairs, and poses on empty frames, for the training and the validation frames.

usage: python poses.py NAME=CACHE.npz ..."""

import sys

import numpy as np

print("| poses of | split | poses (right) | ledge frames with a right best pair | "
      "... with a right pair among those collected | poses on empty frames |")
print("|---|---|---|---|---|---|")
for arg in sys.argv[1:]:
    name, _, path = arg.partition("=")
    with np.load(path) as z:
        for split in ("tr", "va"):
            label, frame, alt = (z[f"{split}_{k}"] for k in ("label", "frame", "alt"))
            positive = z[f"{split}_positive"]
            on_ledge = positive[frame]
            best = np.unique(frame[label & (alt == 0)]).size
            anyp = np.unique(frame[label]).size
            print(f"| {name} | {'training' if split == 'tr' else 'validation'} | "
                  f"{label.size:,} ({int(label.sum()):,}) | {best:,} of {int(positive.sum()):,} | "
                  f"{anyp:,} | {int((~on_ledge).sum()):,} |")
