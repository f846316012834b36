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
    pair = find_ledge(lines, SearchConfig(keep_patches=True), (6.0, 40.0), image=img, box=box)
    c = pair.candidates
    logits = r.logits(c["features"], c["patches"]) if getattr(r, "needs_patches", False) \
        else r(c["features"])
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
    assert cli(["--n", "3"]) == 2 and cli(["--workers", "0"]) == 2


def test_collect_with_two_workers_gives_what_one_process_gives():
    from ledgepose.train.pair_ranker import collect

    one = collect(3, 500100, None, progress=False, with_prior=True)
    two = collect(3, 500100, None, progress=False, with_prior=True, workers=2)
    assert set(one) == set(two) and len(one["label"]) > 0
    for k in one:
        np.testing.assert_array_equal(one[k], two[k])
    assert set(np.unique(one["kind"])) == {0, 2, 3}  # true box, loose box, true + prior
    with pytest.raises(ValueError, match="workers"):
        collect(2, 500100, object(), progress=False, workers=2)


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


# ---------------------------------------------------------------- the patch ranker

def _strip_image(angle_deg: float = 30.0, lo: float = -6.0, hi: float = 6.0):
    """A 120 x 160 image, 0.2 everywhere but 0.8 between two parallel lines through the
    centre (offsets ``lo``, ``hi`` along the normal), with its pair frame."""
    t = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    n = np.array([-t[1], t[0]])
    yy, xx = np.mgrid[0:120, 0:160].astype(np.float64)
    c = np.array([80.0, 60.0])
    rho = (xx - c[0]) * n[0] + (yy - c[1]) * n[1]
    img = np.where((rho > lo) & (rho < hi), 0.8, 0.2).astype(np.float32)
    off = c @ n
    s_c = c @ t
    return img, t[None], np.array([s_c - 40.0]), np.array([s_c + 40.0]), \
        np.array([off + lo]), np.array([off + hi])


def test_sample_strips_samples_each_strip_on_its_own_grid():
    """On an image linear in x and y bilinear sampling is exact, so every sample must equal
    the image's value at ``along t + across n``."""
    from ledgepose.geometry.ranker import sample_strips

    yy, xx = np.mgrid[0:120, 0:160].astype(np.float64)
    img = (2.0 * xx + 3.0 * yy).astype(np.float32)
    ang = np.deg2rad([0.0, 33.0, 100.0])
    t = np.stack([np.cos(ang), np.sin(ang)], 1)
    along = np.stack([np.linspace(40, 90, 7), np.linspace(60, 80, 7), np.linspace(40, 80, 7)])
    across = np.stack([np.linspace(30, 50, 5), np.linspace(-20, 10, 5), np.linspace(-80, -60, 5)])
    got = sample_strips(img, t, along, across)
    assert got.shape == (3, 5, 7) and got.dtype == np.float32
    n = np.stack([-t[:, 1], t[:, 0]], 1)
    x = along[:, None, :] * t[:, None, None, 0] + across[:, :, None] * n[:, None, None, 0]
    y = along[:, None, :] * t[:, None, None, 1] + across[:, :, None] * n[:, None, None, 1]
    assert x.min() > 0 and y.min() > 0 and x.max() < 159 and y.max() < 119  # inside the image
    np.testing.assert_allclose(got, 2.0 * x + 3.0 * y, atol=0.02)


