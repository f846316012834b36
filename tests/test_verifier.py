"""The pose verifier: features of a real pose, the JSON file and its errors, that training
learns and picks its threshold right, that the pipeline re-scores with it (and keeps its
own score where it cannot), and a short run of ``ledgepose train pose-verifier``."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from ledgepose.geometry import estimate

from ledgepose.pipeline import UNVERIFIED_MIN_SCORE, LedgePoseEstimator, PipelineConfig
from ledgepose.synth.thermal import render_scene
from ledgepose.types import Detection
from ledgepose.verifier import (
    FEATURES,
    PATCH_HW,
    PoseVerifier,
    default_verifier,
    pose_features,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ledge_doubles import (  # noqa: E402
    OracleDetector,
    frame_key,
    oracle_entry,
    ship_tiny_detector,
)


@pytest.fixture(scope="module")
def scene():
    return render_scene(830_001, preset="optris-pi450-o53")


def _verifier(weights: np.ndarray | None = None, bias: float = 0.0,
              threshold: float = 0.5) -> PoseVerifier:
    """A verifier whose logit is ``weights . features + bias`` (one ReLU unit on a shifted
    copy, so that it is exactly linear for the features used here)."""
    f = len(FEATURES)
    w = np.zeros(f) if weights is None else np.asarray(weights, np.float64)
    return PoseVerifier(np.zeros(f), np.ones(f), w[:, None], np.array([1e6]),
                        np.array([1.0]), bias - 1e6, threshold=threshold)


def test_pose_features_of_a_real_pose(scene):
    led = scene.ledge
    det = Detection(led.box, 0.8, "ledge", led.orientation_deg + 1.0)
    pose, dbg = estimate(scene.frame, led.box, camera=scene.camera, altitude_m=scene.altitude_m,
                         return_debug=True)
    x = pose_features(det, pose, dbg["pair"], dbg["width_range_px"], 1, scene.frame.shape)
    assert x.shape == (len(FEATURES),) and np.isfinite(x).all()
    feat = dict(zip(FEATURES, x, strict=True))
    assert feat["log_det_score"] == pytest.approx(np.log(0.8))
    assert feat["log_geo_score"] == pytest.approx(np.log(dbg["pair"].score))
    assert feat["rank"] == 1.0
    assert feat["angle_vs_detector_deg"] == pytest.approx(
        abs((pose.orientation_deg - det.angle_deg + 90) % 180 - 90))
    assert feat["log_width_m"] == pytest.approx(np.log(pose.width_m))
    assert feat["log_sigma_orientation"] == pytest.approx(np.log(pose.sigma_orientation_deg))
    # the edge fit's own sigmas, which the verifiers were fitted on, when given
    so, sw = dbg["fit_sigmas"]
    xf = dict(zip(FEATURES, pose_features(det, pose, dbg["pair"], dbg["width_range_px"], 1,
                                          scene.frame.shape, dbg["fit_sigmas"]), strict=True))
    assert xf["log_sigma_orientation"] == pytest.approx(np.log(so))
    assert xf["log_sigma_width_rel"] == pytest.approx(np.log(sw / pose.width_m))
    assert so < pose.sigma_orientation_deg and sw < pose.sigma_width_m
    # no detector angle: a fixed 45 deg; no camera (no metric width): cannot be verified
    x2 = pose_features(Detection(led.box, 0.8), pose, dbg["pair"], dbg["width_range_px"], 0,
                       scene.frame.shape)
    assert dict(zip(FEATURES, x2, strict=True))["angle_vs_detector_deg"] == 45.0
    px, dbg_px = estimate(scene.frame, led.box, return_debug=True)
    assert pose_features(det, px, dbg_px["pair"], dbg_px["width_range_px"], 0,
                         scene.frame.shape) is None
    assert pose_features(det, None, None, (1, 2), 0, scene.frame.shape) is None


def test_verifier_json_round_trip_and_errors(tmp_path):
    rng = np.random.default_rng(0)
    v = _verifier(rng.normal(size=len(FEATURES)), 0.3, threshold=0.7)
    path = tmp_path / "v.json"
    v.save(path)
    back = PoseVerifier.load(path)
    x = rng.normal(size=(6, len(FEATURES)))
    np.testing.assert_allclose(back(x), v(x))
    assert back.threshold == 0.7 and ((back(x) > 0) & (back(x) < 1)).all()
    d = json.loads(path.read_text())
    d["features"] = d["features"][:-1]
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="trained on features"):
        PoseVerifier.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not a verifier JSON"):
        PoseVerifier.load(path)
    with pytest.raises(ValueError, match="not found"):
        PoseVerifier.load(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="threshold"):
        _verifier(threshold=1.5)
    f = len(FEATURES)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        PoseVerifier(np.zeros(f), np.ones(f), np.zeros((f - 1, 2)), np.zeros(2), np.zeros(2), 0)


def test_an_ensemble_is_the_mean_of_its_networks(tmp_path):
    rng = np.random.default_rng(3)
    f, h = len(FEATURES), 4
    nets = [(rng.normal(size=(f, h)), rng.normal(size=h), rng.normal(size=h), rng.normal())
            for _ in range(3)]
    mean, std = rng.normal(size=f), rng.uniform(0.5, 2.0, f)
    singles = [PoseVerifier(mean, std, *n) for n in nets]
    ens = PoseVerifier(mean, std, *(np.stack([n[i] for n in nets]) for i in range(4)))
    assert ens.members == 3 and ens.hidden == h and singles[0].members == 1
    x = rng.normal(size=(5, f))
    np.testing.assert_allclose(ens(x), np.mean([v(x) for v in singles], 0), rtol=1e-12)
    np.testing.assert_allclose(ens(x[2]), ens(x)[2], rtol=1e-12)  # one pose: a scalar
    np.testing.assert_allclose(singles[0].logits(x), singles[0].member_logits(x)[0],
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(1 / (1 + np.exp(-ens.logits(x))), ens(x), rtol=1e-9)
    assert np.ndim(ens(x[2])) == 0
    ens.save(tmp_path / "e.json")
    np.testing.assert_allclose(PoseVerifier.load(tmp_path / "e.json")(x), ens(x))
    singles[1].save(tmp_path / "s.json")  # a single network keeps the flat layout
    assert np.ndim(json.loads((tmp_path / "s.json").read_text())["b2"]) == 0
    w1, b1, w2, b2 = (np.stack([n[i] for n in nets]) for i in range(4))
    with pytest.raises(ValueError, match="inconsistent shapes"):
        PoseVerifier(mean, std, w1, b1, w2[:2], b2)  # two output layers for three networks


def _toy(n_frames: int, seed: int) -> dict[str, np.ndarray]:
    """Two poses per frame; the right ones (only on ledge frames) have feature 0 > 0."""
    rng = np.random.default_rng(seed)
    frame = np.repeat(np.arange(n_frames), 2)
    positive = rng.random(n_frames) < 0.5
    label = np.zeros(len(frame), bool)
    label[0::2] = positive & (rng.random(n_frames) < 0.8)
    x = rng.normal(size=(len(frame), len(FEATURES)))
    x[:, 0] = np.where(label, rng.uniform(0.5, 2.0, len(frame)), rng.uniform(-2.0, 0.3,
                                                                              len(frame)))
    raw = np.where(np.arange(len(frame)) % 2 == 0, 0.9, 0.1)  # the first pose is returned
    return {"features": x, "label": label, "frame": frame, "rank": np.tile([0, 1], n_frames),
            "raw": raw, "positive": positive}


def test_fit_learns_and_the_threshold_keeps_false_poses_down():
    from ledgepose.train.pose_verifier import choose_threshold, fit_verifier, rates_at

    tr, va = _toy(300, 0), _toy(200, 1)
    v = fit_verifier(tr, hidden=8, epochs=300)
    s = v(va["features"])
    thr = choose_threshold(s, va, 0.02)
    success, false = rates_at(s, va, thr)
    right = (va["label"][0::2] & va["positive"]).sum() / va["positive"].sum()
    assert false <= 0.02 and success >= 0.9 * right
    # the raw score says nothing here: at the same false-pose rate it keeps nothing right
    assert rates_at(va["raw"], va, choose_threshold(va["raw"], va, 0.02))[0] == 0.0
    # two networks: the first is the single one (same seed), the second another seed
    v2 = fit_verifier(tr, hidden=8, epochs=300, members=2)
    assert v2.members == 2
    np.testing.assert_allclose(v2.w1[0], v.w1[0])
    assert not np.allclose(v2.w1[1], v.w1[0])
    s2 = v2(va["features"])
    assert rates_at(s2, va, choose_threshold(s2, va, 0.02))[0] >= 0.9 * right
    with pytest.raises(ValueError, match="members"):
        fit_verifier(tr, members=0)


def test_threshold_and_rates_by_hand():
    from ledgepose.train.pose_verifier import choose_threshold, frame_picks, rates_at

    # 3 ledge frames (0..2), 4 without (3..6); frame 6 returns no pose
    data = {"frame": np.array([0, 0, 1, 2, 3, 4, 5]), "raw": np.array([.9, .1, .5, .5, .5, .5, .5]),
            "label": np.array([True, False, False, True, False, False, False]),
            "positive": np.array([True] * 3 + [False] * 4)}
    score = np.array([0.8, 0.99, 0.7, 0.6, 0.9, 0.4, 0.3])
    s, y, pos = frame_picks(score, data)
    np.testing.assert_allclose(s[:6], [0.8, 0.7, 0.6, 0.9, 0.4, 0.3])  # frame 0: raw .9 wins
    assert s[6] == -np.inf and list(y[:3]) == [True, False, True]
    thr = choose_threshold(score, data, 0.25)  # one of four negatives may pass: stop 0.4
    assert 0.4 < thr < 0.4 + 1e-12
    assert rates_at(score, data, thr) == (pytest.approx(2 / 3), 0.25)
    assert choose_threshold(score, data, 0.0) > 0.9
    assert choose_threshold(score, data, 0.9) == 0.0  # nothing to stop
    sure = score.copy()
    sure[4] = 1.0  # a negative the verifier is sure of: the threshold stays a probability
    assert choose_threshold(sure, data, 0.0) == 1.0


def test_frame_picks_choose_among_the_pair_alternatives_of_the_best_box():
    """The pipeline's pick with ``pair_alternatives``: the box whose best pair has the best
    detector x geometry score, and of that box's pairs the one the verifier rates highest
    (never another box's pair, however well it is rated)."""
    from ledgepose.train.pose_verifier import frame_picks

    # frame 0: box 0 (pairs 0, 1), box 1 (pair 0); frame 1: box 0 (pairs 0, 1), tie
    data = {"frame": np.array([0, 0, 0, 1, 1]), "rank": np.array([0, 0, 1, 0, 0]),
            "alt": np.array([0, 1, 0, 0, 1]), "raw": np.array([.9, .2, .5, .6, .7]),
            "label": np.array([False, True, False, True, False]),
            "positive": np.array([True, True])}
    s, y, _ = frame_picks(np.array([0.3, 0.8, 0.95, 0.5, 0.5]), data)
    np.testing.assert_allclose(s, [0.8, 0.5])
    assert list(y) == [True, True]  # frame 1: a tie keeps the search's best pair
    # without "alt" every row is a box's best pair (the data of earlier collections)
    old = {k: v for k, v in data.items() if k != "alt"}
    s_old, _, _ = frame_picks(np.array([0.3, 0.8, 0.95, 0.5, 0.5]), old)
    np.testing.assert_allclose(s_old, [0.3, 0.5])  # the best raw score's pose, as before


def test_collect_with_pair_alternatives():
    """``alternatives=2``: the best pairs' rows are the rows of ``alternatives=1`` (to
    rounding: the pairs of a box are refined together); each box with a close second pair
    adds its pose (alt 1), with its own features and patch; two workers give the same."""
    from ledgepose.train.pose_verifier import collect

    one = collect(4, 2, 830100, progress=False, patches=True)
    two = collect(4, 2, 830100, progress=False, patches=True, alternatives=2)
    assert set(np.unique(two["alt"])) == {0, 1} and (one["alt"] == 0).all()
    best = two["alt"] == 0
    for k in ("label", "frame", "rank"):
        np.testing.assert_array_equal(two[k][best], one[k], err_msg=k)
    for k in ("features", "raw", "patch"):
        np.testing.assert_allclose(two[k][best], one[k], rtol=1e-9, atol=1e-9, err_msg=k)
    for k in np.nonzero(~best)[0]:
        # the box's best pair comes just before its alternatives
        head = np.nonzero(best & (two["frame"] == two["frame"][k])
                          & (two["rank"] == two["rank"][k]))[0]
        assert len(head) == 1 and head[0] < k
        assert not np.array_equal(two["features"][k], two["features"][head[0]])
        assert not np.array_equal(two["patch"][k], two["patch"][head[0]])
    par = collect(4, 2, 830100, progress=False, patches=True, alternatives=2, workers=2)
    for k in two:
        np.testing.assert_array_equal(par[k], two[k], err_msg=k)


class _Recording:
    """A verifier double: a fixed probability, recording the features of each pose it was
    given (``seen``, one row per pose) and how many calls scored them (``calls``)."""

    threshold = 0.5

    def __init__(self, prob: float):
        self.prob, self.seen, self.calls = prob, [], 0

    def _record(self, x) -> int:
        self.calls += 1
        rows = np.atleast_2d(np.asarray(x))
        self.seen += list(rows)
        return len(rows)

    def __call__(self, x):
        return np.full(self._record(x), self.prob)


def _oracle(scene) -> OracleDetector:
    return OracleDetector({frame_key(scene.frame): oracle_entry(scene)})


@pytest.mark.parametrize("prob, found", [(0.8, True), (0.3, False)])
def test_pipeline_rescores_with_the_verifier(scene, prob, found):
    rec = _Recording(prob)
    est = LedgePoseEstimator(_oracle(scene), verifier=rec,
                             config=PipelineConfig(pair_alternatives=1))
    pose, dbg = est(scene.frame, camera=scene.camera, altitude_m=scene.altitude_m,
                    return_debug=True)
    assert len(rec.seen) == 1 and rec.seen[0].shape == (len(FEATURES),)
    assert dbg.verified[0] == pytest.approx(prob) and dbg.raw_scores[0] > 0
    assert dbg.pair_choice == [0]
    if found:
        assert pose.score == pytest.approx(prob) and dbg.chosen == 0
    else:
        assert pose is None and dbg.chosen is None and dbg.poses == [None]
    # min_score overrides the verifier's own threshold
    low = LedgePoseEstimator(_oracle(scene), verifier=_Recording(prob),
                             config=PipelineConfig(min_score=0.1))
    assert low(scene.frame, camera=scene.camera, altitude_m=scene.altitude_m).score \
        == pytest.approx(prob)


class _Sequence(_Recording):
    """A verifier double giving the probabilities ``probs`` in turn."""

    def __init__(self, probs):
        super().__init__(0.0)
        self.probs = list(probs)

    def __call__(self, x):
        n = self._record(x)
        return np.array(self.probs[len(self.seen) - n:len(self.seen)])


def test_a_withheld_pose_is_searched_again_in_the_grown_box(scene):
    rec = _Sequence([0.2, 0.9])
    cfg = PipelineConfig(retry_growth=0.3, pair_alternatives=1)
    est = LedgePoseEstimator(_oracle(scene), verifier=rec, config=cfg)
    pose, dbg = est(scene.frame, camera=scene.camera, altitude_m=scene.altitude_m,
                    return_debug=True)
    assert len(rec.seen) == 2 and pose is not None and pose.score == pytest.approx(0.9)
    assert dbg.chosen == 1 and dbg.verified == pytest.approx([0.2, 0.9])
    assert len(dbg.refined) == len(dbg.geometry) == len(dbg.crops) == len(dbg.poses) == 2
    assert dbg.poses[0] is None and dbg.poses[1] is pose
    x0, y0, x1, y1 = dbg.refined[0].box
    h, w = scene.frame.shape
    g = 0.5 * cfg.retry_growth
    want = (max(x0 - g * (x1 - x0), -0.5), max(y0 - g * (y1 - y0), -0.5),
            min(x1 + g * (x1 - x0), w - 0.5), min(y1 + g * (y1 - y0), h - 0.5))
    assert dbg.refined[1].box == pytest.approx(want)
    assert dbg.refined[1].score == dbg.refined[0].score
    # the verifier withholds the grown box's pose too: None, both looks in the debug
    rec2 = _Sequence([0.2, 0.3])
    pose2, dbg2 = LedgePoseEstimator(_oracle(scene), verifier=rec2, config=cfg)(
        scene.frame, camera=scene.camera, altitude_m=scene.altitude_m, return_debug=True)
    assert pose2 is None and dbg2.chosen is None and dbg2.poses == [None, None]
    assert dbg2.verified == pytest.approx([0.2, 0.3])
    # retry_growth 0 (the default): no second look
    rec0 = _Sequence([0.2, 0.9])
    off = LedgePoseEstimator(_oracle(scene), verifier=rec0,
                             config=PipelineConfig(pair_alternatives=1))
    assert off(scene.frame, camera=scene.camera, altitude_m=scene.altitude_m) is None
    assert len(rec0.seen) == 1
    # no altitude: the verifier cannot score, so there is nothing to retry for
    rec1 = _Sequence([0.2, 0.9])
    LedgePoseEstimator(_oracle(scene), verifier=rec1, config=cfg)(scene.frame,
                                                                   camera=scene.camera)
    assert rec1.seen == []
    for bad in (-0.1, 5.0, "0.3"):
        with pytest.raises(ValueError, match="retry_growth"):
            PipelineConfig(retry_growth=bad)


@pytest.mark.parametrize("probs, choice", [([0.3, 0.9], 1), ([0.9, 0.3], 0), ([0.6, 0.6], 0)])
def test_the_verifier_chooses_among_the_pair_alternatives(scene, probs, choice):
    """With ``pair_alternatives=2`` the verifier scores the pair search's best two pairs of
    the box and the one it rates highest is returned (ties keep the search's best)."""
    rec = _Sequence(probs)
    est = LedgePoseEstimator(_oracle(scene), verifier=rec,
                             config=PipelineConfig(pair_alternatives=2))
    pose, dbg = est(scene.frame, camera=scene.camera, altitude_m=scene.altitude_m,
                    return_debug=True)
    g = dbg.geometry[0]
    assert len(g["alternatives"]) == 1 and len(rec.seen) == 2 and rec.calls == 1
    alt = g["alternatives"][0]
    assert alt["pair"].index != g["pair"].index  # another pair of lines
    # each alternative is scored on its own pair's features
    assert not np.array_equal(rec.seen[0], rec.seen[1])
    assert dbg.pair_choice == [choice] and dbg.verified == [pytest.approx(max(probs))]
    assert pose.score == pytest.approx(max(probs))
    want = alt["pose"] if choice else dbg.poses[0]
    np.testing.assert_allclose(pose.edges, want.edges)
    assert pose.width_m == pytest.approx(want.width_m)
    # without an altitude the verifier cannot score: no alternatives are measured
    _, dbg1 = est(scene.frame, camera=scene.camera, return_debug=True)
    assert dbg1.geometry[0]["alternatives"] == [] and dbg1.pair_choice == [None]
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="pair_alternatives"):
            PipelineConfig(pair_alternatives=bad)


