"""Baselines the geometry benchmark measures against, in the same crop and with the same
width range and back-projection as :func:`ledgepose.geometry.estimate`:

* :func:`paper_baseline` -- the paper read literally: LSD on the normalised crop, one greedy
  merge pass (longest first), Algorithm 1 with "choose the longest", no refinement.
* :func:`hough_baseline` -- the textbook alternative: Canny + ``cv2.HoughLinesP`` (which
  returns ``None`` when it finds nothing; handled), the same greedy merge and longest pair.

Both return :class:`ledgepose.LedgePose` or ``None`` like ``estimate``; their ``score`` is
1.0 (they have no confidence).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import torch
from ledgepose.geometry.estimate import (
    GeometryConfig,
    _poses,
    _width_range,
    check_inputs,
    prepare_crop,
)
from ledgepose.geometry.merge import merge_segments_greedy
from ledgepose.geometry.projection import undistort_pixels
from ledgepose.geometry.search import LedgePair, find_ledge_longest
from ledgepose.geometry.segments import SegmentConfig, detect_segments

from ledgepose.types import LedgePose

__all__ = ["HoughConfig", "paper_baseline", "hough_baseline", "PAPER_SEGMENTS"]

# LSD exactly as OpenCV ships it (the paper tunes nothing)
PAPER_SEGMENTS = SegmentConfig(detector="lsd", lsd_quant=2.0)


@dataclass(frozen=True)
class HoughConfig:
    """Settings of :func:`hough_baseline` (Canny on the 0-255 normalised crop).

    Attributes:
        canny_low, canny_high: hysteresis thresholds.
        rho_px, theta_deg: accumulator resolution.
        votes: accumulator threshold.
        min_length_px, max_gap_px: ``HoughLinesP`` segment length and gap.
    """

    canny_low: float = 40.0
    canny_high: float = 100.0
    rho_px: float = 1.0
    theta_deg: float = 0.5
    votes: int = 20
    min_length_px: float = 10.0
    max_gap_px: float = 4.0


def _finish(crop: np.ndarray, lines: np.ndarray, origin: np.ndarray, box: tuple[float, ...],
            camera: Any, alt: float | None, attitude_deg: Any, cfg: GeometryConfig
            ) -> LedgePose | None:
    merged = merge_segments_greedy(lines, cfg.merge)
    pair = find_ledge_longest(merged, _width_range(camera, alt, cfg.search),
                              cfg.search.delta_max_deg)
    if pair is None:
        return None
    raw = torch.as_tensor(pair.edges + np.tile(origin, 2))
    und = raw if camera is None else undistort_pixels(raw.reshape(4, 2), camera).reshape(2, 4)
    pair = LedgePair(pair.edges, pair.index, 1.0, pair.width_px, pair.orientation_deg)
    sig = torch.full((2,), cfg.unrefined_sigma_px, dtype=torch.float64)
    return _poses(box, [pair], und[None], sig[None], camera, alt, attitude_deg, cfg)[0][0]


def paper_baseline(frame: Any, box: Any, camera: Any = None, altitude_m: float | None = None,
                   attitude_deg: Any = None, config: GeometryConfig | None = None
                   ) -> LedgePose | None:
    """LSD -> greedy merge -> longest pair (Algorithm 1 literally) -> back-projection."""
    cfg = config or GeometryConfig()
    img, box_t, alt = check_inputs(frame, box, camera, altitude_m, attitude_deg, None)
    crop, bounds = prepare_crop(img, box_t, cfg)
    if not crop.size:
        return None
    seg = detect_segments(crop, None, PAPER_SEGMENTS)
    return _finish(crop, seg, np.array(bounds[:2], np.float64), box_t, camera, alt,
                   attitude_deg, cfg)


def hough_baseline(frame: Any, box: Any, camera: Any = None, altitude_m: float | None = None,
                   attitude_deg: Any = None, config: GeometryConfig | None = None,
                   hough: HoughConfig | None = None) -> LedgePose | None:
    """Canny + HoughLinesP -> greedy merge -> longest pair -> back-projection."""
    cfg = config or GeometryConfig()
    hc = hough or HoughConfig()
    img, box_t, alt = check_inputs(frame, box, camera, altitude_m, attitude_deg, None)
    crop, bounds = prepare_crop(img, box_t, cfg)
    if not crop.size:
        return None
    img8 = np.rint(crop * 255).astype(np.uint8)
    edges = cv2.Canny(img8, hc.canny_low, hc.canny_high, L2gradient=True)
    found = cv2.HoughLinesP(edges, hc.rho_px, np.radians(hc.theta_deg), hc.votes,
                            minLineLength=hc.min_length_px, maxLineGap=hc.max_gap_px)
    lines = np.zeros((0, 4), np.float64) if found is None else \
        np.asarray(found, np.float64).reshape(-1, 4)
    return _finish(crop, lines, np.array(bounds[:2], np.float64), box_t, camera, alt,
                   attitude_deg, cfg)
