"""The ledge detector with test-time flips: the network runs on the frame and its mirror
images, and each (anchor, cell) prediction is averaged with the mirrored views' predictions
at the mirrored cell (boxes mapped back; the angle mirrored and averaged as a doubled-angle
vector; the score averaged) before NMS.

usage: MODE=h|hv|off python det_tta.py [N]   the detector bench's accuracy (N main frames,
       default 550, + 100 clutter + 100 other renderer), one table per mode in MODE
       (comma list); for the pipeline bench: --estimator det_tta:factory with TTA=h|hv
"""

from __future__ import annotations

import os
import sys

import numpy as np
import torch

from ledgepose.detector import LedgeDetector

_ORIG = LedgeDetector.raw_outputs


def _views(mode: str) -> list[tuple[bool, bool]]:
    return {"h": [(False, False), (True, False)],
            "hv": [(False, False), (True, False), (False, True), (True, True)]}[mode]


def fused_raw_outputs(self: LedgeDetector, x: torch.Tensor, mode: str) -> tuple[torch.Tensor, ...]:
    """``raw_outputs`` over the flipped views of ``x``, fused cell by cell."""
    views = _views(mode)
    b, _, h_in, w_in = x.shape
    xs = [x.flip(*[d for d, f in ((-1, fh), (-2, fv)) if f]) if (fh or fv) else x
          for fh, fv in views]
    boxes, scores, labels, angles = _ORIG(self, torch.cat(xs))
    a = len(self.model.config.anchors)
    gh, gw = h_in // 32, w_in // 32
    acc_b = torch.zeros(b, a, gh, gw, 4)
    acc_s = torch.zeros(b, a, gh, gw)
    acc_v = torch.zeros(b, a, gh, gw, 2)
    for k, (fh, fv) in enumerate(views):
        bx = boxes[k * b:(k + 1) * b].reshape(b, a, gh, gw, 4).clone()
        sc = scores[k * b:(k + 1) * b].reshape(b, a, gh, gw)
        an = angles[k * b:(k + 1) * b].reshape(b, a, gh, gw)
        if fh:  # x -> w - x, so x1, x2 swap; the axis angle t -> 180 - t
            bx = torch.stack([w_in - bx[..., 2], bx[..., 1], w_in - bx[..., 0], bx[..., 3]], -1)
            an = 180.0 - an
        if fv:
            bx = torch.stack([bx[..., 0], h_in - bx[..., 3], bx[..., 2], h_in - bx[..., 1]], -1)
            an = 180.0 - an
        dims = [d for d, f in ((3, fh), (2, fv)) if f]
        if dims:  # the mirrored view's cell (y, x) is the frame's (gh-1-y, gw-1-x)
            bx, sc, an = bx.flip(dims), sc.flip(dims), an.flip(dims)
        t = torch.deg2rad(2.0 * an)
        acc_b += bx
        acc_s += sc
        acc_v += torch.stack([torch.cos(t), torch.sin(t)], -1)
    n = len(views)
    ang = torch.remainder(torch.rad2deg(torch.atan2(acc_v[..., 1], acc_v[..., 0])) / 2, 180.0)
    return ((acc_b / n).reshape(b, -1, 4), (acc_s / n).reshape(b, -1),
            labels[:b], ang.reshape(b, -1))


def patch(mode: str) -> None:
    """Make every LedgeDetector fuse ``mode``'s views (``off``: the shipped behaviour)."""
    if mode == "off":
        LedgeDetector.raw_outputs = _ORIG
    else:
        LedgeDetector.raw_outputs = lambda self, x: fused_raw_outputs(self, x, mode)


def factory(runtime: str = "onnx", threads: int = 1, **kw):
    """The shipped estimator with the detector's TTA (``TTA`` env var, default h)."""
    from ledgepose.batch import default_estimator

    patch(os.environ.get("TTA", "h"))
    return default_estimator(runtime=runtime, threads=threads, **kw)


def main() -> None:
    from ledgepose.bench.detector import evaluate_samples, render_samples

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 550
    samples = render_samples(n, 100, 100)
    det = LedgeDetector.from_pretrained(runtime="onnx", threads=2)
    for mode in os.environ.get("MODE", "off,h,hv").split(","):
        patch(mode)
        rep = evaluate_samples(det, samples)
        print(f"== {mode}")
        for g, m in rep.items():
            if g.startswith(("source", "axis")):
                keys = ("ap50", "recall", "fp_per_negative", "n_frames")
                print(f"{g:28s} " + "  ".join(f"{k} {m.get(k, float('nan')):.3f}"
                                               if isinstance(m.get(k), float) else
                                               f"{k} {m.get(k)}" for k in keys))
        sys.stdout.flush()
    np.seterr()


if __name__ == "__main__":
    main()
