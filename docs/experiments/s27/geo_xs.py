"""The geometry bench's own row (`ledgepose bench geometry`, the stage with the true box) with
the cross-section re-ranking's model taken from a file instead of the shipped one.

usage: python geo_xs.py SEED N [MODEL.pt]   (no model: the shipped one; prints one JSON line)
"""

from __future__ import annotations

import json
import sys

from ledgepose.geometry.cross_section import CrossSectionModel

from ledgepose.bench.geometry import run_bench


def main() -> None:
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    if len(sys.argv) > 3:
        model = CrossSectionModel.load(sys.argv[3])
        sys.modules["ledgepose.geometry.estimate"].default_cross_section_model = lambda: model
    rep = run_bench(n=n, seed=seed, methods=("geometry",))
    s = rep["summary"]["geometry"]
    print(json.dumps({"model": sys.argv[3] if len(sys.argv) > 3 else "shipped", "seed": seed,
                      "n": n, **{k: s[k] for k in ("success", "width_rel_err_p95",
                                                   "orientation_err_deg_p95",
                                                   "ms_per_crop_median")}}))


if __name__ == "__main__":
    main()
