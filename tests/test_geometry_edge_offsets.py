"""The learned near-edge offset: features follow the nadir side, the model's file round trip
and its errors, the shift applied to the near edge only and clipped, the shipped model on
drawn strips, the geometry stage's switch, and the trainer's command."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from ledgepose.geometry import estimate, refine_edges
from ledgepose.geometry._synthetic import draw_ledge, true_edges
from ledgepose.geometry.edge_offsets import (
    EdgeOffsetModel,
    correct_edges,
    default_edge_model,
    edge_offset_features,
    n_features,
    ship_edge_model,
)
from ledgepose.geometry.estimate import GeometryConfig


def _constant(value: float, hidden: int = 4) -> EdgeOffsetModel:
    """A model whose output is ``value`` whatever the features."""
    f = n_features()
    return EdgeOffsetModel(np.zeros(f), np.ones(f),
                           [(np.zeros((f, hidden)), np.zeros(hidden)),
                            (np.zeros((hidden, 1)), np.array([value]))])


def _strip(angle: float = 10.0, w: float = 12.0, wall: float = 0.0):
    pipes = ((w / 2 + wall / 2, wall, 0.55),) if wall else ()
    img = draw_ledge((120, 160), angle_deg=angle, width_px=w, ledge=0.3, roof=0.8,
                     ground=0.05, pipes=pipes, noise=0.002, blur_px=1.2)
    truth = true_edges(img.shape, angle, w)
    n = np.array([-np.sin(np.radians(angle)), np.cos(np.radians(angle))])
    return img, truth, n


def _offset(line: np.ndarray, truth: np.ndarray) -> float:
    """Mean signed normal offset of ``line``'s endpoints from the line ``truth``."""
    t = truth[2:] - truth[:2]
    t = t / np.linalg.norm(t)
    n = np.array([-t[1], t[0]])
    return float(np.mean([(line[:2] - truth[:2]) @ n, (line[2:] - truth[:2]) @ n]))


def test_features_follow_the_nadir_side() -> None:
    img, truth, n = _strip()
    centre = np.array([79.5, 59.5])
    x1, near1, out1 = edge_offset_features(img, truth, centre + 60 * n)
    x2, near2, out2 = edge_offset_features(img, truth, centre - 60 * n)
    assert x1.shape == (n_features(),) and x1.dtype == np.float32 and np.isfinite(x1).all()
    assert near1 != near2  # the edge facing the nadir point is the near one
    np.testing.assert_allclose(out1, out2)
    assert out1[0] @ out1[1] < -0.99  # the outward normals point away from each other
    # the nadir point between the edges is flagged
    x3, _, _ = edge_offset_features(img, truth, centre)
    assert x3[-1] == 1.0 and x1[-1] == 0.0


def test_correct_edges_moves_the_near_edge_only_and_clips() -> None:
    img, truth, n = _strip()
    nadir = np.array([79.5, 59.5]) + 60 * n
    _, near, out = edge_offset_features(img, truth, nadir)
    fixed, shift = correct_edges(img, truth, nadir, _constant(-1.0))
    assert shift == pytest.approx(-1.0)
    np.testing.assert_allclose(fixed[1 - near], truth[1 - near])
    np.testing.assert_allclose(fixed[near], truth[near] + np.tile(-out[near], 2), atol=1e-9)
    _, shift = correct_edges(img, truth, nadir, _constant(7.0), max_shift_px=2.0)
    assert shift == pytest.approx(2.0)


def test_model_file_round_trip_and_errors(tmp_path) -> None:
    m = _constant(0.25)
    p = tmp_path / "m.json"
    m.save(p)
    back = EdgeOffsetModel.load(p)
    x = np.random.default_rng(0).normal(size=(3, n_features()))
    np.testing.assert_allclose(back(x), m(x))
    with pytest.raises(ValueError, match="inconsistent shapes"):
        EdgeOffsetModel(np.zeros(5), np.ones(5), [(np.zeros((5, 1)), np.zeros(1))])
    d = json.loads(p.read_text())
    d["near_r"] = d["near_r"][:-1]
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="m.json.*feature layout"):
        EdgeOffsetModel.load(p)
    with pytest.raises(ValueError, match="nope.json"):
        EdgeOffsetModel.load(tmp_path / "nope.json")


