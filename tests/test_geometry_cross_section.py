"""The cross-section re-ranking: the profile of a drawn band (where it steps, the nadir
side first, what lies outside the crop), line offsets and pair angles, the model's scores
and file, the re-ranking rule, the geometry stage's switch, and the trainer's command."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from ledgepose.geometry.cross_section import (
    CHANNELS,
    PROFILE_BINS,
    CrossSectionModel,
    cross_section,
    default_cross_section_model,
    line_offsets,
    pair_angle_deg,
    rerank_order,
    ship_cross_section_model,
)
from ledgepose.geometry.estimate import GeometryConfig, estimate
from ledgepose.models.cross_section_net import CrossSectionNet

_HALF = PROFILE_BINS // 2


def _band(rows: tuple[int, int] = (40, 52), shape: tuple[int, int] = (100, 120)) -> np.ndarray:
    img = np.full(shape, 0.2, np.float32)
    img[rows[0]:rows[1]] = 0.9
    return img


def test_profile_of_a_drawn_band() -> None:
    prof, n = cross_section(_band(), (60.0, 50.0), 0.0)
    assert prof.shape == (len(CHANNELS), PROFILE_BINS) and prof.dtype == np.float32
    np.testing.assert_allclose(n, [0.0, 1.0], atol=1e-12)
    med = prof[CHANNELS.index("median")]
    # offset d is row 50 + d: the band (rows 40..51) is bright, the rest dark
    assert med[_HALF - 5] > med[_HALF - 20] + 0.9 and med[_HALF + 5] < med[_HALF - 5] - 0.9
    inside_band = med[_HALF - 10:_HALF + 2]
    assert np.ptp(inside_band) < 1e-3
    assert med[_HALF - 11] < inside_band[0] - 0.9 and med[_HALF + 2] < inside_band[0] - 0.9
    # rows beyond the crop: nothing sampled, every channel 0 there
    inside = prof[CHANNELS.index("inside")]
    assert inside[_HALF] > 0.5 and inside[0] == 0.0 and inside[-1] == 0.0
    assert np.all(prof[:, 0] == 0.0)
    # a uniform band's lines have no texture
    assert prof[CHANNELS.index("std"), _HALF - 5] < 1e-3


def test_profile_runs_from_the_nadir_side() -> None:
    img = _band()
    plain, n = cross_section(img, (60.0, 50.0), 0.0, nadir_px=(60.0, -200.0))  # above
    flipped, nf = cross_section(img, (60.0, 50.0), 0.0, nadir_px=(60.0, 300.0))  # below
    np.testing.assert_allclose(n, [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(nf, [0.0, -1.0], atol=1e-12)
    # offset d below is offset -d above: index i <-> PROFILE_BINS - i
    np.testing.assert_allclose(flipped[:, 1:], plain[:, :0:-1], atol=1e-5)


def test_bad_profile_input() -> None:
    with pytest.raises(ValueError, match="image must be"):
        cross_section(np.zeros((5,), np.float32), (0, 0), 0.0)


def test_line_offsets_and_pair_angle() -> None:
    lines = np.array([[0.0, 52.0, 100.0, 52.0], [10.0, 40.0, 90.0, 40.0]])
    np.testing.assert_allclose(line_offsets(lines, (60.0, 50.0), (0.0, 1.0)), [-10.0, 2.0])
    np.testing.assert_allclose(line_offsets(lines, (60.0, 50.0), (0.0, -1.0)), [-2.0, 10.0])
    # directions of 179 and 1 deg are 0 deg apart from 0, not 90
    a = np.radians([179.0, 1.0])
    e = np.stack([np.zeros(2), np.zeros(2), np.cos(a), np.sin(a)], axis=1)
    assert min(pair_angle_deg(e), 180.0 - pair_angle_deg(e)) < 1e-6
    assert pair_angle_deg([[0, 0, 1, 1], [5, 0, 6, 1]]) == pytest.approx(45.0)


class _Peaks(torch.nn.Module):
    """Logits peaked at two fixed offsets, whatever the profile."""

    def __init__(self, first: float, second: float) -> None:
        super().__init__()
        self.config = {"in_channels": len(CHANNELS), "width": 1, "dilations": []}
        z = torch.full((2, PROFILE_BINS), -20.0)
        z[0, int(first) + _HALF] = 0.0
        z[1, int(second) + _HALF] = 0.0
        self.register_buffer("z", z)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.z.expand(len(x), -1, -1)


def test_pair_scores() -> None:
    model = CrossSectionModel(_Peaks(-10, 2), runtime="torch")
    lp = model.log_probs(np.zeros((1, len(CHANNELS), PROFILE_BINS), np.float32))[0]
    s = model.pair_scores(lp, np.array([[-10.0, 2.0], [-10.0, 3.0], [-9.5, 2.0],
                                        [-10.0, 500.0], [np.nan, np.nan]]))
    assert s[0] == pytest.approx(0.0, abs=1e-6)
    assert s[1] < -15 and -11 < s[2] < -9  # half-way to the next offset: half the drop
    assert s[3] == -np.inf and s[4] == -np.inf


def _edges(rows: tuple[float, float]) -> np.ndarray:
    return np.array([[5.0, rows[0], 115.0, rows[0]], [5.0, rows[1], 115.0, rows[1]]])


def test_rerank_rule() -> None:
    img = _band()
    box = (0.0, 0.0, 119.0, 100.0)  # centre (59.5, 50)
    cands = [_edges((30, 40)), _edges((40, 52)), _edges((52, 70))]
    model = CrossSectionModel(_Peaks(-10, 2), rank_weight=1.0, runtime="torch")
    order, info = rerank_order(img, cands, box, None, model)
    assert order[0] == 1 and info["order"] == order and sorted(order) == [0, 1, 2]
    assert info["profile"].shape == (len(CHANNELS), PROFILE_BINS)
    np.testing.assert_allclose(info["offsets"][1], [-10.0, 2.0])
    # a heavy rank weight keeps the search's order
    model.rank_weight = 100.0
    assert rerank_order(img, cands, box, None, model)[0] == [0, 1, 2]
    # the search's first candidate outside the profile: its order is kept
    model.rank_weight = 0.0
    far = [_edges((300, 310)), *cands[1:]]
    assert rerank_order(img, far, box, None, model)[0] == [0, 1, 2]
    # another candidate outside it goes behind the others
    order, info = rerank_order(img, [cands[0], _edges((300, 310)), cands[1]], box, None, model)
    assert order == [2, 0, 1] and info["scores"][1] == -np.inf
    # one candidate: nothing to do
    assert rerank_order(img, cands[:1], box, None, model)[0] == [0]


def test_search_takes_the_new_order() -> None:
    """``find_ledges(reorder=...)``: the candidates in the order given, the first ``k``
    finished, each further one only within the ranker's gap of the new first."""
    from ledgepose.geometry.search import SearchConfig, find_ledges

    img = _band()
    lines = np.array([_edges((30, 40))[0], *_edges((40, 52)), _edges((52, 70))[1]],
                     np.float32)
    cfg = SearchConfig(alternative_max_gap=np.inf)
    base = find_ledges(lines, cfg, (5.0, 30.0), image=img, box=(0, 0, 119, 100), k=3)
    assert len(base) == 3
    seen = []

    def reverse(edges, factors):
        seen.append(len(edges))
        assert all(len(v) == len(edges) for v in factors.values())
        assert {"hand", "width_px", "orientation_deg", "contrast"} <= set(factors)
        return list(range(len(edges)))[::-1]

    rev = find_ledges(lines, cfg, (5.0, 30.0), image=img, box=(0, 0, 119, 100), k=2,
                      reorder=reverse, reorder_k=3)
    assert seen == [3] and len(rev) == 2
    assert [p.index for p in rev] == [base[2].index, base[1].index]


