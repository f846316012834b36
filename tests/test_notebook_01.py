"""notebooks/01_geometry.ipynb runs top to bottom on small settings: one rendered frame through
every geometry step, with its pictures, and a pose close to the truth."""

from __future__ import annotations

import ast


def test_notebook_01_runs_every_step(notebook_runner):
    nb = notebook_runner("01_geometry.ipynb", timeout_s=300)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 4  # frame, segments + merged, pair + refined, overlay
    summary = ast.literal_eval(nb.cells[-1].outputs[-1]["data"]["text/plain"])
    assert summary["found"] and summary["n_segments"] >= summary["n_merged"] >= 2
    assert summary["orientation_err_deg"] < 2.0
    assert summary["width_rel_err"] < 0.10