def test_pipeline_keeps_its_own_score_without_a_camera(scene, monkeypatch):
    import ledgepose.pipeline

    rec = _Recording(0.01)
    est = LedgePoseEstimator(_oracle(scene), verifier=rec, config=PipelineConfig(min_score=0))
    pose, dbg = est(scene.frame, return_debug=True)
    assert rec.seen == [] and pose is not None and dbg.verified == [None]
    assert pose.score == pytest.approx(dbg.raw_scores[0])
    # by default that score must reach UNVERIFIED_MIN_SCORE (not the verifier's threshold)
    assert 0.0 < UNVERIFIED_MIN_SCORE < 1.0 and rec.threshold != UNVERIFIED_MIN_SCORE
    default = LedgePoseEstimator(_oracle(scene), verifier=rec)
    for shift, kept in ((-1e-6, True), (1e-6, False)):
        monkeypatch.setattr(ledgepose.pipeline, "UNVERIFIED_MIN_SCORE", pose.score + shift)
        assert (default(scene.frame) is not None) == kept
    with pytest.raises(TypeError, match="verifier"):
        LedgePoseEstimator(_oracle(scene), verifier="not callable")


def test_collect_with_two_workers_gives_what_one_process_gives(monkeypatch):
    import ledgepose.train.pose_verifier as tpv
    from ledgepose.train.pose_verifier import collect

    # 10 frames in four tasks (the parent cuts the chunks; the workers get frame lists)
    monkeypatch.setattr(tpv, "_CHUNK", 3)
    one = collect(5, 5, 830100, progress=False)
    two = collect(5, 5, 830100, progress=False, workers=2)
    assert set(one) == set(two) and len(one["label"]) > 0
    for k in one:
        np.testing.assert_array_equal(one[k], two[k], err_msg=k)
    with pytest.raises(ValueError, match="estimator=None"):
        collect(5, 5, 830100, estimator=object(), workers=2)


