"""notebooks/02_train_detector.ipynb runs top to bottom at tiny settings."""

from __future__ import annotations


def test_notebook_02_runs(notebook_runner):
    nb = notebook_runner("02_train_detector.ipynb", timeout_s=600)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "best validation AP50" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3  # frames, loss curve, detections
