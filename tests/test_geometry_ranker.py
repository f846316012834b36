"""The learned pair ranker: features, the JSON file, errors, that find_ledge really ranks with
it, and a short training run of ``ledgepose train pair-ranker``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from ledgepose.geometry import SearchConfig, detect_segments, find_ledge, merge_segments
from ledgepose.geometry._synthetic import draw_ledge
from ledgepose.geometry.ranker import FEATURES, PairRanker, default_ranker


def _scene():
    img = draw_ledge((140, 180), angle_deg=20.0, width_px=10.0,
                     pipes=((24.0, 10.0, 0.95), (-26.0, 6.0, 0.9)), noise=0.01, seed=1)
    return img, merge_segments(detect_segments(img)), (20.0, 10.0, 159.0, 129.0)


def _ranker_on(feature: str, sign: float = 1.0) -> PairRanker:
    """A ranker whose logit is one (normalised) feature: it prefers what that feature says."""
    f = len(FEATURES)
    w1 = np.zeros((f, 1))
    w1[FEATURES.index(feature), 0] = sign
    return PairRanker(np.zeros(f), np.ones(f), w1, np.array([5.0]), np.array([1.0]), -5.0,
                      calibration=(1.0, 0.5, 0.0))


def test_features_describe_every_candidate():
    img, lines, box = _scene()
    pair = find_ledge(lines, SearchConfig(use_ranker=False), (6.0, 40.0), image=img, box=box)
    c = pair.candidates
    assert c["features"].shape == (len(c["score"]), len(FEATURES)) and len(c["score"]) >= 3
    assert np.isfinite(c["features"]).all()
    rank = c["features"][:, FEATURES.index("rank_frac")]
    assert rank[c["chosen"]] == 0.0 and rank.max() == 1.0  # the hand-made best is rank 0
    assert find_ledge(lines, SearchConfig(), (6.0, 40.0)).candidates == {}  # no image


def test_find_ledge_ranks_with_the_ranker():
    img, lines, box = _scene()
    cfg = SearchConfig(box_guided=False)
    wide = find_ledge(lines, cfg, (6.0, 40.0), image=img, box=box,
                      ranker=_ranker_on("width_rank_frac", 1.0))
    narrow = find_ledge(lines, cfg, (6.0, 40.0), image=img, box=box,
                        ranker=_ranker_on("width_rank_frac", -1.0))
    widths = wide.candidates["width_px"]
    assert wide.width_px == pytest.approx(widths.max())
    assert narrow.width_px == pytest.approx(widths.min())
    assert 0.0 < wide.terms["ranker_confidence"] < 1.0 and "ranker_logit" in wide.terms
    k = int(np.argmax(wide.candidates["width_px"]))  # the pick keeps its hand-made score
    hand = find_ledge(lines, SearchConfig(box_guided=False, use_ranker=False), (6.0, 40.0),
                      image=img, box=box).candidates["score"]
    assert wide.score == pytest.approx(hand[k])


def test_ranker_json_round_trip_and_errors(tmp_path):
    r = _ranker_on("log_contrast")
    path = tmp_path / "r.json"
    r.save(path)
    back = PairRanker.load(path)
    x = np.random.default_rng(0).normal(size=(7, len(FEATURES)))
    np.testing.assert_allclose(back(x), r(x))
    d = json.loads(path.read_text())
    d["features"] = d["features"][:-1]
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="trained on features"):
        PairRanker.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not a ranker JSON"):
        PairRanker.load(path)
    with pytest.raises(ValueError, match="not found"):
        PairRanker.load(tmp_path / "missing.json")


def test_shipped_ranker_loads():
    r = default_ranker()
    if r is None:
        pytest.skip("no ranker shipped")
    assert r.meta.get("validation"), "the shipped ranker records its measured numbers"
    img, lines, box = _scene()
    pair = find_ledge(lines, SearchConfig(), (6.0, 40.0), image=img, box=box)
    logits = r(pair.candidates["features"])
    np.testing.assert_allclose(logits, pair.candidates["score"])  # what the search ranked by
    assert pair.terms["ranker_confidence"] == pytest.approx(r.confidence(logits))
    # more margin over the runner-up: more confidence
    assert r.confidence(np.array([2.0, 1.9])) < r.confidence(np.array([2.0, -3.0]))


def test_train_cli_fits_and_reports(tmp_path, capsys):
    from ledgepose.train.pair_ranker import cli

    out = tmp_path / "ranker.json"
    assert cli(["--n", "12", "--val-n", "10", "--seed", "500000", "--val-seed", "600000",
                "--epochs", "30", "--no-detector", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| true boxes |" in text and "ranker top-1" in text
    r = PairRanker.load(out)
    assert r.meta["validation"]["true boxes"]["oracle"] >= r.meta["validation"][
        "true boxes"]["hand_top1"]
    assert cli(["--n", "3"]) == 2


def test_ship_lists_the_ranker_and_a_damaged_file_fails(tmp_path, monkeypatch):
    import shutil

    from ledgepose.geometry.ranker import ship_ranker

    import ledgepose.weights

    wdir = tmp_path / "w"
    wdir.mkdir()
    shutil.copyfile(ledgepose.weights.weights_dir() / "manifest.json", wdir / "manifest.json")
    src = tmp_path / "r.json"
    _ranker_on("log_contrast").save(src)
    dst = ship_ranker(src, wdir)
    man = json.loads((wdir / "manifest.json").read_text())
    assert man["pair_ranker"]["file"] == dst.name and len(man["pair_ranker"]["sha256"]) == 64
    monkeypatch.setattr(ledgepose.weights, "weights_dir", lambda: wdir)
    default_ranker.cache_clear()
    try:
        assert isinstance(default_ranker(), PairRanker)
        dst.write_text(dst.read_text().replace("0.0", "0.5", 1))
        default_ranker.cache_clear()
        with pytest.raises(ValueError, match="sha256"):
            default_ranker()
    finally:
        monkeypatch.undo()
        default_ranker.cache_clear()