def test_model_file(tmp_path) -> None:
    net = CrossSectionNet(len(CHANNELS), 8, (1, 2))
    model = CrossSectionModel(net, 1.5, 6, {"command": "x"})
    path = tmp_path / "m.pt"
    model.save(path)
    back = CrossSectionModel.load(path)
    assert back.rank_weight == 1.5 and back.candidates == 6 and back.meta == {"command": "x"}
    x = np.random.default_rng(0).normal(size=(3, len(CHANNELS), PROFILE_BINS)).astype(np.float32)
    np.testing.assert_allclose(back.log_probs(x), model.log_probs(x), atol=1e-6)
    assert np.allclose(np.exp(back.log_probs(x)).sum(-1), 1.0)
    # onnxruntime (the default) and torch agree
    torch_model = CrossSectionModel(net, runtime="torch")
    np.testing.assert_allclose(model.log_probs(x), torch_model.log_probs(x), atol=1e-4)
    assert model.runtime == "onnx" and model._runner is not None
    with pytest.raises(ValueError, match="runtime"):
        CrossSectionModel(net, runtime="gpu")
    with pytest.raises(ValueError, match="not found"):
        CrossSectionModel.load(tmp_path / "none.pt")
    torch.save({"kind": "other"}, tmp_path / "o.pt")
    with pytest.raises(ValueError, match="is not a cross-section model"):
        CrossSectionModel.load(tmp_path / "o.pt")
    d = torch.load(path, weights_only=True)
    d["bins"] = 64
    torch.save(d, tmp_path / "b.pt")
    with pytest.raises(ValueError, match="trained on profiles"):
        CrossSectionModel.load(tmp_path / "b.pt")
    with pytest.raises(ValueError, match=r"expected \(B, 6, L\)"):
        net(torch.zeros(1, 3, 10))


