"""The picture of the README's tracker section: two sequences of a `ledgepose bench track
--json` report, the width over time (truth, every pose the estimator returned, coloured by
its verifier score, the ones at or above its threshold ringed, and the tracker's estimate).

usage: python track_plot.py REPORT.json OUT.png SEED1 SEED2
"""

from __future__ import annotations

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ledgepose.bench.track import _pose  # noqa: E402
from ledgepose.track import track_poses  # noqa: E402


def main() -> None:
    rep = json.load(open(sys.argv[1]))
    out, seeds = sys.argv[2], [int(s) for s in sys.argv[3:5]]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2), sharey=False)
    for ax, seed in zip(axes, seeds, strict=True):
        s = next(s for s in rep["data"] if s["seed"] == seed)
        t = np.asarray(s["t"])
        poses = [_pose(f["pose"]) for f in s["frames"]]
        states = track_poses(t, poses)
        truth = s["frames"][0]["truth"]["width_m"]
        ax.axhspan(0.9 * truth, 1.1 * truth, color="k", alpha=0.08, label="truth +-10 %")
        ax.axhline(truth, color="k", lw=1)
        has = [k for k, p in enumerate(poses) if p is not None]
        sc = ax.scatter(t[has], [poses[k].width_m for k in has],
                        c=[poses[k].score for k in has], cmap="viridis", vmin=0, vmax=1, s=22,
                        label="estimator's pose (colour: score)")
        kept = [k for k in has if poses[k].score >= s["threshold"]]
        ax.scatter(t[kept], [poses[k].width_m for k in kept], facecolors="none",
                   edgecolors="tab:red", s=60, lw=1, label="returned at its threshold")
        tw = np.array([np.nan if st is None else st.width_m for st in states])
        ax.plot(t, tw, "-", color="tab:orange", lw=2.5, label="tracker")
        ax.set_title(f"sequence {seed} ({s['preset']})\naltitude "
                     f"{s['altitude_m'][0]:.1f} -> {s['altitude_m'][-1]:.1f} m", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("width (m)")
        lo = min(0.5 * truth, np.nanmin([p.width_m for p in poses if p is not None]))
        hi = max(1.5 * truth, np.nanmax([p.width_m for p in poses if p is not None]))
        ax.set_ylim(lo, hi)
    axes[0].legend(loc="lower right", fontsize=8)
    fig.colorbar(sc, ax=axes, shrink=0.8, label="verifier score")
    fig.savefig(out, dpi=90, bbox_inches="tight")
    print(f"written: {out}")


if __name__ == "__main__":
    main()
