"""The detector bench's groups: axis deviation bins, and evaluate_samples reporting them."""

from __future__ import annotations

import math

import pytest

from ledgepose.bench.detector import axis_group, evaluate_samples, render_samples
from ledgepose.detector import LedgeDetector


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
