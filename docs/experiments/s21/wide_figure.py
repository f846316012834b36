"""docs/wide_patch.png: the strip patch and the wide patch of right poses and of poses on
frames without a ledge (from `wide.py collect` poses, the best-scored of each kind).

usage: python wide_figure.py POSES.npz OUT.png
"""

import sys

import cv2
import numpy as np

from ledgepose.verifier import default_verifier

d = dict(np.load(sys.argv[1]))
v = default_verifier()
s = v(d["features"], np.stack([d["patch"], d["wide"]], 1))
pos = d["positive"][d["frame"]]
right = [i for i in np.argsort(-s) if d["label"][i]][::40][:5]
neg = [i for i in np.argsort(-s) if not pos[i]][:5]


def norm(p):
    return ((p - p.min()) / (np.ptp(p) + 1e-6) * 255).astype(np.uint8)


def cell(i):
    a, b = (cv2.resize(norm(d[k][i]), None, fx=4, fy=4, interpolation=cv2.INTER_NEAREST)
            for k in ("patch", "wide"))
    img = np.concatenate([a, np.full((a.shape[0], 6), 255, np.uint8), b], 1)
    img = cv2.copyMakeBorder(img, 22, 6, 6, 6, cv2.BORDER_CONSTANT, value=255)
    cv2.putText(img, f"score {s[i]:.2f}", (8, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, 0, 1)
    return img


cols = [np.concatenate([cell(i) for i in right], 0), np.concatenate([cell(i) for i in neg], 0)]
head = []
for text, c in zip(("right poses: strip | wide", "frames without a ledge: strip | wide"),
                   cols, strict=True):
    h = np.full((28, c.shape[1]), 255, np.uint8)
    cv2.putText(h, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, 0, 1)
    head.append(np.concatenate([h, c], 0))
out = np.concatenate([head[0], np.full((head[0].shape[0], 12), 255, np.uint8), head[1]], 1)
cv2.imwrite(sys.argv[2], out)
print(out.shape)
