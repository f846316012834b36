from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from ledgepose.checks import as_numpy_frame
from ledgepose.io import (
    PALETTES,
    celsius_to_counts,
    counts_to_celsius,
    invert_palette,
    palette,
    read_frame,
    robust_normalize,
    to_scalar,
)


def _ramp(h=40, w=64):
    return np.tile(np.linspace(0, 1, w, dtype=np.float32), (h, 1))


def test_counts_round_trip():
    t = np.array([-20.0, 0.0, 21.37, 900.0])
    counts = celsius_to_counts(t)
    assert counts.dtype == np.uint16 and counts.tolist() == [800, 1000, 1214, 10000]
    assert np.allclose(counts_to_celsius(counts), [-20.0, 0.0, 21.4, 900.0])


def test_read_16bit_png_tiff_and_npy(tmp_path):
    frame = celsius_to_counts(20 + 10 * _ramp())
    cv2.imwrite(str(tmp_path / "a.png"), frame)
    cv2.imwrite(str(tmp_path / "a.tiff"), frame)
    np.save(tmp_path / "a.npy", 20 + 10 * _ramp())
    for name in ("a.png", "a.tiff"):
        got = read_frame(tmp_path / name)
        assert got.dtype == np.uint16 and np.array_equal(got, frame)
    npy = read_frame(tmp_path / "a.npy")
    assert npy.dtype == np.float32 and npy.shape == (40, 64)


@pytest.mark.parametrize("name", PALETTES)
def test_palette_export_inverts_to_scalar(tmp_path, name):
    truth = _ramp()
    idx = np.rint(truth * 255).astype(np.uint8)
    rgb = palette(name)[idx]
    cv2.imwrite(str(tmp_path / "x.png"), rgb[..., ::-1])
    got = read_frame(tmp_path / "x.png")
    assert got.shape == truth.shape and got.dtype == np.float32
    # monotone with temperature: far better than luminance for rainbow-like maps
    assert np.corrcoef(got.ravel(), truth.ravel())[0, 1] > 0.99
    assert np.abs(got - truth).mean() < 0.02


def test_palette_inversion_beats_luminance_on_rainbow():
    truth = _ramp()
    rgb = palette("rainbow")[np.rint(truth * 255).astype(np.uint8)]
    scalar, name = invert_palette(rgb)
    lum = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) / 255.0
    assert name == "rainbow"
    assert abs(np.corrcoef(scalar.ravel(), truth.ravel())[0, 1]) > 0.99
    assert abs(np.corrcoef(lum.ravel(), truth.ravel())[0, 1]) < 0.9


def test_grey_rgb_jpeg_is_one_channel(tmp_path):
    grey = np.rint(_ramp() * 255).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "g.png"), np.dstack([grey] * 3))
    got = read_frame(tmp_path / "g.png")
    assert got.dtype == np.uint8 and np.array_equal(got, grey)


def test_photo_falls_back_to_luminance():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (30, 30, 3), dtype=np.uint8)
    _, name = invert_palette(rgb)
    assert name == "luminance"


