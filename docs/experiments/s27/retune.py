"""The pose verifier's threshold chosen again, on pipeline-bench frames of the 382x288
sensors (every pose returned: `eval.sh looks` / `shipped` files), by the trainer's rule (the
lowest threshold letting through at most MAX_FALSE of the empty frames); counted on the
tuning files and on held-out files; with OUT, the shipped verifier written there with that
threshold (and how it was chosen in its meta, `threshold_choice`).

usage: python retune.py MAX_FALSE TUNING.json,... HELDOUT.json,... [OUT.pt]
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

from ledgepose.train.pose_verifier import threshold_for
from ledgepose.verifier import default_verifier


def load(files: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pos, score, ok = [], [], []
    for f in files.split(","):
        for p in json.load(open(f))["results"][0]["per_frame"]:
            pos.append(p["positive"])
            score.append(-math.inf if p["score"] is None else p["score"])
            ok.append(p["ok"])
    return np.array(pos), np.array(score), np.array(ok)


def counts(data, t: float) -> str:
    pos, score, ok = data
    keep = score >= t
    return (f"right {int((keep & ok).sum())} of {int(pos.sum())} "
            f"({100 * (keep & ok).sum() / pos.sum():.1f} %), wrong on ledge frames "
            f"{int((keep & pos & ~ok).sum())}, false {int((keep & ~pos).sum())} of "
            f"{int((~pos).sum())} ({100 * (keep & ~pos).sum() / (~pos).sum():.1f} %)")


def retune(max_false: float, ver, tuning: str, held_out: str, out: str | None,
           script: str, args: list[str], whose: str) -> None:
    """Choose ``ver``'s threshold on the TUNING files, count it there and on the HELDOUT
    files beside its own, and with ``out`` write ``ver`` there with it (``script`` and
    ``args``: the command kept in its meta; ``whose``: how the printout names the old
    threshold)."""
    tune, held = load(tuning), load(held_out)
    t = threshold_for(tune[1][~tune[0]], max_false)  # the trainer's rule
    print(f"threshold {t:.4f} ({whose}: {ver.threshold:.4f})")
    for name, data in (("tuning", tune), ("held out", held)):
        print(f"  {name}: at {t:.4f} {counts(data, t)}; at {ver.threshold:.4f} "
              f"{counts(data, ver.threshold)}")
    if out:
        ver.meta["threshold_choice"] = {
            "max_false": max_false, "threshold": t, "previous": ver.threshold,
            "frames": "pipeline bench frames of the 382x288 presets, every pose returned "
                      "(seeds 800000 and 950000, 300 + 300 each)",
            "command": f"python {script} " + " ".join(args),
            "tuning": counts(tune, t), "held_out": counts(held, t)}
        ver.threshold = t
        ver.save(out)
        print(f"wrote {out}")


def main() -> None:
    retune(float(sys.argv[1]), default_verifier(), sys.argv[2], sys.argv[3],
           sys.argv[4] if len(sys.argv) > 4 else None, "docs/experiments/s27/retune.py",
           sys.argv[1:], "the shipped verifier's")


if __name__ == "__main__":
    main()
