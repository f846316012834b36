"""The geometry stage: line segments (LSD/FLD), collinear merging, the ledge pair search,
sub-pixel edge refinement and back-projection; :func:`estimate` runs them all.

Example::

    import ledgepose as lp
    pose = lp.geometry.estimate(frame, box=(x1, y1, x2, y2), camera=cam, altitude_m=3.0)
"""

from __future__ import annotations

from ledgepose.geometry.baselines import hough_baseline, paper_baseline
from ledgepose.geometry.edge_offsets import EdgeOffsetModel, correct_edges
from ledgepose.geometry.estimate import GeometryConfig, estimate
from ledgepose.geometry.merge import MergeConfig, merge_segments, merge_segments_greedy
from ledgepose.geometry.projection import (
    BackProjection,
    back_project,
    back_project_many,
    undistort_pixels,
)
from ledgepose.geometry.refine import RefineConfig, correct_wall_edge, fit_lines, refine_edges
from ledgepose.geometry.search import (
    LedgePair,
    SearchConfig,
    find_ledge,
    find_ledge_longest,
    find_ledges,
    pixel_width_range,
)
from ledgepose.geometry.segments import SegmentConfig, detect_segments

__all__ = [
    "estimate", "GeometryConfig",
    "detect_segments", "SegmentConfig",
    "merge_segments", "merge_segments_greedy", "MergeConfig",
    "find_ledge", "find_ledges", "find_ledge_longest", "pixel_width_range", "SearchConfig",
    "LedgePair",
    "refine_edges", "fit_lines", "correct_wall_edge", "RefineConfig",
    "correct_edges", "EdgeOffsetModel",
    "back_project", "back_project_many", "undistort_pixels", "BackProjection",
    "paper_baseline", "hough_baseline",
]
