"""LedgePoseEstimator: composition (prior, margin, score), all=True, batch(), frame forms, bad
input, timings; and the shipped model end to end on rendered frames (onnx and torch)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import ledgepose as lp
from ledgepose import geometry
from ledgepose.io import celsius_to_counts, counts_to_celsius, palette
from ledgepose.pipeline import (
    STAGES,
    LedgePoseEstimator,
    PipelineConfig,
    default_geometry_config,
    same_ledge,
)
from ledgepose.synth.thermal import render_scene
from ledgepose.types import Detection

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ledge_doubles import OracleDetector, frame_key, oracle_entry, sample_scenes  # noqa: E402

PRESET = "optris-pi450-o53"


def _angle_err(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


@pytest.fixture(scope="module")
def sample():
    return sample_scenes()


@pytest.fixture(scope="module")
def scenes(sample):
    """The bundled sample's frames with a ledge (rendered, truth known)."""
    return [s for s in sample if s.ledge is not None]


@pytest.fixture(scope="module")
def negatives(sample):
    return [s for s in sample if s.ledge is None]


def _oracle(scenes, score: float = 1.0) -> OracleDetector:
    return OracleDetector({frame_key(s.frame): oracle_entry(s) for s in scenes}, score=score)


def test_config_checks():
    with pytest.raises(ValueError, match="max_candidates"):
        PipelineConfig(max_candidates=0)
    with pytest.raises(ValueError, match="min_score"):
        PipelineConfig(min_score=1.5)
    for bad in (0.0, -5.0, math.inf, True, "382"):
        with pytest.raises(ValueError, match="lsd_reference_width_px"):
            PipelineConfig(lsd_reference_width_px=bad)


def test_lsd_scale_shrinks_on_wide_frames_only(monkeypatch):
    """On frames wider than the reference the geometry stage gets LSD's scale times
    reference / width; frames up to it, and the setting off, get the configured scale."""
    from ledgepose.synth.thermal import render_scene

    seen = []
    real = geometry.estimate

    def spy(frame, box, **kw):
        seen.append((frame.shape[1], kw["config"].segments.lsd_scale))
        return real(frame, box, **kw)

    monkeypatch.setattr(geometry, "estimate", spy)
    wide = render_scene(7, preset="flir-boson-640", negative=False)
    small = render_scene(8, preset="flir-lepton-3.5", negative=False)
    base = default_geometry_config().segments.lsd_scale
    for cfg, want_wide in ((PipelineConfig(min_score=0), base * 382.0 / 640.0),
                           (PipelineConfig(min_score=0, lsd_reference_width_px=None), base),
                           (PipelineConfig(min_score=0, lsd_reference_width_px=800.0), base)):
        seen.clear()
        for sc in (wide, small):
            det = Detection(box=tuple(sc.ledge.box), score=0.9, label="ledge",
                            angle_deg=sc.ledge.orientation_deg)
            LedgePoseEstimator(lambda f, d=det: [d], config=cfg)(sc.frame, camera=sc.camera,
                                                                 altitude_m=sc.altitude_m)
        assert seen == [(640, pytest.approx(want_wide)), (160, base)], cfg


def test_composition_prior_margin_and_score(scenes, monkeypatch):
    """The pipeline hands geometry the detector's box, a config with a wider crop margin and
    the angle prior; the score is detector x geometry; the pose is geometry's otherwise."""
    scene = scenes[0]
    calls = []
    real = geometry.estimate

    def spy(frame, box, **kw):
        calls.append((tuple(box), kw))
        return real(frame, box, **kw)

    monkeypatch.setattr(geometry, "estimate", spy)
    est = LedgePoseEstimator(_oracle(scenes, score=0.5), config=PipelineConfig(min_score=0))
    pose, debug = est(scene.frame, camera=scene.camera, altitude_m=scene.altitude_m,
                      return_debug=True)
    (box, kw), = calls
    assert box == tuple(scene.ledge.box) and pose.box == box
    assert kw["prior_deg"] == pytest.approx(scene.ledge.orientation_deg)
    assert kw["config"] == default_geometry_config()
    assert kw["config"].crop_margin_frac > geometry.GeometryConfig().crop_margin_frac
    x0, y0, x1, y1 = debug.crops[0]  # the searched crop holds the box and a margin
    assert x0 <= max(box[0], 0) and x1 >= min(box[2], 381) and y0 <= max(box[1], 0)
    ref = real(scene.frame, box, camera=scene.camera, altitude_m=scene.altitude_m,
               config=kw["config"], prior_deg=scene.ledge.orientation_deg)
    assert pose.score == pytest.approx(0.5 * ref.score)
    assert pose.orientation_deg == pytest.approx(ref.orientation_deg)
    assert pose.width_m == pytest.approx(ref.width_m)
    calls.clear()
    LedgePoseEstimator(_oracle(scenes), config=PipelineConfig(use_angle_prior=False))(
        scene.frame)
    assert calls[0][1]["prior_deg"] is None


