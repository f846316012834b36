"""notebooks/04_landmarks_and_landing.ipynb runs top to bottom (small settings) with the shipped
landmark detector, and the simulated descent is tracked."""

from __future__ import annotations

import ast


def test_notebook_04_runs_and_tracks_the_descent(notebook_runner):
    nb = notebook_runner("04_landmarks_and_landing.ipynb", timeout_s=300)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 2  # brightness grid, tracked angles
    summary = ast.literal_eval(nb.cells[-1].outputs[-1]["data"]["text/plain"])
    assert summary["frames"] == 24
    assert summary["detections"] >= 16, summary  # 2 frames are blanked on purpose
    assert summary["tracked"] == 24 and summary["messages"] == 24
    assert summary["median_track_err_deg"] < 1.0, summary
