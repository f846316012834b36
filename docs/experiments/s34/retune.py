"""The threshold of the verifier file VERIFIER chosen on pipeline-bench frames by the
trainer's rule, as `docs/experiments/s27/retune.py` does for the shipped one: the lowest
threshold letting through at most MAX_FALSE of the empty frames of the TUNING files (every
pose returned, the estimator with that verifier: `eval.sh`), counted on them and on the
HELDOUT files; with OUT, the verifier written there with that threshold (and how it was
chosen, `threshold_choice` in its meta).

usage: python retune.py MAX_FALSE VERIFIER TUNING.json,... HELDOUT.json,... [OUT.pt]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "s27"))

from retune import counts, load  # noqa: E402  (the s27 script's readers)

from ledgepose.train.pose_verifier import threshold_for  # noqa: E402
from ledgepose.verifier import load_verifier  # noqa: E402


def main() -> None:
    max_false, path = float(sys.argv[1]), sys.argv[2]
    tune, held = load(sys.argv[3]), load(sys.argv[4])
    t = threshold_for(tune[1][~tune[0]], max_false)
    ver = load_verifier(path)
    print(f"threshold {t:.4f} (the fit's own: {ver.threshold:.4f})")
    for name, data in (("tuning", tune), ("held out", held)):
        print(f"  {name}: at {t:.4f} {counts(data, t)}; at {ver.threshold:.4f} "
              f"{counts(data, ver.threshold)}")
    if len(sys.argv) > 5:
        ver.meta["threshold_choice"] = {
            "max_false": max_false, "threshold": t, "previous": ver.threshold,
            "frames": "pipeline bench frames of the 382x288 presets, every pose returned "
                      "(seeds 800000 and 950000, 300 + 300 each)",
            "command": "python docs/experiments/s34/retune.py " + " ".join(sys.argv[1:]),
            "tuning": counts(tune, t), "held_out": counts(held, t)}
        ver.threshold = t
        ver.save(sys.argv[5])
        print(f"wrote {sys.argv[5]}")


if __name__ == "__main__":
    main()
