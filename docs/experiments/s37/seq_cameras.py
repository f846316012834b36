"""Tracker settings on several collected sets at once (right / wrong shares of the frames):
the Optris tuning sequences (`seq_collect.py` output) and other cameras' bench reports
(`ledgepose bench track --preset NAME --json`).

usage: python seq_cameras.py NAME=FILE.json [NAME=FILE.json ...]
       e.g. opt51=seq_5100000.json opt52=seq_5200000.json lep54=bt_lepton.json
"""

from __future__ import annotations

import itertools
import json
import sys
from dataclasses import replace

from ledgepose.bench.track import score_rows
from ledgepose.track import TrackerConfig

THRESHOLD = 0.5008  # the shipped verifier's, for sets collected without it


def main() -> None:
    sets = {}
    for arg in sys.argv[1:]:
        name, path = arg.split("=", 1)
        d = json.load(open(path))
        d = d["data"] if isinstance(d, dict) else d
        for s in d:
            s.setdefault("threshold", THRESHOLD)
        sets[name] = d
    base = TrackerConfig()
    cfgs: dict[str, TrackerConfig | None] = {"alone": None, "shipped": base}
    for me, sc, dr in itertools.product((0.0, 1.0), (1.5, 3.0), (1e-5, 1e-3)):
        cfgs[f"min_ev {me} sigma {sc} drift {dr:g}"] = replace(
            base, min_evidence=me, sigma_scale=sc, width_drift=dr)
    res = {n: score_rows(d, cfgs) for n, d in sets.items()}
    for c in cfgs:
        print(f"{c:36s}", "  ".join(f"{n} {res[n][c]['right']:.3f}/{res[n][c]['wrong']:.3f}"
                                     for n in sets))


if __name__ == "__main__":
    main()