def test_oracle_boxes_give_accurate_poses(scenes):
    """With the true boxes, the composed pipeline gets most sample ledges right (orientation
    < 2 deg, width < 10 %). Measured 5 of 7 on 13 Dec (two width misses in geometry's pair
    choice); the issue's 97 % target is a bench number, not reached yet (see the report).
    Every pose is returned (``min_score=0``): this is about the poses, not the threshold."""
    est = LedgePoseEstimator(_oracle(scenes), config=PipelineConfig(min_score=0))
    good = 0
    for s in scenes:
        pose = est(s.frame, camera=s.camera, altitude_m=s.altitude_m)
        assert pose is None or isinstance(pose, lp.LedgePose)
        good += (pose is not None and _angle_err(pose.orientation_deg, s.ledge.orientation_deg)
                 < 2.0 and abs(pose.width_m / s.ledge.width_m - 1) < 0.1)
    assert good >= 5


def test_no_detection_is_none_not_error(scenes, negatives):
    est = LedgePoseEstimator(_oracle(scenes))
    neg = negatives[0].frame
    assert est(neg) is None
    assert est(neg, all=True) == []
    pose, debug = est(neg, return_debug=True)
    assert pose is None and debug.detections == [] and debug.chosen is None


def test_all_returns_each_ledge_once(scenes):
    """Two overlapping boxes on one ledge are one ledge; a box on nothing adds none."""
    s = scenes[1]
    x1, y1, x2, y2 = s.ledge.box

    class Two:
        def __call__(self, frame):
            return [Detection((x1, y1, x2, y2), 0.9, "ledge", s.ledge.orientation_deg),
                    Detection((x1 + 2, y1 + 2, x2 + 2, y2 + 2), 0.6, "ledge",
                              s.ledge.orientation_deg)]

    est = LedgePoseEstimator(Two())
    poses = est(s.frame, all=True)
    assert len(poses) == 1 and poses[0].score <= 0.9
    best, debug = est(s.frame, return_debug=True)
    assert best == poses[0] and 1 <= len(debug.crops) <= 2
    assert same_ledge(best, best)


@pytest.mark.parametrize("second_score, searched", [(0.6, 2), (0.4, 1)])
def test_best_of_candidates_with_pruning(scenes, monkeypatch, second_score, searched):
    """Boxes are searched best first; a box whose detector score cannot beat the best pose
    so far (geometry scores <= 1) is skipped; the best combined score wins."""
    s = scenes[0]
    geo_score = {0: 0.5, 1: 0.9}  # by candidate index

    def fake(frame, box, **kw):
        k = int(box[0] > 1000)
        pose = lp.LedgePose(box=tuple(box), score=geo_score[k], edges=((0, 0, 1, 1),) * 2,
                            orientation_deg=10.0 * (k + 1), width_px=5.0)
        return pose, {"crop_box": tuple(box), "timings_ms": {"segments": 1.0}}

    monkeypatch.setattr(geometry, "estimate", fake)

    class Two:
        def __call__(self, frame):
            return [Detection((0, 0, 10, 10), 0.9), Detection((1001, 0, 1010, 10), second_score)]

    pose, debug = LedgePoseEstimator(Two())(s.frame, return_debug=True)
    assert len(debug.crops) == searched
    if searched == 2:  # 0.6 * 0.9 = 0.54 beats 0.9 * 0.5 = 0.45
        assert pose.orientation_deg == 20.0 and pose.score == pytest.approx(0.54)
    else:
        assert pose.orientation_deg == 10.0 and pose.score == pytest.approx(0.45)
    assert debug.chosen == searched - 1
    assert LedgePoseEstimator(Two(), config=PipelineConfig(min_score=0.6))(s.frame) is None