def test_collect_with_a_candidate_detector(tmp_path, capsys):
    """``detector=``: the shipped weights named as a file give the shipped poses (in one
    process and in two); another detector's poses differ; the command's checks."""
    from ledgepose.detector import weights_dir
    from ledgepose.train.pose_verifier import cli, collect

    shipped = weights_dir() / "ledge_yolov2_w0.25.pt"
    one = collect(3, 3, 830100, progress=False)
    for workers in (1, 2):
        same = collect(3, 3, 830100, progress=False, detector=shipped, workers=workers)
        for k in one:
            np.testing.assert_array_equal(one[k], same[k], err_msg=k)
    ship_tiny_detector(tmp_path)  # random weights that box the same spots in every frame
    other = collect(3, 3, 830100, progress=False, detector=tmp_path / "best.pt")
    assert len(other["raw"]) != len(one["raw"]) or not np.array_equal(other["raw"], one["raw"])
    assert cli(["--detector", str(shipped)]) == 2
    assert "--detector needs --out" in capsys.readouterr().out
    assert cli(["--detector", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "v.json")]) == 2
    assert "nope.pt: no such file" in capsys.readouterr().out


def test_train_cli_reuses_its_cache_only_for_the_same_poses(tmp_path, capsys, monkeypatch):
    """``--cache`` is read back when the frames, the shipped models and the settings the
    poses come from are the same, and collected again (and overwritten) otherwise."""
    import ledgepose.pipeline
    import ledgepose.train.pose_verifier as tpv

    base = tpv.poses_source()
    assert tpv.poses_source("ab" * 32) != base
    wider = ledgepose.pipeline.default_geometry_config(margin_px=45.0)
    monkeypatch.setattr(ledgepose.pipeline, "default_geometry_config", lambda: wider)
    assert tpv.poses_source() != base  # another crop margin: other poses
    monkeypatch.undo()
    cache = tmp_path / "poses.npz"
    args = ["--n", "10", "--negatives", "10", "--seed", "830100", "--val-n", "10",
            "--val-negatives", "10", "--val-seed", "831100", "--epochs", "20", "--members",
            "1", "--cache", str(cache), "--out", str(tmp_path / "v.json")]
    assert tpv.cli(args) == 0 and "collecting poses" in capsys.readouterr().out
    assert tpv.cli(args) == 0 and "collecting poses" not in capsys.readouterr().out
    monkeypatch.setattr(tpv, "poses_source", lambda detector_sha256=None: "other-models")
    assert tpv.cli(args) == 0
    text = capsys.readouterr().out
    assert "holds the poses of other frames, models or settings" in text
    assert "collecting poses" in text


