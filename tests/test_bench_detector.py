"""The detector bench's groups: axis deviation bins, and evaluate_samples reporting them; the
command's score threshold."""

from __future__ import annotations

import json
import math

import pytest

from ledgepose.bench.detector import axis_group, evaluate_samples, render_samples
from ledgepose.detector import LedgeDetector, weights_dir


@pytest.mark.parametrize("angle, group", [
    (0.0, "axis:0-5"), (4.9, "axis:0-5"), (175.5, "axis:0-5"), (92.0, "axis:0-5"),
    (5.0, "axis:5-15"), (80.0, "axis:5-15"), (15.0, "axis:15-30"), (110.0, "axis:15-30"),
    (30.0, "axis:30-45"), (45.0, "axis:30-45"), (135.0, "axis:30-45"), (-3.0, "axis:0-5"),
])
def test_axis_group_bins_the_distance_to_the_nearest_image_axis(angle, group):
    assert axis_group(angle) == group


def test_evaluate_samples_reports_axis_groups_of_main_ledges():
    samples = render_samples(50, 0, 0)[38:]  # frames 45..49 are the negatives
    rep = evaluate_samples(LedgeDetector.from_pretrained(runtime="onnx", threads=1), samples)
    axis = {k: v for k, v in rep.items() if k.startswith("axis:")}
    bins = ["axis:0-5", "axis:5-15", "axis:15-30", "axis:30-45"]
    assert list(axis) == [b for b in bins if b in axis]  # in the order of their bounds
    ledges = [s for s in samples if len(s.boxes)]
    assert sum(v["n_frames"] for v in axis.values()) == len(ledges) < len(samples)
    for name, m in axis.items():
        want = sum(axis_group(s.angles[0]) == name for s in ledges)
        assert m["n_frames"] == m["n_gt"] == want and m["n_negative"] == 0
        assert math.isnan(m["fp_per_negative"]) and 0.0 <= m["recall"] <= 1.0


def test_cli_threshold_defaults_to_the_shipped_manifests_also_for_weights(tmp_path, capsys):
    """A training run's ``--weights`` is benched at the shipped thresholds unless
    ``--threshold`` names another, so its recall and FP rows compare with the shipped row."""
    from ledgepose.bench.detector import cli

    shipped_thr = LedgeDetector.from_pretrained(runtime="torch").config.score_threshold
    tiny = ["--n", "2", "--clutter", "0", "--alt", "0", "--reps", "1", "--no-full-width",
            "--no-int8", "--threads", "1", "--json", str(tmp_path / "r.json")]
    weights = str(weights_dir() / "ledge_yolov2_w0.25.pt")
    for extra, thr in ((["--weights", weights], shipped_thr), (["--threshold", "0.6"], 0.6)):
        assert cli([*tiny, *extra]) == 0
        rep = json.loads((tmp_path / "r.json").read_text())
        assert rep["score_threshold"] == pytest.approx(thr)
        # the manifest's near-axis threshold applies either way
        assert (rep["axis_score_threshold"], rep["axis_window_deg"]) == (0.25, 10.0)
        assert f"threshold {thr}, 0.25 within 10 deg of an image axis)" in \
            capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli([*tiny, "--threshold", "1.5"])
    assert "--threshold must lie in (0, 1), got 1.5" in capsys.readouterr().err