def test_batch_matches_single_frames_and_batches_the_detector(scenes, negatives):
    frames = [s.frame for s in [*scenes[:4], negatives[0]]]
    alts = [s.altitude_m for s in [*scenes[:4], negatives[0]]]
    det = _oracle(scenes)
    est = LedgePoseEstimator(det)
    cam = scenes[0].camera
    out = est.batch(frames, camera=cam, altitude_m=alts, batch_size=2)
    assert det.batch_calls == 3 and len(out) == 5 and out[-1] is None
    for f, a, p in zip(frames, alts, out, strict=True):
        q = est(f, camera=cam, altitude_m=a)
        assert (p is None) == (q is None)
        if p is not None:
            assert p.orientation_deg == pytest.approx(q.orientation_deg)
            assert p.width_m == pytest.approx(q.width_m)
    assert set(STAGES) <= set(est.last_timings)
    with pytest.raises(ValueError, match="altitude_m"):
        est.batch(frames, altitude_m=[3.0])


def test_frame_forms_agree(scenes):
    """uint16 counts, float degC, torch tensors, uint8 and palette RGB: same ledge."""
    s = scenes[2]
    ref = oracle_entry(s)
    degc = counts_to_celsius(s.frame)

    class Box:
        def __call__(self, frame):
            return [Detection(tuple(ref["box"]), 1.0, "ledge", ref["angle_deg"])]

    # every pose returned: this compares the forms' poses, not a threshold (the true box
    # with the detector boxes' crop margin scores ~0.05 here). LSD at 0.8 of the resolution,
    # as for true boxes: this ledge is a close call between two pairs (widths 0.164 and
    # 0.180 m, truth 0.164), and at the pipeline's coarser 0.6 the uint16 and uint8 forms
    # fall on different sides of it; the forms are what this test is about
    est = LedgePoseEstimator(Box(), config=PipelineConfig(min_score=0.0),
                             geometry_config=default_geometry_config(lsd_scale=0.8))
    norm = lp.io.robust_normalize(s.frame)
    u8 = (norm * 255).astype(np.uint8)
    forms = {"uint16": s.frame, "degC": degc, "torch": torch.from_numpy(degc),
             "torch_chw": torch.from_numpy(degc)[None], "uint8": u8,
             "iron": palette("iron")[u8]}
    base = est(s.frame, camera=s.camera, altitude_m=s.altitude_m)
    assert base is not None
    for name, frame in forms.items():
        pose = est(frame, camera=s.camera, altitude_m=s.altitude_m)
        assert pose is not None, name
        assert _angle_err(pose.orientation_deg, base.orientation_deg) < 1.0, name
        assert pose.width_m == pytest.approx(base.width_m, rel=0.05), name
    assert np.array_equal(celsius_to_counts(degc), s.frame)


@pytest.mark.parametrize("frame, exc, match", [
    ("not a frame", TypeError, "frame"),
    (np.zeros((2, 3, 4, 5), np.uint16), ValueError, "shape"),
    (np.zeros((288, 382, 4), np.uint8), ValueError, "shape"),
    (np.full((288, 382), np.nan, np.float32), ValueError, "finite"),
    (np.zeros((288, 382), np.bool_), TypeError, "dtype"),
    (np.zeros((0, 382), np.uint16), ValueError, "empty"),
])
def test_bad_frames_raise_naming_the_argument(scenes, frame, exc, match):
    est = LedgePoseEstimator(_oracle(scenes))
    with pytest.raises(exc, match=match):
        est(frame)


def test_bad_camera_and_altitude(scenes):
    s = scenes[0]
    est = LedgePoseEstimator(_oracle(scenes))
    with pytest.raises(ValueError, match="camera is 160x120"):
        est(s.frame, camera=lp.Camera.preset("flir-lepton-3.5"))
    with pytest.raises(TypeError, match="camera"):
        est(s.frame, camera="optris")
    with pytest.raises(ValueError, match="altitude_m"):
        est(s.frame, camera=s.camera, altitude_m=-2.0)
    with pytest.raises(TypeError, match="detector"):
        LedgePoseEstimator(detector=42)
    with pytest.raises(ValueError, match="runtime"):
        LedgePoseEstimator.from_pretrained(runtime="tensorrt")