def test_train_cli_fits_reports_and_ships(tmp_path, capsys, monkeypatch):
    import ledgepose.weights
    from ledgepose.train.pose_verifier import cli
    from ledgepose.verifier import ship_verifier

    out = tmp_path / "v.json"
    assert cli(["--n", "12", "--negatives", "12", "--seed", "830100", "--val-n", "10",
                "--val-negatives", "10", "--val-seed", "831100", "--epochs", "50",
                "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| <= 2 % |" in text and "verifier: success / false" in text
    v = PoseVerifier.load(out)
    assert v.meta["validation"]["frames"] == [10, 10] and 0.0 <= v.threshold <= 1.0
    assert v.members == 5 and v.meta["members"] == 5  # the default: five networks
    assert cli(["--n", "3"]) == 2 and cli(["--max-false", "1.5"]) == 2
    assert cli(["--members", "0"]) == 2 and cli(["--workers", "0"]) == 2
    assert cli(["--presets", "optris-pi450-o53,no-such-camera"]) == 2
    assert "no-such-camera" in capsys.readouterr().out
    # shipping lists it in the manifest; a damaged file then fails its sha256
    wdir = tmp_path / "w"
    wdir.mkdir()
    shutil.copyfile(ledgepose.weights.weights_dir() / "manifest.json", wdir / "manifest.json")
    dst = ship_verifier(out, wdir)
    man = json.loads((wdir / "manifest.json").read_text())
    assert man["pose_verifier"]["file"] == dst.name and man["pose_verifier"]["threshold"] \
        == v.threshold
    _loads_then_fails_when_damaged(monkeypatch, wdir, dst, PoseVerifier)


def _loads_then_fails_when_damaged(monkeypatch, wdir, dst, kind) -> None:
    """With ``wdir`` as the weights folder, :func:`default_verifier` loads the shipped
    ``dst`` as ``kind``; with one byte of ``dst`` changed it fails the sha256."""
    import ledgepose.weights

    monkeypatch.setattr(ledgepose.weights, "weights_dir", lambda: wdir)
    default_verifier.cache_clear()
    try:
        assert isinstance(default_verifier(), kind)
        data = dst.read_bytes()
        dst.write_bytes(data[:-2] + (b"x" if data[-2:-1] != b"x" else b"y") + data[-1:])
        default_verifier.cache_clear()
        with pytest.raises(ValueError, match="sha256"):
            default_verifier()
    finally:
        monkeypatch.undo()
        default_verifier.cache_clear()


# ----------------------------------------------------------------- the patch verifier


def test_strip_patch_puts_the_strip_in_the_middle_rows_nadir_side_first():
    from ledgepose.verifier import PATCH_HW, strip_patch

    frame = np.zeros((300, 300), np.float32)
    frame[150:161, :] = 10.0   # the strip: rows 150..160
    frame[161:170, :] = 5.0    # a wall beyond its lower edge
    import cv2

    frame = cv2.GaussianBlur(frame, (0, 0), 2.0)  # smooth: resampling twice stays close
    edges = np.array([[100.0, 150.0, 200.0, 150.0], [200.0, 160.0, 100.0, 160.0]])  # any order
    below = strip_patch(frame, edges, (150.0, 290.0))   # nadir below the strip
    above = strip_patch(frame, edges, (150.0, 5.0))
    assert below.shape == above.shape == PATCH_HW and below.dtype == np.float32
    # span: 10 px wide + 2 x (2 x 10 + 8) px of context = 66 px over 40 rows
    rows = np.linspace(150 - 28, 160 + 28, PATCH_HW[0])
    want = np.interp(rows, np.arange(300), frame[:, 150])
    np.testing.assert_allclose(above[:, 16], want, atol=1e-4)          # top row first
    np.testing.assert_allclose(below[:, 16], want[::-1], atol=1e-4)    # nadir side first
    assert np.ptp(above, axis=1).max() < 1e-4  # constant along the edges
    # a tilted copy of the same strip gives the same patch
    ang = np.deg2rad(30.0)
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    c = np.array([150.0, 155.0])
    m = np.hstack([rot, (c - rot @ c)[:, None]])
    tilted = cv2.warpAffine(frame, m, (300, 300), flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
    e2 = np.array([np.r_[rot @ (e[:2] - c) + c, rot @ (e[2:] - c) + c] for e in edges])
    nadir2 = rot @ (np.array([150.0, 5.0]) - c) + c
    np.testing.assert_allclose(strip_patch(tilted, e2, nadir2), above, atol=0.2)


def _patch_verifier(seed: int = 0, members: int = 2, threshold: float = 0.6):
    import torch
    from ledgepose.models.pose_verifier import PoseVerifierNet

    from ledgepose.verifier import PatchPoseVerifier

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    f = len(FEATURES)
    return PatchPoseVerifier([PoseVerifierNet(f) for _ in range(members)],
                             rng.normal(size=f), rng.uniform(0.5, 2, f), threshold)


def test_patch_verifier_file_round_trip_mean_of_members_and_errors(tmp_path):
    import torch

    from ledgepose.verifier import PATCH_HW, PatchPoseVerifier, load_verifier

    v = _patch_verifier()
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, len(FEATURES)))
    p = rng.normal(size=(5, *PATCH_HW)).astype(np.float32)
    prob = v(x, p)
    assert prob.shape == (5,) and ((prob > 0) & (prob < 1)).all()
    assert np.ndim(v(x[1], p[1])) == 0 and v(x[1], p[1]) == pytest.approx(prob[1], rel=1e-5)
    # a patch's units do not matter (each is standardised): counts or degrees C alike
    np.testing.assert_allclose(v(x, 0.1 * p - 100.0), prob, rtol=1e-4)
    one = PatchPoseVerifier(v.nets[:1], v.mean, v.std)
    two = PatchPoseVerifier(v.nets[1:], v.mean, v.std)
    np.testing.assert_allclose(prob, 0.5 * (one(x, p) + two(x, p)), rtol=1e-6)
    path = tmp_path / "v.pt"
    v.save(path)
    back = load_verifier(path)
    assert isinstance(back, PatchPoseVerifier) and back.members == 2 and back.threshold == 0.6
    np.testing.assert_allclose(back(x, p), prob, rtol=1e-6)
    d = torch.load(path, weights_only=True)
    d["patch_hw"] = [24, 32]
    torch.save(d, path)
    with pytest.raises(ValueError, match="patches"):
        PatchPoseVerifier.load(path)
    torch.save({"kind": "something else"}, path)
    with pytest.raises(ValueError, match="not a patch pose verifier"):
        PatchPoseVerifier.load(path)
    path.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="cannot be read"):
        PatchPoseVerifier.load(path)
    with pytest.raises(ValueError, match="not found"):
        PatchPoseVerifier.load(tmp_path / "missing.pt")
    # with a companion feature verifier: the geometric mean of the two, kept in the file
    comp = _verifier(rng.normal(size=len(FEATURES)), -0.2)
    both = PatchPoseVerifier(v.nets, v.mean, v.std, 0.6, companion=comp)
    np.testing.assert_allclose(both(x, p), np.sqrt(prob * comp(x)), rtol=1e-6)
    assert both(x[1], p[1]) == pytest.approx(both(x, p)[1], rel=1e-6)
    both.save(path)
    np.testing.assert_allclose(load_verifier(path)(x, p), both(x, p), rtol=1e-6)
    with pytest.raises(TypeError, match="companion"):
        PatchPoseVerifier(v.nets, v.mean, v.std, companion="features")
    with pytest.raises(ValueError, match="at least one network"):
        PatchPoseVerifier([], v.mean, v.std)
    with pytest.raises(ValueError, match="threshold"):
        _patch_verifier(threshold=2.0)