@pytest.mark.parametrize("setup, match", [
    (lambda p: None, "not found"),
    (lambda p: p.write_bytes(b""), "empty"),
    (lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00garbage"), "could not decode"),
    (lambda p: p.write_text("hello, not an image"), "could not decode"),
])
def test_unreadable_files_name_the_path(tmp_path, setup, match):
    path = tmp_path / "bad.png"
    setup(path)
    with pytest.raises(ValueError, match=match) as info:
        read_frame(path)
    assert "bad.png" in str(info.value)


def test_truncated_png(tmp_path):
    frame = celsius_to_counts(20 + 10 * _ramp(100, 100))
    ok, buf = cv2.imencode(".png", frame)
    (tmp_path / "t.png").write_bytes(buf.tobytes()[: len(buf) // 2])
    with pytest.raises(ValueError, match="t.png"):
        read_frame(tmp_path / "t.png")


def test_nan_only_and_wrong_shape_npy(tmp_path):
    np.save(tmp_path / "nan.npy", np.full((10, 10), np.nan, np.float32))
    with pytest.raises(ValueError, match="no finite values"):
        read_frame(tmp_path / "nan.npy")
    np.save(tmp_path / "cube.npy", np.zeros((4, 5, 6, 7), np.float32))
    with pytest.raises(ValueError, match=r"shape \(4, 5, 6, 7\)"):
        read_frame(tmp_path / "cube.npy")
    (tmp_path / "x.bmp").write_bytes(b"BM")
    with pytest.raises(ValueError, match="unsupported frame file type"):
        read_frame(tmp_path / "x.bmp")


@pytest.mark.parametrize("bad, exc, match", [
    ([[1, 2], [3, 4]], TypeError, "numpy array or torch tensor, got list"),
    (np.zeros((5, 5), bool), TypeError, "unsupported dtype bool"),
    (np.zeros((5, 5), np.complex64), TypeError, "unsupported dtype complex64"),
    (np.zeros((0, 5), np.uint8), ValueError, "empty"),
    (np.zeros((5, 5, 4), np.uint8), ValueError, r"\(5, 5, 4\)"),
    (np.full((5, 5), np.inf), ValueError, "no finite"),
])
def test_frame_checks(bad, exc, match):
    with pytest.raises(exc, match=match):
        as_numpy_frame(bad, "frame")


def test_torch_chw_frames_accepted():
    t = torch.rand(3, 20, 30)
    assert as_numpy_frame(t).shape == (20, 30, 3)
    assert as_numpy_frame(torch.rand(1, 20, 30)).shape == (20, 30)


def test_to_scalar_rejects_float_rgb():
    with pytest.raises(TypeError, match="uint8 RGB"):
        to_scalar(np.full((10, 10, 3), 0.5, np.float32))


def test_robust_normalize():
    x = _ramp() * 100
    x[0, 0] = 1e6  # a hot outlier does not squash the range
    out = robust_normalize(x)
    assert out.dtype == np.float32 and out.min() == 0 and out.max() == 1
    assert 0.4 < out[20, 32] < 0.6
    assert not robust_normalize(np.ones((5, 5))).any()
    y = x.copy()
    y[1, 1] = np.nan
    assert robust_normalize(y)[1, 1] == 0


def test_percentiles_equal_numpy_exactly():
    from ledgepose.io import percentiles

    rng = np.random.default_rng(3)
    for k in range(400):
        n = int(rng.integers(1, 3000))
        dt = (np.float32, np.float64, np.uint16, np.uint8)[k % 4]
        x = (rng.normal(500, 100, n) if dt in (np.float32, np.float64)
             else rng.integers(0, 250, n)).astype(dt)
        q = (0.0, 1.0, float(rng.uniform(0, 100)), 99.0, 100.0)
        want, got = np.percentile(x, q), percentiles(x, q)
        assert got.dtype == want.dtype and np.array_equal(got, want), (dt, n)
    for n in (1, 2, 65_536, 150_001):  # a large crop's pixels, with ties; the input unchanged
        x = np.round(rng.normal(3000, 200, n) * 4).astype(np.float32) / 4
        keep = x.copy()
        q = (1.0, 50.0, 99.0)
        assert np.array_equal(percentiles(x, q), np.percentile(x, q)) and np.array_equal(x, keep)
    with pytest.raises(ValueError, match="empty"):
        percentiles(np.zeros(0), (1.0,))


def test_percentiles_of_large_arrays_are_numpys():
    """On large arrays (a crop's pixels) with ties, skewed, sorted and strided data, the
    selection gives NumPy's numbers; a NaN gives NumPy's NaN."""
    from ledgepose.io import percentiles

    rng = np.random.default_rng(11)
    n = 20_000
    cases = {
        "normal": rng.normal(3000, 200, n).astype(np.float32),
        "few values": rng.integers(0, 4, n).astype(np.float32),  # ties at every bound
        "constant": np.full(n, 7.0),
        "sorted": np.sort(rng.normal(0, 1, n)),
        "reversed": np.sort(rng.normal(0, 1, n))[::-1].copy(),
        "skewed": rng.exponential(1.0, n) ** 4,
        "uint16": rng.integers(0, 2**14, n).astype(np.uint16),
        "outliers": np.concatenate([np.zeros(n - 300), rng.normal(1e4, 1, 300)]),
    }
    for sign in (-1.0, 1.0):  # the extremes at a regular stride
        x = np.zeros(n)
        x[:: n // 2048] = sign * np.arange(1, len(x[:: n // 2048]) + 1)
        cases[f"strided {sign:+.0f}"] = x
    for name, x in cases.items():
        for size in (8_192, 9_001, n):
            v = x[:size]
            for q in ((1.0, 99.0), (0.0, 100.0), (0.5, 99.5), (4.9, 95.1), (1.0,), (99.0,),
                      (10.0, 90.0), (1.0, 50.0, 99.0)):
                assert np.array_equal(percentiles(v, q), np.percentile(v, q)), (name, size, q)
    y = cases["normal"].copy()
    y[5] = np.nan
    assert np.isnan(percentiles(y, (1.0, 99.0))).all()