def test_timings_cover_every_stage(scenes):
    est = LedgePoseEstimator(_oracle(scenes))
    s = scenes[3]
    est(s.frame, camera=s.camera, altitude_m=s.altitude_m)
    t = est.last_timings
    assert set(STAGES) | {"geometry", "total"} <= set(t)
    assert all(v >= 0 for v in t.values())
    assert t["total"] >= t["preprocess"] + t["detector"]
    assert t["segments"] > 0 and t["search"] > 0  # geometry reports its own stage times
    assert sum(t[k] for k in STAGES[2:]) <= t["geometry"] + 1e-6 + 0.05 * t["total"]


# ------------------------------------------------------------------ the shipped model
@pytest.fixture(scope="module")
def shipped():
    return {rt: LedgePoseEstimator.from_pretrained(runtime=rt) for rt in ("onnx", "torch")}


def test_shipped_model_end_to_end(shipped):
    scenes = [render_scene(7000 + i, preset=PRESET) for i in range(12)]
    negs = [render_scene(7100 + i, preset=PRESET, negative=True) for i in range(6)]
    est = shipped["onnx"]
    ok = 0
    for s in scenes:
        pose = est(s.frame, camera=s.camera, altitude_m=s.altitude_m)
        ok += (pose is not None and _angle_err(pose.orientation_deg, s.ledge.orientation_deg)
               < 2.0 and abs(pose.width_m / s.ledge.width_m - 1) < 0.1)
    # Regression floor at the shipped model's measured level (3 of 12 at 2026-12-13); the
    # issue's target (>= 97 %) is not met yet. The bench holds the real numbers.
    assert ok >= 2, ok
    assert sum(est(n.frame) is not None for n in negs) <= 1


def test_int8_runtime_end_to_end():
    """The estimator on the shipped INT8 detector: loads, and finds the ledges the float
    detector finds on most frames (its boxes differ slightly, so the poses may too)."""
    a_est = LedgePoseEstimator.from_pretrained(runtime="onnx")
    b_est = LedgePoseEstimator.from_pretrained(runtime="onnx-int8")
    assert b_est.detector.runtime == "onnx-int8"
    same = 0
    for i in range(6):
        s = render_scene(7200 + i, preset=PRESET)
        a = a_est(s.frame, camera=s.camera, altitude_m=s.altitude_m)
        b = b_est(s.frame, camera=s.camera, altitude_m=s.altitude_m)
        same += (a is None and b is None) or (
            a is not None and b is not None
            and _angle_err(a.orientation_deg, b.orientation_deg) < 2.0)
    assert same >= 4, same


def test_onnx_and_torch_agree(shipped):
    for i in range(4):
        s = render_scene(7200 + i, preset=PRESET)
        a = shipped["onnx"](s.frame, camera=s.camera, altitude_m=s.altitude_m)
        b = shipped["torch"](s.frame, camera=s.camera, altitude_m=s.altitude_m)
        assert (a is None) == (b is None)
        if a is not None:
            assert _angle_err(a.orientation_deg, b.orientation_deg) < 0.5
            assert a.score == pytest.approx(b.score, abs=0.02)


