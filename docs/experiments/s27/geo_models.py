"""The geometry bench's own row (`ledgepose bench geometry`, the stage with the true box) with
the cross-section model and / or the edge offset model taken from files instead of the
shipped ones.

usage: python geo_models.py SEED N [xs=MODEL.pt] [edges=MODEL.json]   (prints one JSON line)
"""

from __future__ import annotations

import json
import sys

from ledgepose.geometry.cross_section import CrossSectionModel
from ledgepose.geometry.edge_offsets import EdgeOffsetModel

from ledgepose.bench.geometry import run_bench


def use_models(xs: str | None = None, edges: str | None = None) -> None:
    """Make the geometry stage load these files in place of the shipped models."""
    est = sys.modules["ledgepose.geometry.estimate"]
    if xs:
        xs_model = CrossSectionModel.load(xs)
        est.default_cross_section_model = lambda: xs_model
    if edges:
        edge_model = EdgeOffsetModel.load(edges)
        est.default_edge_model = lambda: edge_model


def main() -> None:
    seed, n = int(sys.argv[1]), int(sys.argv[2])
    files = dict(a.split("=", 1) for a in sys.argv[3:])
    use_models(files.get("xs"), files.get("edges"))
    rep = run_bench(n=n, seed=seed, methods=("geometry",))
    s = rep["summary"]["geometry"]
    print(json.dumps({**files, "seed": seed, "n": n,
                      **{k: s[k] for k in ("success", "width_rel_err_p95",
                                           "orientation_err_deg_p95", "ms_per_crop_median")}}))


if __name__ == "__main__":
    main()