def test_networks_of_different_widths_in_one_file_round_trip_and_ship(tmp_path):
    import torch
    from ledgepose.models.pose_verifier import PoseVerifierNet

    import ledgepose.weights
    from ledgepose.verifier import PATCH_HW, PatchPoseVerifier, load_verifier, ship_verifier

    v = _patch_verifier()
    torch.manual_seed(5)
    wide = PoseVerifierNet(len(FEATURES), (8, 12, 20), 24).eval()
    mixed = PatchPoseVerifier([*v.nets, wide], v.mean, v.std, 0.6)
    rng = np.random.default_rng(2)
    x = rng.normal(size=(4, len(FEATURES)))
    p = rng.normal(size=(4, *PATCH_HW)).astype(np.float32)
    path = tmp_path / "mixed.pt"
    mixed.save(path)
    back = load_verifier(path)
    assert [n.config["channels"] for n in back.nets] == \
        [n.config["channels"] for n in mixed.nets] and back.nets[-1].config["hidden"] == 24
    np.testing.assert_allclose(back(x, p), mixed(x, p), rtol=1e-6)
    wdir = tmp_path / "w"
    wdir.mkdir()
    shutil.copyfile(ledgepose.weights.weights_dir() / "manifest.json", wdir / "manifest.json")
    ship_verifier(path, wdir)
    entry = json.loads((wdir / "manifest.json").read_text())["pose_verifier"]
    assert [n["channels"] for n in entry["networks"]][-1] == [8, 12, 20]
    # a file of the earlier layout (one config for all) still loads; a count mismatch is named
    d = torch.load(path, weights_only=True)
    old = dict(d, state_dicts=d["state_dicts"][:-1])
    del old["configs"]
    torch.save(old, path)
    assert load_verifier(path).members == len(v.nets)
    torch.save(dict(d, configs=d["configs"][:1]), path)
    with pytest.raises(ValueError, match="1 network layouts for 3 networks"):
        load_verifier(path)
    # weights that do not fit the layout given for them: named, not torch's RuntimeError
    torch.save(dict(d, configs=[d["configs"][0]] * 3), path)
    with pytest.raises(ValueError, match=r"mixed.pt: network 3's weights do not fit"):
        load_verifier(path)


class _RecordingPatch(_Recording):
    """A patch verifier double: records the features and the patch."""

    needs_patch = True

    def __call__(self, x, patch):
        self.calls += 1
        self.seen += list(zip(np.atleast_2d(x), np.asarray(patch).reshape(-1, *PATCH_HW),
                              strict=True))
        return np.full(len(np.atleast_2d(x)), self.prob)


def test_patch_verifier_runs_alike_in_onnxruntime_and_torch():
    """The shipped patch verifier's networks exported to one onnxruntime graph (the default
    runtime) give the torch networks' probabilities, for one pose and for a batch, and
    leave the networks in eval mode."""
    from ledgepose.verifier import PatchPoseVerifier

    v = default_verifier()
    assert isinstance(v, PatchPoseVerifier) and v.runtime == "onnx"
    rng = np.random.default_rng(3)
    x = v.mean + 0.7 * v.std * rng.normal(size=(40, len(FEATURES)))
    from ledgepose.verifier import STRIP_CONTEXT, WIDE_CONTEXT

    assert v.contexts == (STRIP_CONTEXT, WIDE_CONTEXT)  # the shipped file reads both patches
    c = len(v.contexts)
    rows = np.linspace(-1.0, 1.0, PATCH_HW[0])[None, None, :, None]
    patches = 1200.0 + 40.0 * np.tanh(rng.normal(1.0, 2.0, (40, c, 1, 1)) * rows) \
        + rng.normal(0.0, 2.0, (40, c, *PATCH_HW))
    onnx_p = v(x, patches)
    one = v(x[0], patches[0])
    fresh = PatchPoseVerifier(v.nets, v.mean, v.std, v.threshold, companion=v.companion,
                              runtime="torch", contexts=v.contexts)
    torch_p = fresh(x, patches)
    assert onnx_p.shape == (40,) and 0.05 < onnx_p.std()  # not all saturated
    # The output is sqrt(networks' p x perceptrons' p): near 0 the square root magnifies a
    # 1e-8 difference (onnxruntime's sigmoid gives 0 where torch gives 3e-10) to 1e-5, so
    # the product is compared (it is what the networks' probability enters linearly).
    np.testing.assert_allclose(onnx_p ** 2, torch_p ** 2, atol=1e-6)
    np.testing.assert_allclose(onnx_p[torch_p > 0.01], torch_p[torch_p > 0.01], rtol=1e-4)
    assert one == pytest.approx(torch_p[0], abs=1e-6)
    assert all(not net.training for net in v.nets)
    with pytest.raises(ValueError, match="runtime"):
        PatchPoseVerifier(v.nets, v.mean, v.std, runtime="tensorrt")