def test_bench_pipeline_command(tmp_path, monkeypatch, capsys):
    """The bench runs every runtime in a fresh process and reports every number it promises
    (here with the oracle detector on 3 rendered frames: a smoke test, not a measurement)."""
    from ledgepose.bench.pipeline import _cached_set, cli

    cache = tmp_path / "set.npz"
    data = _cached_set(str(cache), 2, 1, 555, progress=True)
    assert "rendering frames" in capsys.readouterr().err
    table = {}
    for i, frame in enumerate(data["frames"][:2]):
        preset = ("optris-pi450-o29", "optris-pi450-o53", "optris-pi450-o80")[i % 3]
        table[frame_key(frame)] = oracle_entry(render_scene(555 + i, preset=preset,
                                                            negative=False))
    (tmp_path / "oracle.json").write_text(json.dumps(table))
    monkeypatch.setenv("LEDGEPOSE_ORACLE", str(tmp_path / "oracle.json"))
    tests_dir = str(Path(__file__).resolve().parent)
    monkeypatch.setenv("PYTHONPATH", tests_dir)
    monkeypatch.syspath_prepend(tests_dir)
    out = tmp_path / "bench.json"
    code = cli(["--n", "2", "--negatives", "1", "--seed", "555", "--cache", str(cache),
                "--warmup", "1", "--out", str(out), "--estimator",
                "ledge_doubles:oracle_estimator"])
    assert code == 0
    res = json.loads(out.read_text())
    assert [r["runtime"] for r in res["results"]] == ["onnx", "onnx-int8", "torch"]
    for r in res["results"]:
        assert r["frames"] == 3 and r["positives"] == 2 and r["negatives"] == 1
        assert r["frames_per_s"] > 0 and r["p99_ms"] >= r["p50_ms"] > 0
        assert r["peak_rss_mib"] > 50 and r["false_pose_rate"] == 0.0
        assert 0.0 <= r["wrong_pose_rate"] <= 1.0 - r["success_rate"]
        assert set(STAGES) <= set(r["stage_ms"])
    printed, progress = capsys.readouterr()
    assert "| onnx |" in printed and "| onnx-int8 |" in printed
    assert "measured 3 of 3: torch, 1 process(es), 3 frames" in progress
    # two processes sharing the frames: every frame once, in order, the same poses
    assert cli(["--n", "2", "--negatives", "1", "--seed", "555", "--cache", str(cache),
                "--warmup", "1", "--out", str(out), "--runtimes", "onnx", "--processes", "2",
                "--estimator", "ledge_doubles:oracle_estimator"]) == 0
    one, two = json.loads(out.read_text())["results"]
    assert one["processes"] == 1 and two["processes"] == 2 and two["frames"] == 3
    assert two["per_frame"] == one["per_frame"] and two["frames_per_s"] > 0
    assert "| onnx, 2 processes |" in capsys.readouterr().out
    assert cli(["--runtimes", "onnx,int4", "--out", str(out)]) == 2
    assert cli(["--processes", "0", "--out", str(out)]) == 2
    # without the camera (or the altitude): poses judged back-projected with the true ones,
    # every pose returned, and the table of thresholds
    for without in ("camera", "altitude"):
        assert cli(["--n", "2", "--negatives", "1", "--seed", "555", "--cache", str(cache),
                    "--warmup", "0", "--out", str(out), "--runtimes", "onnx", "--without",
                    without, "--min-score", "0", "--sweep", "0,0.2,1",
                    "--estimator", "ledge_doubles:oracle_estimator"]) == 0
        res = json.loads(out.read_text())
        assert res["without"] == without and res["min_score"] == 0.0
        (row,) = res["results"]
        assert row["success_rate"] == 1.0, row["per_frame"]  # true boxes: right poses
        scores = [p["score"] for p in row["per_frame"][:2]]
        printed = capsys.readouterr().out
        assert "| onnx | 0 | 100.0% (2 of 2) | 0.0% (0) | 0.0% (0 of 1) |" in printed
        kept = sum(s >= 0.2 for s in scores)
        assert f"| onnx | 0.2 | {50.0 * kept:.1f}% ({kept} of 2) |" in printed
        assert "| onnx | 1 | 0.0% (0 of 2) |" in printed or max(scores) >= 1.0
    assert cli(["--min-score", "1.5", "--out", str(out)]) == 2
    assert cli(["--min-score", "0", "--sweep", "x", "--out", str(out)]) == 2


def test_bench_summary_counts_right_wrong_and_false_poses():
    """Success counts right poses on ledge frames, wrong poses the ledge frames given a pose
    that misses the criterion, false poses the empty frames given any pose."""
    from ledgepose.bench.pipeline import format_sweep, format_table, summarize

    truth = {"positive": [True, True, True, False, False],
             "orientation_deg": [30.0, 30.0, 30.0, math.nan, math.nan],
             "width_m": [0.2, 0.2, 0.2, math.nan, math.nan]}
    poses = [[30.5, 0.21, 0.9], [30.0, 0.3, 0.8], None, [10.0, 0.2, 0.7], None]
    raw = {"runtime": "onnx", "latency_ms": [1.0] * 5, "cpu_ms": [1.0] * 5, "poses": poses,
           "peak_rss_mib": 100.0, "load_s": 0.1, "stage_ms": {"total": 1.0}}
    row = summarize(raw, truth)
    assert row["success_rate"] == pytest.approx(1 / 3)
    assert row["wrong_pose_rate"] == pytest.approx(1 / 3)
    assert row["false_pose_rate"] == pytest.approx(1 / 2)
    assert "| 33.3% (3) | 33.3% | 50.0% (2) |" in format_table([row])
    sweep = format_sweep([row], [0.75])
    assert "| onnx | 0.75 | 33.3% (1 of 3) | 33.3% (1) | 0.0% (0 of 2) |" in sweep
    # poses without sigmas (3 values): no sigma coverage
    assert math.isnan(row["width_within_1_sigma"]) and "| - / - % |" in format_table([row])


