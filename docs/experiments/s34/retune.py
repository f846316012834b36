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

from retune import retune  # noqa: E402  (the s27 script's routine)

from ledgepose.verifier import load_verifier  # noqa: E402


def main() -> None:
    retune(float(sys.argv[1]), load_verifier(sys.argv[2]), sys.argv[3], sys.argv[4],
           sys.argv[5] if len(sys.argv) > 5 else None, "docs/experiments/s34/retune.py",
           sys.argv[1:], "the fit's own")


if __name__ == "__main__":
    main()