def test_patch_verifier_falls_back_to_torch_when_the_export_fails(monkeypatch):
    """A failed ONNX export (or onnxruntime session) is a warning, not an error: the
    networks run in torch and give the same probabilities."""
    import ledgepose.export
    from ledgepose.verifier import PatchPoseVerifier

    v = default_verifier()
    fresh = PatchPoseVerifier(v.nets, v.mean, v.std, v.threshold, companion=v.companion,
                              contexts=v.contexts)

    def broken(*args, **kwargs):
        raise RuntimeError("no exporter here")

    monkeypatch.setattr(ledgepose.export, "export_onnx", broken)
    rng = np.random.default_rng(5)
    x = v.mean + 0.5 * v.std * rng.normal(size=(3, len(FEATURES)))
    patches = 1200.0 + rng.normal(0.0, 5.0, (3, len(v.contexts), *PATCH_HW))
    with pytest.warns(RuntimeWarning, match="no exporter here"):
        got = fresh(x, patches)
    assert fresh.runtime == "torch"
    ref = PatchPoseVerifier(v.nets, v.mean, v.std, v.threshold, companion=v.companion,
                            runtime="torch", contexts=v.contexts)(x, patches)
    np.testing.assert_allclose(got, ref, atol=1e-12)


def test_read_torch_kind_checks_each_thing_it_is_given(tmp_path):
    """Features and patch size are each checked when given (the patch size also without
    features), and a file that lacks them is a ValueError, not a KeyError."""
    import torch

    from ledgepose.weights import read_torch_kind

    path = tmp_path / "k.pt"
    torch.save({"kind": "k", "features": ["a", "b"], "patch_hw": [4, 5]}, path)
    assert read_torch_kind(path, "k", "thing", ("a", "b"), (4, 5))["patch_hw"] == [4, 5]
    assert read_torch_kind(path, "k", "thing", patch_hw=(4, 5))["features"] == ["a", "b"]
    with pytest.raises(ValueError, match="trained on features"):
        read_torch_kind(path, "k", "thing", features=("a",))
    with pytest.raises(ValueError, match=r"patches of rows x cols \[4, 5\].*\(4, 6\)"):
        read_torch_kind(path, "k", "thing", patch_hw=(4, 6))
    torch.save({"kind": "k"}, path)
    with pytest.raises(ValueError, match="trained on features None"):
        read_torch_kind(path, "k", "thing", features=("a",))


def test_pipeline_gives_the_patch_verifier_the_poses_strip(scene):
    from ledgepose.verifier import PATCH_HW, strip_patch

    rec = _RecordingPatch(0.9)
    pose, dbg = LedgePoseEstimator(_oracle(scene), verifier=rec)(
        scene.frame, camera=scene.camera, altitude_m=scene.altitude_m, return_debug=True)
    alts = dbg.geometry[0]["alternatives"]  # the pair search's second pair, scored too
    assert pose.score == pytest.approx(0.9) and len(alts) == 1 and len(rec.seen) == 2
    assert rec.calls == 1  # both poses in one call
    for (x, p), edges in zip(rec.seen, [dbg.geometry[0]["edges_raw"], alts[0]["edges_raw"]],
                             strict=True):
        assert x.shape == (len(FEATURES),) and p.shape == PATCH_HW
        np.testing.assert_allclose(p, strip_patch(scene.frame, edges,
                                                  (scene.camera.cx, scene.camera.cy)),
                                   rtol=1e-6)
    patch = rec.seen[0][1]
    # the strip is the ledge top: its middle rows differ from the rows beyond its edges
    mid = patch[18:22].mean()
    assert abs(mid - patch[:4].mean()) > 0.5 * patch.std() or \
        abs(mid - patch[-4:].mean()) > 0.5 * patch.std()
    # without a camera nothing is verified
    rec2 = _RecordingPatch(0.01)
    pose2 = LedgePoseEstimator(_oracle(scene), verifier=rec2,
                               config=PipelineConfig(min_score=0))(scene.frame)
    assert rec2.seen == [] and pose2 is not None


def _toy_patches(data: dict[str, np.ndarray], seed: int) -> dict[str, np.ndarray]:
    """:func:`_toy` poses with patches that alone tell the right ones: a bright middle
    band on right poses, none on the others; feature 0 is made useless."""
    from ledgepose.verifier import PATCH_HW

    rng = np.random.default_rng(seed)
    n = len(data["label"])
    p = rng.normal(size=(n, *PATCH_HW)).astype(np.float32)
    p[data["label"], 16:24] += 3.0
    out = dict(data, patch=p)
    out["features"] = data["features"].copy()
    out["features"][:, 0] = rng.normal(size=n)
    return out


def test_fit_patch_verifier_learns_from_the_patch_and_workers_change_nothing():
    from ledgepose.train.pose_verifier import choose_threshold, fit_patch_verifier, rates_at

    tr, va = _toy_patches(_toy(300, 0), 2), _toy_patches(_toy(200, 1), 3)
    right = (va["label"][0::2] & va["positive"]).sum() / va["positive"].sum()
    for bf16 in ("off", "on"):   # float32 and bfloat16 autocast both learn it
        v = fit_patch_verifier(tr, members=2, epochs=6, progress=False, bf16=bf16)
        s = v(va["features"], va["patch"])
        success, false = rates_at(s, va, choose_threshold(s, va, 0.02))
        assert false <= 0.02 and success >= 0.9 * right, bf16
        v2 = fit_patch_verifier(tr, members=2, epochs=6, progress=False, workers=2,
                                bf16=bf16)
        np.testing.assert_allclose(v2(va["features"], va["patch"]), s, rtol=1e-5)
    with pytest.raises(ValueError, match="patches=True"):
        fit_patch_verifier(_toy(20, 0))
    with pytest.raises(ValueError, match="members"):
        fit_patch_verifier(tr, members=0)


def test_fit_patch_verifier_builds_the_widths_it_is_given(tmp_path):
    import torch

    from ledgepose.train.pose_verifier import fit_patch_verifier
    from ledgepose.verifier import PatchPoseVerifier

    tr = _toy_patches(_toy(60, 0), 2)
    v = fit_patch_verifier(tr, members=1, epochs=1, progress=False, channels=(4, 6, 10),
                           hidden=12, bf16="off")
    net = v.nets[0]
    assert net.config["channels"] == [4, 6, 10] and net.config["hidden"] == 12
    assert [m.out_channels for m in net.conv if isinstance(m, torch.nn.Conv2d)] == [4, 6, 10]
    # fitted channels-last, saved and loaded back to the same scores
    v.save(tmp_path / "n.pt")
    back = PatchPoseVerifier.load(tmp_path / "n.pt")
    assert back.nets[0].config == net.config
    np.testing.assert_allclose(back(tr["features"], tr["patch"]),
                               v(tr["features"], tr["patch"]), rtol=1e-6)
    for bad in ((4, 6), (4, 0, 10)):
        with pytest.raises(ValueError, match="three positive widths"):
            fit_patch_verifier(tr, members=1, epochs=1, channels=bad)
    with pytest.raises(ValueError, match="hidden positive"):
        fit_patch_verifier(tr, members=1, epochs=1, hidden=0)
    with pytest.raises(ValueError, match="bf16 must be one of"):
        fit_patch_verifier(tr, members=1, epochs=1, bf16="fast")