def test_pair_patches_show_the_strip_between_the_edges():
    from ledgepose.geometry.ranker import PATCH_HW, pair_patches

    img, t, s0, s1, ra, rb = _strip_image()
    p = pair_patches(img, t, s0, s1, ra, rb)
    assert p.shape == (1, *PATCH_HW) and p.dtype == np.float32
    rows = PATCH_HW[0]
    prof = p[0].mean(1)
    mid, outer = prof[rows // 3 + 1: 2 * rows // 3 - 1], np.r_[prof[: rows // 3 - 1],
                                                               prof[2 * rows // 3 + 1:]]
    assert mid.min() > 0.5 and outer.max() < -0.5  # bright strip in the middle third only
    assert abs(p.mean()) < 1e-4 and 0.8 < p.std() < 1.0  # unit std, damped by the + 0.02
    # the same pair listed the other way round gives the same patch
    np.testing.assert_allclose(pair_patches(img, t, s0, s1, rb, ra), p)
    # a nadir on either side puts the rows in opposite orders
    n = np.array([-t[0, 1], t[0, 0]])
    below = pair_patches(img, t, s0, s1, ra, rb, nadir_px=np.array([80, 60]) - 50 * n)
    above = pair_patches(img, t, s0, s1, ra, rb, nadir_px=np.array([80, 60]) + 50 * n)
    np.testing.assert_allclose(above[0], below[0][::-1], atol=1e-5)
    assert pair_patches(img, t[:0], s0[:0], s1[:0], ra[:0], rb[:0]).shape == (0, *PATCH_HW)


def _patch_ranker(seed: int = 0):
    import torch
    from ledgepose.geometry.ranker import PATCH_HW, PatchRanker
    from ledgepose.models.pair_ranker import PairPatchNet

    torch.manual_seed(seed)
    f = len(FEATURES)
    return PatchRanker(PairPatchNet(f, PATCH_HW, hidden=8), np.zeros(f), np.ones(f),
                       calibration=(1.0, 0.5, 0.0))


def test_patch_ranker_file_round_trip_and_errors(tmp_path):
    import torch
    from ledgepose.geometry.ranker import PATCH_HW, PatchRanker, load_ranker

    r = _patch_ranker()
    path = tmp_path / "r.pt"
    r.save(path)
    back = load_ranker(path)
    assert isinstance(back, PatchRanker)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(5, len(FEATURES)))
    pt = rng.normal(size=(5, *PATCH_HW)).astype(np.float32)
    np.testing.assert_allclose(back.logits(x, pt), r.logits(x, pt))
    d = torch.load(path, weights_only=True)
    d["features"] = d["features"][:-1]
    torch.save(d, path)
    with pytest.raises(ValueError, match="trained on features"):
        PatchRanker.load(path)
    torch.save({"kind": "something else"}, path)
    with pytest.raises(ValueError, match="not a patch ranker"):
        PatchRanker.load(path)
    path.write_text("not a torch file")
    with pytest.raises(ValueError, match="cannot be read"):
        PatchRanker.load(path)
    with pytest.raises(ValueError, match="not found"):
        PatchRanker.load(tmp_path / "missing.pt")


class _MiddleBright:
    """A ranker double that prefers the candidate whose patch is brightest in its middle
    third, recording what the search passed it."""

    needs_patches = True

    def __init__(self):
        self.seen = []

    def logits(self, x, patches):
        self.seen.append((x.shape, patches.shape))
        rows = patches.shape[1]
        return patches[:, rows // 3: 2 * rows // 3].mean((1, 2)).astype(np.float64)

    def confidence(self, logits):
        return 0.5


def test_find_ledge_gives_a_patch_ranker_the_patches():
    from ledgepose.geometry.ranker import PATCH_HW

    img, lines, box = _scene()
    rk = _MiddleBright()
    pair = find_ledge(lines, SearchConfig(box_guided=False, keep_patches=True), (6.0, 40.0),
                      image=img, box=box, ranker=rk)
    c = pair.candidates
    n = len(c["score"])
    assert rk.seen == [((n, len(FEATURES)), (n, *PATCH_HW))]
    mid = c["patches"][:, PATCH_HW[0] // 3: 2 * PATCH_HW[0] // 3].mean((1, 2))
    assert c["chosen"] == int(np.argmax(mid))
    np.testing.assert_allclose(c["score"][np.isfinite(c["score"])], mid[np.isfinite(c["score"])])
    # without keep_patches the candidates do not carry them
    assert "patches" not in find_ledge(lines, SearchConfig(box_guided=False), (6.0, 40.0),
                                       image=img, box=box, ranker=rk).candidates


def test_fit_patch_ranker_learns_what_the_features_do_not_show():
    from ledgepose.geometry.ranker import PATCH_HW

    from ledgepose.train.pair_ranker import _logits, fit_patch_ranker, top1

    def data(n_groups, seed):
        rng = np.random.default_rng(seed)
        rows, cols = PATCH_HW
        g = np.repeat(np.arange(n_groups), 6)
        y = np.zeros(len(g), bool)
        y[np.arange(n_groups) * 6 + rng.integers(0, 6, n_groups)] = True
        p = rng.normal(0, 0.3, (len(g), rows, cols)).astype(np.float32)
        band = rng.integers(0, rows - 8, len(g))  # a bright band somewhere ...
        band[y] = rows // 3  # ... in the middle third for the right candidate
        for k in range(len(g)):
            p[k, band[k]: band[k] + 8] += 1.5
        return {"features": rng.normal(size=(len(g), len(FEATURES))), "label": y, "group": g,
                "hand": rng.random(len(g)), "kind": np.zeros(len(g), int),
                "patches": p.astype(np.float16)}

    tr, va = data(150, 0), data(60, 1)
    r = fit_patch_ranker(tr, epochs=12, groups_per_batch=16, lr=5e-3, hidden=16,
                         progress=False)
    assert top1(_logits(r, va), va) > 0.8  # chance: 1 in 6
    assert len(r.calibration) == 3 and all(np.isfinite(r.calibration))


def test_train_cli_fits_a_patch_ranker(tmp_path, capsys):
    from ledgepose.geometry.ranker import PatchRanker

    from ledgepose.train.pair_ranker import cli

    out = tmp_path / "ranker.pt"
    assert cli(["--n", "10", "--val-n", "10", "--seed", "500000", "--val-seed", "600000",
                "--patches", "--patch-epochs", "1", "--no-detector", "--out", str(out)]) == 0
    assert "| true boxes |" in capsys.readouterr().out
    r = PatchRanker.load(out)
    assert r.meta["validation"]["true boxes"]["oracle"] >= r.meta["validation"][
        "true boxes"]["ranker_top1"]
    assert cli(["--patches", "--out", str(tmp_path / "r.json")]) == 2