def test_shipped_model_pulls_a_wall_broadened_edge_in() -> None:
    model = default_edge_model()
    assert model is not None, "the edge offset model is shipped"
    # a 2.5 px wall between the top's and the roof's temperature on the nadir side: the
    # refined edge lands outside the corner; the model moves it inwards, closer
    img, truth, n = _strip(wall=2.5)
    nadir = np.array([79.5, 59.5]) + 60 * n
    refined = refine_edges(img, truth).numpy()
    fixed, shift = correct_edges(img, refined, nadir, model)
    before, after = abs(_offset(refined[1], truth[1])), abs(_offset(fixed[1], truth[1]))
    assert before > 0.5 and after < before and shift < 0
    # no wall in view: it still moves the edge inwards a little (the renderer's walls are
    # often at the top's temperature, so a clean step may be a wall's foot: a learned
    # prior, see the module doc), but less than with the wall, and under 1 px
    img, truth, n = _strip()
    refined = refine_edges(img, truth).numpy()
    _, clean = correct_edges(img, refined, np.array([79.5, 59.5]) + 60 * n, model)
    assert shift < clean and abs(clean) < 1.0


def test_estimate_switch_and_debug() -> None:
    from ledgepose.synth.thermal import render_scene

    sc = render_scene(1_300_001, negative=False, camera_offset_m=1.0)
    t = sc.ledge
    on, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                       return_debug=True)
    off, dbg_off = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                            config=GeometryConfig(edge_offsets=False), return_debug=True)
    assert on is not None and off is not None
    assert "edge_shift_px" in dbg and "edge_shift_px" not in dbg_off
    np.testing.assert_allclose(dbg["edges_crop"], dbg_off["edges_crop"])
    assert dbg["crop_image"].ndim == 2 and dbg["crop_origin"].shape == (2,)
    # the shift is the width change (pixels), up to the edges' small angle difference
    assert on.width_px - off.width_px == pytest.approx(dbg["edge_shift_px"], abs=0.05)
    # no camera: no nadir point, nothing applied
    _, dbg_nc = estimate(sc.frame, t.box, return_debug=True)
    assert "edge_shift_px" not in dbg_nc


def test_trainer_cli_and_shipping(tmp_path, capsys, monkeypatch) -> None:
    import ledgepose.weights
    from ledgepose.train.edge_offsets import cli

    out = tmp_path / "e.json"
    assert cli(["--n", "24", "--seed", "1300000", "--val-n", "10", "--val-seed", "1300100",
                "--epochs", "3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| validation, 10 |" in text and "near-edge MAE" in text
    m = EdgeOffsetModel.load(out)
    v = m.meta["validation"]
    assert v["scenes"] == 10 and 0 <= v["success_before"] <= 1 and v["mae_before_px"] >= 0
    assert "--n 24" in m.meta["command"]
    assert cli(["--n", "3"]) == 2 and cli(["--workers", "0"]) == 2
    assert cli(["--out", str(tmp_path / "e.txt")]) == 2
    # shipping lists it; a damaged file then fails its sha256
    wdir = tmp_path / "w"
    wdir.mkdir()
    shutil.copyfile(ledgepose.weights.weights_dir() / "manifest.json", wdir / "manifest.json")
    dst = ship_edge_model(out, wdir)
    man = json.loads((wdir / "manifest.json").read_text())
    assert man["edge_offsets"]["file"] == dst.name and len(man["edge_offsets"]["sha256"]) == 64
    monkeypatch.setattr(ledgepose.weights, "weights_dir", lambda: wdir)
    default_edge_model.cache_clear()
    try:
        assert isinstance(default_edge_model(), EdgeOffsetModel)
        dst.write_text(dst.read_text().replace("0.", "1.", 1))
        default_edge_model.cache_clear()
        with pytest.raises(ValueError, match="sha256"):
            default_edge_model()
    finally:
        monkeypatch.undo()
        default_edge_model.cache_clear()


def test_save_or_ship(tmp_path) -> None:
    from ledgepose.weights import save_or_ship

    model = _constant(0.5)
    out = save_or_ship(model.save, tmp_path / "a" / "m.json", "edge_offsets.json", None)
    assert out == tmp_path / "a" / "m.json" and EdgeOffsetModel.load(out)(
        np.zeros(n_features())) == pytest.approx(0.5)
    shipped = []

    def ship(path):  # what ship_edge_model does, into tmp_path
        assert path.name == "edge_offsets.json" and path.is_file()
        dst = tmp_path / "shipped.json"
        shutil.copyfile(path, dst)
        shipped.append(dst)
        return dst

    assert save_or_ship(model.save, None, "edge_offsets.json", ship) == shipped[0]
    assert EdgeOffsetModel.load(shipped[0]).meta == model.meta
