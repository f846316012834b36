"""The pose verifier's probabilities of every pair it chooses among (a box's pose and the
pair search's further pairs, `PipelineConfig.pair_alternatives`), and whether each is right,
on the pipeline bench's frames, the shipped estimator with every pose returned.

usage: PYTHONPATH=docs/experiments/s33 python choice_collect.py N NEG SEED OUT.npz [CACHE.npz]

OUT holds per frame ``positive`` and, for the box the verifier scored, ``prob (F, 3)``
and ``right (F, 3)`` (NaN / False where the box had fewer pairs).
"""

import sys

import numpy as np


def main():
    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    from ledgepose import Camera
    from ledgepose.bench.pipeline import _cached_set, pose_is_right
    from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig, box_poses

    n, neg, seed, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    data = _cached_set(sys.argv[5] if len(sys.argv) > 5 else None, n, neg, seed)
    est = LedgePoseEstimator.from_pretrained(runtime="onnx", threads=1,
                                             config=PipelineConfig(min_score=0.0))
    calls = []
    ver = est.verifier

    class Recorder:
        needs_patch = True
        threshold = ver.threshold

        def patch(self, *a):
            return ver.patch(*a)

        def __call__(self, x, p):
            prob = ver(x, p)
            calls.append(np.asarray(prob, np.float64).reshape(-1))
            return prob

    est.verifier = Recorder()
    from anyright import record_looks

    raw = record_looks(est)
    m = len(data["frames"])
    prob = np.full((m, 3), np.nan)
    right = np.zeros((m, 3), bool)
    for i in range(m):
        cd = dict(data["cameras"][i])
        cd["dist"] = tuple(cd["dist"])
        calls.clear()
        raw.clear()
        pose, dbg = est(data["frames"][i], camera=Camera(**cd),
                        altitude_m=float(data["altitude_m"][i]), return_debug=True)
        if pose is None or not calls:
            continue
        c = dbg.chosen
        p = calls[-1][:3]
        prob[i, :len(p)] = p
        if data["positive"][i]:
            choices = box_poses(raw[c], dbg.refined[c], dbg.geometry[c])
            for k, (q, *_) in enumerate(choices[:3]):
                right[i, k] = q.width_m is not None and pose_is_right(
                    q.orientation_deg, q.width_m, data["orientation_deg"][i],
                    data["width_m"][i])
    np.savez(out, positive=np.asarray(data["positive"], bool), prob=prob, right=right)
    print(f"{m} frames -> {out}")


if __name__ == "__main__":
    main()