def test_config_checks() -> None:
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="cross_section_candidates"):
            GeometryConfig(cross_section_candidates=bad)


def test_geometry_stage_switch(monkeypatch) -> None:
    """With a model, the stage re-ranks and records it; off, or with none shipped, not."""
    import sys

    from ledgepose.synth.thermal import render_scene, scene_seed

    est_mod = sys.modules["ledgepose.geometry.estimate"]  # the package exports the function

    sc = render_scene(scene_seed(7, 3), negative=False)
    t = sc.ledge
    off, dbg_off = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                            config=GeometryConfig(cross_section=False), return_debug=True)
    assert "cross_section" not in dbg_off and len(dbg_off["box_crop"]) == 4
    model = CrossSectionModel(_Peaks(-5, 5), rank_weight=0.0, candidates=5, runtime="torch")
    monkeypatch.setattr(est_mod, "default_cross_section_model", lambda: model)
    on, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                       config=GeometryConfig(alternatives=2), return_debug=True)
    assert on is not None and off is not None
    info = dbg["cross_section"]
    assert len(info["order"]) == len(info["scores"]) <= 5
    assert len(dbg["alternatives"]) <= 1
    monkeypatch.setattr(est_mod, "default_cross_section_model", lambda: None)
    again = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m)
    assert again.width_px == pytest.approx(off.width_px)


def test_trainer_cli_and_shipping(tmp_path, capsys, monkeypatch) -> None:
    import ledgepose.weights
    from ledgepose.train.cross_section import cli

    out = tmp_path / "x.pt"
    assert cli(["--n", "16", "--seed", "1300000", "--detector-n", "6", "--detector-seed",
                "1300200", "--val-n", "10", "--val-seed", "1300100", "--val-detector-n", "3",
                "--val-detector-seed", "1300300", "--epochs", "2", "--candidates", "4",
                "--width", "8", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| true | 10 |" in text and "rank weight" in text
    m = CrossSectionModel.load(out)
    v = m.meta["validation"]
    assert set(v) == {"true", "detector"} and v["true"]["scenes"] == 10
    assert 0 <= v["true"]["first"] <= v["true"]["any"] <= 1 and m.candidates == 4
    assert m.net.config["width"] == 8
    assert "--n 16" in m.meta["command"]
    assert cli(["--n", "3", "--detector-n", "0"]) == 2 and cli(["--workers", "0"]) == 2
    assert cli(["--candidates", "1"]) == 2 and cli(["--out", str(tmp_path / "x.json")]) == 2
    assert cli(["--width", "2"]) == 2
    # shipping lists it; a damaged file then fails its sha256
    wdir = tmp_path / "w"
    wdir.mkdir()
    shutil.copyfile(ledgepose.weights.weights_dir() / "manifest.json", wdir / "manifest.json")
    dst = ship_cross_section_model(out, wdir)
    man = json.loads((wdir / "manifest.json").read_text())
    entry = man["cross_section"]
    assert entry["file"] == dst.name and len(entry["sha256"]) == 64 and entry["candidates"] == 4
    monkeypatch.setattr(ledgepose.weights, "weights_dir", lambda: wdir)
    default_cross_section_model.cache_clear()
    try:
        assert isinstance(default_cross_section_model(), CrossSectionModel)
        dst.write_bytes(dst.read_bytes()[:-8] + b"\0" * 8)
        default_cross_section_model.cache_clear()
        with pytest.raises(ValueError, match="sha256"):
            default_cross_section_model()
    finally:
        monkeypatch.undo()
        default_cross_section_model.cache_clear()
