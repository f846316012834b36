"""overlay_text: the width and orientation with their sigmas; draw_overlay draws it."""

from __future__ import annotations

import numpy as np

from ledgepose.overlay import draw_overlay, overlay_text
from ledgepose.types import LedgePose

EDGES = ((40.0, 50.0, 300.0, 210.0), (52.0, 40.0, 312.0, 200.0))


def test_overlay_text_with_and_without_metric_fields() -> None:
    metric = LedgePose(box=(30.0, 30.0, 320.0, 220.0), score=0.87, edges=EDGES,
                       orientation_deg=31.43, width_px=12.3, width_m=0.2013, yaw_deg=31.0,
                       center_m=(0.0, 0.0, 3.0), sigma_orientation_deg=0.061,
                       sigma_width_m=0.0021)
    assert overlay_text(metric) == "w 0.201+/-0.002 m  31.4+/-0.06 deg"
    flat = LedgePose(box=metric.box, score=0.5, edges=EDGES, orientation_deg=31.43,
                     width_px=12.3)
    assert overlay_text(flat) == "w 12.3 px  31.4 deg"
    frame = np.full((288, 382), 3000, np.uint16)
    img = draw_overlay(frame, metric)
    assert img.shape == (576, 764, 3) and img.dtype == np.uint8
    # the text is drawn at the bottom left: white pixels there
    assert (img[-30:, :200] == 255).all(axis=-1).any()
