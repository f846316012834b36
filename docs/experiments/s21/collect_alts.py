"""Collect the poses of the pair search's best K pairs of every box, with strip patches,
on rendered frames with a ledge (ledgepose.train.pose_verifier.collect), into an npz.

usage: python collect_alts.py N SEED K OUT.npz [WORKERS]
"""

import sys

import numpy as np

from ledgepose.train.pose_verifier import collect

if __name__ == "__main__":  # the workers are spawned processes
    n, seed, k, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    workers = int(sys.argv[5]) if len(sys.argv) > 5 else 2
    data = collect(n, 0, seed, workers=workers, patches=True, alternatives=k)
    np.savez_compressed(out, **data)
    print("rows", len(data["label"]), "right", int(data["label"].sum()))
