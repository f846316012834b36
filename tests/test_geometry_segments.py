"""detect_segments: ground truth by construction, roi, blank images, bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ledgepose.geometry import SegmentConfig, detect_segments
from ledgepose.geometry._synthetic import draw_ledge
from ledgepose.geometry.lines import segment_angles_deg, segment_lengths


def _near_line(seg: np.ndarray, angle_deg: float, offset_px: float, center: tuple[float, float],
               tol_px: float = 1.5) -> np.ndarray:
    """Mask of segments lying on the line at ``offset_px`` from the centre along the normal."""
    a = np.radians(angle_deg)
    n = np.array([-np.sin(a), np.cos(a)])
    d1 = (seg[:, :2] - center) @ n - offset_px
    d2 = (seg[:, 2:] - center) @ n - offset_px
    return (np.abs(d1) < tol_px) & (np.abs(d2) < tol_px)


@pytest.mark.parametrize("detector", ["lsd", "fld", "lsd+fld"])
@pytest.mark.parametrize("angle", [0.0, 33.0, 90.0, 147.0])
def test_finds_both_edges_of_a_drawn_strip(detector: str, angle: float) -> None:
    img = draw_ledge((120, 160), angle_deg=angle, width_px=12.0, noise=0.005)
    seg = detect_segments(img, config=SegmentConfig(detector=detector))
    assert seg.dtype == np.float32 and seg.ndim == 2 and seg.shape[1] == 4
    long = seg[segment_lengths(seg.astype(np.float64)) > 30]
    ang = segment_angles_deg(long.astype(np.float64))
    d = np.abs((ang - angle + 90) % 180 - 90)
    assert (d < 1.0).sum() >= 2
    c = (79.5, 59.5)
    for off in (-6.0, 6.0):
        assert _near_line(long.astype(np.float64), angle, off, c).any(), f"edge at {off} missing"


def test_blank_image_gives_empty_array() -> None:
    for img in (np.zeros((40, 50), np.uint8), np.full((40, 50), 1234, np.uint16),
                np.full((40, 50), 0.3, np.float32)):
        out = detect_segments(img)
        assert out.shape == (0, 4) and out.dtype == np.float32


def test_roi_limits_search_and_keeps_frame_coordinates() -> None:
    img = draw_ledge((120, 160), angle_deg=90.0, width_px=10.0, center_px=(40.0, 59.5))
    full = detect_segments(img)
    assert len(full) >= 2
    right = detect_segments(img, roi=(80, 0, 159, 119))  # the strip is at u ~ 35..45
    assert right.shape == (0, 4)
    left = detect_segments(img, roi=(20, 10, 70, 110))
    assert len(left) >= 2
    u = left[:, [0, 2]]
    assert (u > 30).all() and (u < 50).all()  # frame coordinates, not crop coordinates


def test_inputs_uint16_rgb_and_tensor_agree() -> None:
    img = draw_ledge((100, 120), angle_deg=20.0, width_px=10.0, noise=0.0)
    counts = (1000 + img * 400).astype(np.uint16)
    a = detect_segments(counts)
    b = detect_segments(torch.from_numpy(img))
    rgb = np.repeat(np.rint(img * 255).astype(np.uint8)[..., None], 3, axis=2)
    c = detect_segments(rgb)
    for s in (a, b, c):
        assert len(s) >= 2


@pytest.mark.parametrize("bad, exc, word", [
    ("not an image", TypeError, "image"),
    (np.zeros((10, 10), bool), TypeError, "image"),
    (np.zeros((10, 10, 2), np.uint8), ValueError, "image"),
    (np.zeros((0, 10), np.uint8), ValueError, "image"),
    (np.full((10, 10), np.nan, np.float32), ValueError, "image"),
])
def test_bad_images_name_the_argument(bad: object, exc: type, word: str) -> None:
    with pytest.raises(exc, match=word):
        detect_segments(bad)


@pytest.mark.parametrize("roi, exc", [
    ((1, 2, 3), ValueError), ((5, 5, 1, 9), ValueError), ((0, 0, np.nan, 9), ValueError),
    ("abcd", TypeError),
])
def test_bad_roi(roi: object, exc: type) -> None:
    with pytest.raises(exc, match="roi"):
        detect_segments(np.zeros((20, 20), np.uint8), roi=roi)


def test_bad_detector_name() -> None:
    with pytest.raises(ValueError, match="detector"):
        SegmentConfig(detector="hough")


def test_grow_box_per_side_and_clipped_to_the_frame():
    from ledgepose.geometry.segments import grow_box

    box = (10.0, 20.0, 30.0, 60.0)   # 20 wide, 40 high
    assert grow_box(box, 0.5, (100, 100)) == (0.0, 0.0, 40.0, 80.0)
    assert grow_box(box, (0.5, 0.25, 0.0, 1.0), (100, 100)) == (0.0, 10.0, 30.0, 99.5)
    # clipped to the pixel edges of a 50 x 35 (W x H) frame
    assert grow_box(box, 1.0, (35, 50)) == (-0.5, -0.5, 49.5, 34.5)
    assert grow_box(box, 0.0, (100, 100)) == box