def test_bench_summary_tables_sigma_coverage_of_right_poses():
    """The right poses' errors against their own sigmas: here the first right pose's width
    error (0.01 m) is inside its 0.02 m sigma and its 0.5 deg inside 1 deg, the second's
    outside both; the wrong pose does not count."""
    from ledgepose.bench.pipeline import format_table, summarize

    truth = {"positive": [True, True, True], "orientation_deg": [30.0, 30.0, 30.0],
             "width_m": [0.2, 0.2, 0.2]}
    poses = [[30.5, 0.21, 0.9, 1.0, 0.02], [31.0, 0.19, 0.8, 0.5, 0.005],
             [30.0, 0.3, 0.8, 1.0, 1.0]]
    raw = {"runtime": "onnx", "latency_ms": [1.0] * 3, "cpu_ms": [1.0] * 3, "poses": poses,
           "peak_rss_mib": 100.0, "load_s": 0.1, "stage_ms": {"total": 1.0}}
    row = summarize(raw, truth)
    assert row["width_within_1_sigma"] == 0.5 and row["orientation_within_1_sigma"] == 0.5
    assert "| 50 / 50 % |" in format_table([row])


def test_bench_pipeline_presets(tmp_path, capsys):
    """Other cameras than the 382x288 ones: the frames are theirs, the cache tells the sets
    apart, and an unknown preset or a mix of frame sizes is a usage error naming it."""
    from ledgepose.bench.pipeline import _cached_set, check_presets, cli

    cache = tmp_path / "set.npz"
    lepton = _cached_set(str(cache), 2, 1, 555, presets=("flir-lepton-3.5",))
    assert lepton["frames"].shape == (3, 120, 160) and lepton["frames"].dtype == np.uint16
    assert [c["width"] for c in lepton["cameras"]] == [160] * 3
    assert list(lepton["positive"]) == [True, True, False]
    optris = _cached_set(str(cache), 2, 1, 555)  # the same file, the default presets
    assert optris["frames"].shape == (3, 288, 382)
    assert _cached_set(str(cache), 2, 1, 555)["frames"].shape == (3, 288, 382)
    assert check_presets(["optris-pi450-o29", "optris-pi450-o80"]) == (
        "optris-pi450-o29", "optris-pi450-o80")
    with pytest.raises(ValueError, match="different sizes"):
        check_presets(["flir-lepton-3.5", "flir-boson-640"])
    with pytest.raises(ValueError, match="unknown camera preset.*'nope'"):
        check_presets(["nope"])
    with pytest.raises(ValueError, match="at least one"):
        check_presets([])
    out = tmp_path / "bench.json"
    assert cli(["--preset", "nope", "--out", str(out)]) == 2
    assert "--preset: unknown camera preset" in capsys.readouterr().err
    assert cli(["--preset", "flir-lepton-3.5", "--preset", "flir-boson-640",
                "--out", str(out)]) == 2
    assert not out.exists()


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="needs Linux's /proc")
def test_bench_peak_rss_is_the_workers_own():
    """A spawned bench worker's peak RSS does not count what its parent holds (getrusage's
    ru_maxrss of a fork + exec child does: every row once read the parent's)."""
    import multiprocessing as mp

    from ledgepose.bench.pipeline import peak_rss_mib

    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as pool:
        alone = pool.apply(peak_rss_mib)
    held = np.ones(768 * 2**20 // 8)  # 768 MiB, touched: resident in the parent
    with ctx.Pool(1) as pool:
        beside = pool.apply(peak_rss_mib)
    assert peak_rss_mib() >= 768 + 0.5 * alone  # it measures real memory
    assert 20 < alone < 700 and abs(beside - alone) < 64, (alone, beside)
    del held
