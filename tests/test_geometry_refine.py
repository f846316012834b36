"""refine_edges: sub-pixel accuracy on drawn edges, better width than LSD alone, robust to
an occluder, gradcheck in float64 (image and lines), bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ledgepose.geometry import detect_segments, find_ledge, merge_segments, refine_edges
from ledgepose.geometry._synthetic import draw_ledge, true_edges


def _offsets(lines: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Signed normal offsets of both endpoints of each line from its true line, (2, 2)."""
    out = []
    for line, tr in zip(lines, truth, strict=True):
        t = tr[2:] - tr[:2]
        t = t / np.linalg.norm(t)
        n = np.array([-t[1], t[0]])
        out.append([(line[:2] - tr[:2]) @ n, (line[2:] - tr[:2]) @ n])
    return np.array(out)


def _width(lines: np.ndarray) -> float:
    t = lines[0, 2:] - lines[0, :2]
    t = t / np.linalg.norm(t)
    n = np.array([-t[1], t[0]])
    return abs((0.5 * (lines[1, :2] + lines[1, 2:]) - 0.5 * (lines[0, :2] + lines[0, 2:])) @ n)


@pytest.mark.parametrize("angle", [0.0, 20.0, 45.0, 110.0])
@pytest.mark.parametrize("width", [6.0, 15.0])
def test_moves_perturbed_lines_onto_true_edges(angle: float, width: float) -> None:
    img = draw_ledge((120, 160), angle_deg=angle, width_px=width, noise=0.002, seed=3)
    truth = true_edges(img.shape, angle, width)
    start = truth.copy()
    for k, dd in enumerate((0.9, -0.7)):
        t = truth[k, 2:] - truth[k, :2]
        n = np.array([-t[1], t[0]]) / np.linalg.norm(t)
        start[k] += np.tile(n * dd, 2)
    out = refine_edges(img, start)
    assert isinstance(out, torch.Tensor) and out.shape == (2, 4)
    assert np.abs(_offsets(out.numpy(), truth)).max() < 0.08


def test_improves_width_over_lsd() -> None:
    # LSD's segments sit off the gradient maximum of narrow, blurred strips (width too large)
    errs_lsd, errs_ref = [], []
    for k, angle in enumerate((3.0, 8.0, 84.0, 93.0, 176.0)):
        w = 4.5 + 0.8 * k
        img = draw_ledge((120, 160), angle_deg=angle, width_px=w, noise=0.005, seed=k,
                         blur_px=1.4)
        pair = find_ledge(merge_segments(detect_segments(img)), None, (3.0, 30.0), image=img)
        assert pair is not None
        errs_lsd.append(abs(_width(pair.edges) - w))
        errs_ref.append(abs(_width(refine_edges(img, pair.edges).numpy()) - w))
    assert np.mean(errs_ref) < 0.5 * np.mean(errs_lsd)


def test_occluder_on_the_edge_is_ignored() -> None:
    img = draw_ledge((120, 160), angle_deg=15.0, width_px=12.0, noise=0.005)
    img[40:60, 60:75] = 1.0  # a hot box over part of the first edge
    truth = true_edges(img.shape, 15.0, 12.0, half_length_px=60.0)
    out = refine_edges(img, truth + 0.3).numpy()
    assert np.abs(_offsets(out, truth)).max() < 0.25


def test_details_and_uncertainty() -> None:
    img = draw_ledge((120, 160), angle_deg=30.0, width_px=10.0, noise=0.06)
    truth = true_edges(img.shape, 30.0, 10.0)
    lines, det = refine_edges(img, truth, return_details=True)
    assert det["points"].shape == (2, 24, 2) and det["weights"].shape == (2, 24)
    sig = det["endpoint_sigma_px"]
    assert sig.shape == (2,) and (sig > 0).all() and (sig < 0.5).all()
    quiet = refine_edges(draw_ledge((120, 160), angle_deg=30.0, width_px=10.0, noise=0.002),
                         truth, return_details=True)[1]["endpoint_sigma_px"]
    assert (quiet <= sig).all() and quiet.max() < sig.max()


def test_gradcheck_image_and_lines_float64() -> None:
    img = torch.tensor(draw_ledge((32, 40), angle_deg=25.0, width_px=8.0, noise=0.0,
                                  blur_px=1.2), dtype=torch.float64, requires_grad=True)
    lines = torch.tensor(true_edges((32, 40), 25.0, 8.0, half_length_px=12.0) + 0.2,
                         dtype=torch.float64, requires_grad=True)
    from ledgepose.geometry import RefineConfig

    cfg = RefineConfig(n_along=8, half_window_px=(2.0,))
    # fast_mode: random projections of the Jacobian (1280 image inputs)
    assert torch.autograd.gradcheck(lambda x: refine_edges(x, lines.detach(), cfg), (img,),
                                    eps=1e-6, atol=1e-5, fast_mode=True)
    assert torch.autograd.gradcheck(lambda x: refine_edges(img.detach(), x, cfg), (lines,),
                                    eps=1e-6, atol=1e-5)


@pytest.mark.parametrize("image, lines, exc, word", [
    (np.zeros((20, 20)), np.zeros((2, 3)), ValueError, "lines"),
    (np.zeros((20, 20)), np.full((2, 4), np.nan), ValueError, "lines"),
    (np.zeros((20, 20, 3), np.uint8), np.ones((2, 4)), ValueError, "image"),
    ("img", np.ones((2, 4)), TypeError, "image"),
    (torch.zeros(2, 3, 20, 20), np.ones((2, 4)), ValueError, "image"),
])
def test_bad_inputs(image: object, lines: object, exc: type, word: str) -> None:
    with pytest.raises(exc, match=word):
        refine_edges(image, lines)


def test_wall_correction_moves_the_nadir_edge_to_the_corner() -> None:
    from ledgepose.geometry import correct_wall_edge

    # a 2.5 px wall at a temperature between the top's and the roof's, on the roof side,
    # with the image centre (nadir) beyond it: refine lands between corner and wall foot
    w, angle = 12.0, 10.0
    img = draw_ledge((120, 160), angle_deg=angle, width_px=w, ledge=0.3, roof=0.8, ground=0.05,
                     pipes=((w / 2 + 1.25, 2.5, 0.55),), noise=0.002, blur_px=1.2)
    truth = true_edges(img.shape, angle, w)
    refined = refine_edges(img, truth).numpy()
    n = np.array([-np.sin(np.radians(angle)), np.cos(np.radians(angle))])
    nadir = np.array([79.5, 59.5]) + 60.0 * n
    before = np.abs(_offsets(refined, truth))[1].max()
    fixed = correct_wall_edge(img, refined, nadir)
    after = np.abs(_offsets(fixed, truth))[1].max()
    assert before > 0.5 and after < 0.5 * before
    np.testing.assert_allclose(fixed[0], refined[0])  # the far edge is left alone
    # camera straight above the strip: nothing to correct
    np.testing.assert_allclose(correct_wall_edge(img, refined, (79.5, 59.5)), refined)
