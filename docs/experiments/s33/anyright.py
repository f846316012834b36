"""Where the pipeline loses ledge frames: on N ledge frames of a pipeline-bench set, how
often a right pose is among every pose the searched boxes gave (each box's pose and its
further pairs), among the pairs of the box the verifier scored, returned, and returned at
the verifier's threshold (the shipped estimator, every pose returned).

usage: python anyright.py SEED CACHE.npz [N]
"""

import sys

import numpy as np


def record_looks(est):
    """A list that the estimator's box looks append their raw poses to (cleared by the
    caller before each frame; the same order as ``debug.geometry``)."""
    raw = []
    look = est._look

    def recording_look(*a, **k):
        q = look(*a, **k)
        raw.append(q)
        return q

    est._look = recording_look
    return raw


def main():
    import cv2
    import torch

    from ledgepose import Camera
    from ledgepose.bench.pipeline import _cached_set, pose_is_right
    from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    seed, cache = int(sys.argv[1]), sys.argv[2]
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 300
    data = _cached_set(cache, n, n, seed)
    est = LedgePoseEstimator.from_pretrained(runtime="onnx", threads=1,
                                             config=PipelineConfig(min_score=0.0))
    raw = record_looks(est)
    c = dict.fromkeys(("any_pose", "chosen_box_any", "returned", "returned_at_threshold"), 0)
    for i in range(n):
        cd = dict(data["cameras"][i])
        cd["dist"] = tuple(cd["dist"])
        raw.clear()
        pose, dbg = est(data["frames"][i], camera=Camera(**cd),
                        altitude_m=float(data["altitude_m"][i]), return_debug=True)

        def right(p, i=i):
            return p is not None and p.width_m is not None and pose_is_right(
                p.orientation_deg, p.width_m, data["orientation_deg"][i], data["width_m"][i])

        c["returned"] += right(pose)
        c["returned_at_threshold"] += right(pose) and pose.score >= est.verifier.threshold
        oks = [[right(p) for p in [raw[j]] + [a.get("pose") for a in gd.get("alternatives", [])]]
               for j, gd in enumerate(dbg.geometry)]
        c["any_pose"] += any(any(o) for o in oks)
        if dbg.chosen is not None and dbg.chosen < len(oks):
            c["chosen_box_any"] += any(oks[dbg.chosen])
    print(seed, c, "threshold", est.verifier.threshold)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