def test_train_cli_patch_fits_ships_a_torch_file_and_replaces_the_json(tmp_path, capsys,
                                                                      monkeypatch):
    import ledgepose.weights
    from ledgepose.train.pose_verifier import cli
    from ledgepose.verifier import PatchPoseVerifier, ship_verifier

    base = ["--n", "12", "--negatives", "12", "--seed", "830100", "--val-n", "10",
            "--val-negatives", "10", "--val-seed", "831100"]
    args = [*base, "--patch", "--patch-epochs", "2", "--members", "1"]
    assert cli([*args, "--out", str(tmp_path / "v.json")]) == 2
    assert "not .json" in capsys.readouterr().out
    assert cli([*base, "--out", str(tmp_path / "v.pt")]) == 2  # a feature verifier to .pt
    assert cli([*args, "--patch-epochs", "0"]) == 2 and cli([*args, "--patch-members", "0"]) == 2
    out = tmp_path / "v.pt"
    assert cli([*args, "--patch-members", "2", "--epochs", "50", "--out", str(out)]) == 0
    assert "| <= 2 % |" in capsys.readouterr().out
    v = PatchPoseVerifier.load(out)
    assert v.members == 2 and v.meta["validation"]["frames"] == [10, 10]
    assert v.companion is not None and v.companion.members == 1  # --members 1 perceptron
    wdir = tmp_path / "w"
    wdir.mkdir()
    shutil.copyfile(ledgepose.weights.weights_dir() / "manifest.json", wdir / "manifest.json")
    (wdir / "pose_verifier.json").write_text("{}")   # the feature verifier shipped before
    dst = ship_verifier(out, wdir)
    man = json.loads((wdir / "manifest.json").read_text())
    assert dst.name == "pose_verifier.pt" and man["pose_verifier"]["file"] == dst.name
    assert not (wdir / "pose_verifier.json").exists()
    _loads_then_fails_when_damaged(monkeypatch, wdir, dst, PatchPoseVerifier)


# ------------------------------------------- the wide patch (a second context channel)


def test_strip_patch_context_sets_how_far_its_rows_reach():
    import cv2

    from ledgepose.verifier import PATCH_HW, STRIP_CONTEXT, WIDE_CONTEXT, strip_patch

    frame = np.zeros((300, 300), np.float32)
    frame[150:161, :] = 10.0
    frame[100:120, :] = 4.0   # a band well beyond the strip patch's reach
    frame = cv2.GaussianBlur(frame, (0, 0), 2.0)
    edges = np.array([[100.0, 150.0, 200.0, 150.0], [200.0, 160.0, 100.0, 160.0]])
    nadir = (150.0, 5.0)
    assert np.array_equal(strip_patch(frame, edges, nadir),
                          strip_patch(frame, edges, nadir, context=STRIP_CONTEXT))
    wide = strip_patch(frame, edges, nadir, context=WIDE_CONTEXT)
    k, px = WIDE_CONTEXT
    reach = k * 10 + px   # 84 px beyond each edge of the 10 px strip
    rows = np.linspace(150 - reach, 160 + reach, PATCH_HW[0])
    np.testing.assert_allclose(wide[:, 16], np.interp(rows, np.arange(300), frame[:, 150]),
                               atol=1e-4)
    # the far band (rows 100-119) shows in the wide patch; the strip patch stops at row 122
    assert wide[np.argmin(np.abs(rows - 110.0)), 16] == pytest.approx(4.0, abs=0.05)
    assert wide[:, 16].max() > 9.0


def _two_context_verifier(seed: int = 0):
    import torch
    from ledgepose.models.pose_verifier import PoseVerifierNet

    from ledgepose.verifier import STRIP_CONTEXT, WIDE_CONTEXT, PatchPoseVerifier

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    f = len(FEATURES)
    return PatchPoseVerifier([PoseVerifierNet(f, in_channels=2) for _ in range(2)],
                             rng.normal(size=f), rng.uniform(0.5, 2, f), 0.55,
                             contexts=(STRIP_CONTEXT, WIDE_CONTEXT))


def test_two_context_verifier_reads_both_patches_round_trips_and_names_bad_input(tmp_path):
    import torch

    from ledgepose.verifier import (
        PATCH_HW,
        STRIP_CONTEXT,
        WIDE_CONTEXT,
        PatchPoseVerifier,
        load_verifier,
        strip_patch,
    )

    v = _two_context_verifier()
    rng = np.random.default_rng(4)
    frame = rng.normal(300.0, 5.0, (120, 160)).astype(np.float32)
    edges = np.array([[20.0, 50.0, 140.0, 55.0], [20.0, 60.0, 140.0, 65.0]])
    p = v.patch(frame, edges, (80.0, 110.0))
    assert p.shape == (2, *PATCH_HW)
    for c, ctx in enumerate((STRIP_CONTEXT, WIDE_CONTEXT)):
        np.testing.assert_array_equal(p[c], strip_patch(frame, edges, (80.0, 110.0),
                                                        context=ctx))
    x = rng.normal(size=(4, len(FEATURES)))
    ps = rng.normal(size=(4, 2, *PATCH_HW)).astype(np.float32)
    prob = v(x, ps)   # onnxruntime
    torch_v = PatchPoseVerifier(v.nets, v.mean, v.std, v.threshold, runtime="torch",
                                contexts=v.contexts)
    np.testing.assert_allclose(prob, torch_v(x, ps), atol=1e-6)
    assert v(x[2], ps[2]) == pytest.approx(prob[2], abs=1e-6)
    # each channel is standardised on its own: scaling one leaves the probability
    scaled = ps.copy()
    scaled[:, 1] = 3.0 * scaled[:, 1] + 7.0
    np.testing.assert_allclose(v(x, scaled), prob, rtol=1e-4)
    path = tmp_path / "wide.pt"
    v.save(path)
    back = load_verifier(path)
    assert back.contexts == v.contexts and back.nets[0].config["in_channels"] == 2
    np.testing.assert_allclose(back(x, ps), prob, rtol=1e-6)
    with pytest.raises(ValueError, match=r"2 channel\(s\)"):
        v(x, ps[:, 0])   # one channel for a two-context verifier
    with pytest.raises(ValueError, match=r"networks read \[2\] patch channel"):
        PatchPoseVerifier(v.nets, v.mean, v.std, contexts=(STRIP_CONTEXT,))
    with pytest.raises(ValueError, match="contexts"):
        PatchPoseVerifier(v.nets, v.mean, v.std, contexts=(1.0, 2.0))
    d = torch.load(path, weights_only=True)
    d["contexts"] = [list(STRIP_CONTEXT)]
    torch.save(d, path)
    with pytest.raises(ValueError, match="wide.pt"):
        load_verifier(path)


