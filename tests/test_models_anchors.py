"""k-means anchors with the 1 - IoU distance."""

from __future__ import annotations

import numpy as np
import pytest
from ledgepose.models.anchors import kmeans_anchors, mean_best_iou, shape_iou


def test_shape_iou_by_hand():
    got = shape_iou(np.array([[2.0, 2.0]]), np.array([[2.0, 2.0], [1.0, 4.0], [4.0, 4.0]]))
    np.testing.assert_allclose(got, [[1.0, 2.0 / 6.0, 0.25]])


def test_kmeans_recovers_clusters():
    rng = np.random.default_rng(0)
    centres = np.array([[0.5, 4.0], [4.0, 0.5], [2.0, 2.0]])
    wh = np.concatenate([c * rng.uniform(0.95, 1.05, (200, 2)) for c in centres])
    anchors = kmeans_anchors(wh, k=3, seed=1)
    assert anchors.shape == (3, 2)
    # sorted by area; each true centre has an anchor within 5 %
    for c in centres:
        assert np.min(np.abs(anchors / c - 1).max(1)) < 0.05
    assert mean_best_iou(wh, anchors) > 0.9
    assert mean_best_iou(wh, anchors) > mean_best_iou(wh, anchors[:1])


@pytest.mark.parametrize("wh, k", [(np.ones((3, 2)), 5), (np.ones((10, 3)), 2),
                                   (-np.ones((10, 2)), 2), (np.full((10, 2), np.nan), 2)])
def test_kmeans_bad_input(wh, k):
    with pytest.raises(ValueError, match="wh"):
        kmeans_anchors(wh, k=k)