class _RecordingTwoPatch(_Recording):
    """A two-context patch verifier double: it makes its own patches (``patch``)."""

    needs_patch = True

    def patch(self, frame, edges, nadir_px):
        from ledgepose.verifier import STRIP_CONTEXT, WIDE_CONTEXT, strip_patch

        return np.stack([strip_patch(frame, edges, nadir_px, context=c)
                         for c in (STRIP_CONTEXT, WIDE_CONTEXT)])

    def __call__(self, x, patch):
        self.calls += 1
        self.seen += list(zip(np.atleast_2d(x), np.asarray(patch).reshape(-1, 2, *PATCH_HW),
                              strict=True))
        return np.full(len(np.atleast_2d(x)), self.prob)


def test_pipeline_gives_a_two_context_verifier_its_own_patches(scene):
    from ledgepose.verifier import WIDE_CONTEXT, strip_patch

    rec = _RecordingTwoPatch(0.9)
    pose, dbg = LedgePoseEstimator(_oracle(scene), verifier=rec)(
        scene.frame, camera=scene.camera, altitude_m=scene.altitude_m, return_debug=True)
    assert pose.score == pytest.approx(0.9) and len(rec.seen) >= 1
    _, p = rec.seen[0]
    nadir = (scene.camera.cx, scene.camera.cy)
    np.testing.assert_allclose(p[1], strip_patch(scene.frame, dbg.geometry[0]["edges_raw"],
                                                 nadir, context=WIDE_CONTEXT), rtol=1e-6)


def test_fit_patch_verifier_reads_the_second_channel_and_checks_the_contexts():
    from ledgepose.train.pose_verifier import choose_threshold, fit_patch_verifier, rates_at
    from ledgepose.verifier import STRIP_CONTEXT, WIDE_CONTEXT

    def two(d, seed):
        rng = np.random.default_rng(seed)
        one = _toy_patches(d, seed)
        # the signal only in the second channel: the first is noise
        noise = rng.normal(size=one["patch"].shape).astype(np.float32)
        return dict(one, patch=np.stack([noise, one["patch"]], 1))

    tr, va = two(_toy(300, 0), 2), two(_toy(200, 1), 3)
    ctx = (STRIP_CONTEXT, WIDE_CONTEXT)
    v = fit_patch_verifier(tr, members=1, epochs=12, progress=False, contexts=ctx)
    assert v.contexts == ctx
    s = v(va["features"], va["patch"])
    right = (va["label"][0::2] & va["positive"]).sum() / va["positive"].sum()
    success, false = rates_at(s, va, choose_threshold(s, va, 0.02))
    assert false <= 0.02 and success >= 0.7 * right
    # the same fit on the first (noise) channel alone learns next to nothing
    first = fit_patch_verifier(dict(tr, patch=tr["patch"][:, 0]), members=1, epochs=12,
                               progress=False)
    s1 = first(va["features"], va["patch"][:, 0])
    assert rates_at(s1, va, choose_threshold(s1, va, 0.02))[0] < 0.5 * success
    with pytest.raises(ValueError, match=r"2 channel\(s\) but 1 context"):
        fit_patch_verifier(tr, members=1, epochs=1, progress=False)


def test_train_cli_patch_reads_the_wide_patch_unless_no_wide(tmp_path, capsys):
    from ledgepose.train.pose_verifier import cli
    from ledgepose.verifier import WIDE_CONTEXT, PatchPoseVerifier

    base = ["--n", "12", "--negatives", "12", "--seed", "830300", "--val-n", "10",
            "--val-negatives", "10", "--val-seed", "831300", "--members", "1",
            "--epochs", "50"]
    assert cli([*base, "--wide"]) == 2 and cli([*base, "--no-wide"]) == 2
    assert "--wide / --no-wide need --patch" in capsys.readouterr().out
    out = tmp_path / "w.pt"
    # --patch reads the wide patch too by default (as the shipped file); --no-wide does not
    assert cli([*base, "--patch", "--patch-epochs", "2", "--patch-members", "1",
                "--out", str(out)]) == 0
    v = PatchPoseVerifier.load(out)
    assert v.contexts[1] == WIDE_CONTEXT and v.nets[0].config["in_channels"] == 2
    assert cli([*base, "--patch", "--no-wide", "--patch-epochs", "2", "--patch-members", "1",
                "--out", str(out)]) == 0
    v = PatchPoseVerifier.load(out)
    assert len(v.contexts) == 1 and v.nets[0].config["in_channels"] == 1
    # the networks' widths, and what is wrong with bad ones
    assert cli([*base, "--patch", "--patch-epochs", "1", "--patch-members", "1",
                "--patch-channels", "4,6,8", "--patch-hidden", "10", "--bf16", "off",
                "--out", str(out)]) == 0
    v = PatchPoseVerifier.load(out)
    assert v.nets[0].config["channels"] == [4, 6, 8] and v.nets[0].config["hidden"] == 10
    capsys.readouterr()
    for bad in (["--patch-channels", "4,6"], ["--patch-channels", "4,x,8"],
                ["--patch-channels", "4,0,8"], ["--patch-hidden", "0"]):
        assert cli([*base, "--patch", *bad]) == 2, bad
        assert "--patch-channels must be three positive integers" in capsys.readouterr().out


def test_a_threshold_chosen_after_the_fit_is_listed_with_how_it_was_chosen(tmp_path):
    """A verifier whose threshold was chosen again on other frames (the weights untouched)
    ships that threshold and its ``threshold_choice`` record; one without lists none."""
    import ledgepose.weights
    from ledgepose.verifier import load_verifier, ship_verifier

    wdir = tmp_path / "w"
    wdir.mkdir()
    shutil.copyfile(ledgepose.weights.weights_dir() / "manifest.json", wdir / "manifest.json")
    v = _two_context_verifier()
    v.save(tmp_path / "plain.pt")
    ship_verifier(tmp_path / "plain.pt", wdir)
    entry = json.loads((wdir / "manifest.json").read_text())["pose_verifier"]
    assert entry["threshold"] == pytest.approx(0.55) and "threshold_choice" not in entry
    v.meta["threshold_choice"] = {"max_false": 0.02, "threshold": 0.61, "previous": 0.55}
    v.threshold = 0.61
    v.save(tmp_path / "retuned.pt")
    assert load_verifier(tmp_path / "retuned.pt").threshold == pytest.approx(0.61)
    ship_verifier(tmp_path / "retuned.pt", wdir)
    entry = json.loads((wdir / "manifest.json").read_text())["pose_verifier"]
    assert entry["threshold"] == pytest.approx(0.61)
    assert entry["threshold_choice"] == {"max_false": 0.02, "threshold": 0.61, "previous": 0.55}


def test_threshold_for_stops_all_but_max_false_of_the_empty_frames():
    from ledgepose.train.pose_verifier import threshold_for

    neg = np.array([0.9, 0.2, -np.inf, 0.7, 0.5, -np.inf, 0.1, 0.3, 0.6, 0.4])
    t = threshold_for(neg, 0.2)   # two of ten may pass: 0.9 and 0.7
    assert t == np.nextafter(0.6, np.inf) and (neg >= t).sum() == 2
    assert threshold_for(neg, 0.8) == 0.0           # the ninth is "no pose": nothing to stop
    assert threshold_for(np.array([1.0, 1.0]), 0.0) == 1.0
