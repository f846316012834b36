"""``ledgepose batch`` / ``detect`` / ``demo``: rows, bad files, SIGKILL + resume, workers, CSV,
altitude file, exit codes.

The machinery tests use ``tests/ledge_doubles.py``'s oracle detector (the true box of each
rendered frame) in front of the real geometry stage, so that they test the batch machinery and
not detection quality; ``test_demo_*`` runs the shipped model on the bundled sample.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

import ledgepose as lp
from ledgepose.batch import (
    cli_batch,
    cli_demo,
    cli_detect,
    list_frames,
    load_rows,
    read_altitude_file,
    sample_dir,
)
from ledgepose.io import counts_to_celsius, read_frame

TESTS = Path(__file__).resolve().parent
sys.path.insert(0, str(TESTS))
from ledge_doubles import (  # noqa: E402
    OracleDetector,
    frame_key,
    oracle_entry,
    oracle_pipeline,
    sample_scenes,
)

ORACLE = "ledge_doubles:oracle_estimator"
PRESET = "optris-pi450-o53"
GOOD = ["a_00.png", "a_01.tiff", "a_02.png", "sub/b_00.png", "sub/b_01.png",
        "sub/deeper/c_00.png", "sub/deeper/c_01.png"]  # the 7 sample positives
BAD = {"empty.png": "empty", "sub/truncated.png": "decode", "notes.png": "decode",
       "nan.npy": "finite"}
NEG = "sub/neg_00.png"
DEGC = "sub/degc_00.npy"


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> dict:
    """A folder of good frames (PNG, TIFF, degC NPY, subfolders; the bundled sample frames),
    one negative, bad files, a text file that is not a frame; the oracle table and the truth
    per path."""
    root = tmp_path_factory.mktemp("flight")
    scenes = sample_scenes()
    positives = [s for s in scenes if s.ledge is not None]
    table, truth = {}, {}
    for k, rel in enumerate([*GOOD, DEGC]):
        scene = positives[k % len(positives)]
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if rel.endswith(".npy"):
            degc = counts_to_celsius(scene.frame)
            np.save(path, degc)
            table[frame_key(degc)] = oracle_entry(scene)
        else:
            assert cv2.imwrite(str(path), scene.frame)
            table[frame_key(scene.frame)] = oracle_entry(scene)
        truth[rel] = scene
    neg = next(s for s in scenes if s.ledge is None)
    cv2.imwrite(str(root / NEG), neg.frame)
    truth[NEG] = neg
    (root / "empty.png").write_bytes(b"")
    full = (root / "a_00.png").read_bytes()
    (root / "sub/truncated.png").write_bytes(full[: len(full) // 3])
    (root / "notes.png").write_text("this is not an image\n")
    np.save(root / "nan.npy", np.full((288, 382), np.nan, np.float32))
    (root / "readme.txt").write_text("not a frame: ignored\n")
    oracle = root.parent / f"{root.name}_oracle.json"
    oracle.write_text(json.dumps(table))
    est = oracle_pipeline(OracleDetector(table))
    expected = {rel: est(read_frame(root / rel)) for rel in truth}
    assert expected[NEG] is None and sum(p is not None for p in expected.values()) >= 6
    return {"root": root, "oracle": oracle, "truth": truth, "expected": expected}


@pytest.fixture()
def oracle_env(flight, monkeypatch):
    monkeypatch.setenv("LEDGEPOSE_ORACLE", str(flight["oracle"]))
    monkeypatch.setenv("LEDGEPOSE_ORACLE_DELAY_S", "0")
    monkeypatch.syspath_prepend(str(TESTS))
    return flight


def _all_files() -> list[str]:
    return sorted([*GOOD, DEGC, NEG, *BAD])


def _check_rows(rows: list[dict], flight: dict) -> None:
    """Every listed file exactly once, in sorted order, and each row right for its file."""
    assert [r["path"] for r in rows] == _all_files()
    for r in rows:
        assert set(r) == {"path", "error", "pose"}
        if r["path"] in BAD:
            assert r["error"] and r["pose"] is None
            assert BAD[r["path"]] in r["error"].lower(), r["error"]
            continue
        assert r["error"] is None
        want = flight["expected"][r["path"]]  # the oracle estimator run on this very file
        assert (r["pose"] is None) == (want is None), r["path"]
        if want is not None:
            assert r["pose"]["orientation_deg"] == pytest.approx(want.orientation_deg, abs=1e-6)
            assert r["pose"]["width_px"] == pytest.approx(want.width_px, abs=1e-6)


def _lines_are_json(path: Path) -> list[dict]:
    data = path.read_bytes()
    assert data.endswith(b"\n")
    return [json.loads(line) for line in data.decode().splitlines()]


def test_list_frames_recursive_sorted_filtered(flight, tmp_path):
    files = list_frames(flight["root"])
    assert files == _all_files()
    assert "readme.txt" not in files
    over = flight["root"] / "sub" / "ov"
    over.mkdir(exist_ok=True)
    (over / "x.png").write_bytes(b"")
    try:
        assert "sub/ov/x.png" in list_frames(flight["root"])
        assert "sub/ov/x.png" not in list_frames(flight["root"], exclude=[over])
    finally:
        (over / "x.png").unlink()
        over.rmdir()


def test_batch_rows_errors_and_exit_code(oracle_env, tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    code = cli_batch([str(oracle_env["root"]), "--out", str(out), "--estimator", ORACLE,
                      "--quiet"])
    assert code == 1  # some files failed
    rows = _lines_are_json(out)
    _check_rows(rows, oracle_env)
    err = capsys.readouterr().err
    assert f"done {len(rows)} files" in err and f"{len(BAD)} failed" in err
    no_ledge = sum(p is None for p in oracle_env["expected"].values())  # NEG, and any other
    assert f" {no_ledge} no ledge" in err and "frames/s" in err


def test_batch_all_good_exits_zero_and_refuses_to_clobber(oracle_env, tmp_path):
    root = tmp_path / "good"
    root.mkdir()
    for rel in GOOD[:2]:
        (root / rel).write_bytes((oracle_env["root"] / rel).read_bytes())
    out = tmp_path / "g.jsonl"
    args = [str(root), "--out", str(out), "--estimator", ORACLE, "--quiet"]
    assert cli_batch(args) == 0
    before = out.read_bytes()
    assert cli_batch(args) == 2  # would overwrite results: usage error, file untouched
    assert out.read_bytes() == before
    assert cli_batch([*args, "--overwrite"]) == 0
    assert out.read_bytes() == before


def _spawn_batch(flight: dict, out: Path, *extra: str, delay: float) -> subprocess.Popen:
    env = dict(os.environ, LEDGEPOSE_ORACLE=str(flight["oracle"]),
               LEDGEPOSE_ORACLE_DELAY_S=str(delay),
               PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "ledgepose.cli", "batch", str(flight["root"]), "--out",
           str(out), "--estimator", ORACLE, "--quiet", *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_sigkill_mid_run_then_resume(oracle_env, tmp_path, capsys):
    flight = oracle_env
    out = tmp_path / "k.jsonl"
    proc = _spawn_batch(flight, out, delay=0.4)
    deadline = time.time() + 60
    while time.time() < deadline and proc.poll() is None:
        if out.exists() and out.read_bytes().count(b"\n") >= 3:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    partial = _lines_are_json(out)  # what a kill leaves: complete, valid lines only
    assert 3 <= len(partial) < len(_all_files())
    # A torn tail, as a crash during a write on another filesystem could leave it:
    with open(out, "ab") as fh:
        fh.write(b'{"path": "sub/b_0')
    args = [str(flight["root"]), "--out", str(out), "--estimator", ORACLE, "--quiet",
            "--resume"]
    assert cli_batch(args) == 1  # the bad files failed
    rows = _lines_are_json(out)
    _check_rows(rows, flight)  # each file exactly once: nothing duplicated, nothing lost
    assert rows[: len(partial)] == partial
    err = capsys.readouterr().err
    assert "incomplete" in err and f"{len(partial)} already done" in err
    # A second resume has nothing left to do and keeps the file as it is; still exit 1.
    before = out.read_bytes()
    assert cli_batch(args) == 1 and out.read_bytes() == before


def test_load_rows_repairs_a_torn_tail(tmp_path):
    out = tmp_path / "t.jsonl"
    good = b'{"path": "a.png", "error": null, "pose": null}\n'
    out.write_bytes(good + b'{"path": "b.png", "err')
    rows = load_rows(out)
    assert rows == [{"path": "a.png", "error": None, "pose": None}]
    assert out.read_bytes() == good


def test_workers_keep_input_order(oracle_env, tmp_path):
    one, two = tmp_path / "w1.jsonl", tmp_path / "w2.jsonl"
    base = ["--estimator", ORACLE, "--quiet"]
    assert cli_batch([str(oracle_env["root"]), "--out", str(one), *base]) == 1
    assert cli_batch([str(oracle_env["root"]), "--out", str(two), "--workers", "2", *base]) == 1
    r1, r2 = _lines_are_json(one), _lines_are_json(two)
    _check_rows(r2, oracle_env)
    assert [r["path"] for r in r1] == [r["path"] for r in r2]
    for a, b in zip(r1, r2, strict=True):
        assert (a["pose"] is None) == (b["pose"] is None) and a["error"] == b["error"]
        if a["pose"]:
            assert a["pose"]["orientation_deg"] == pytest.approx(b["pose"]["orientation_deg"],
                                                                 abs=1e-6)


def test_csv_altitude_file_and_camera(oracle_env, tmp_path, capsys):
    truth = oracle_env["truth"]
    alt = tmp_path / "alt.csv"
    rows_csv = ["file,altitude_m"]
    with_alt = [r for r in GOOD if r != "sub/b_01.png"]
    for rel in with_alt:  # bare names at the top level, relative paths below
        name = rel if "/" in rel else Path(rel).name
        rows_csv.append(f"{name},{truth[rel].altitude_m}")
    alt.write_text("\n".join(rows_csv) + "\n")
    assert read_altitude_file(alt)["a_00.png"] == pytest.approx(truth["a_00.png"].altitude_m)
    out, csv_path = tmp_path / "c.jsonl", tmp_path / "c.csv"
    code = cli_batch([str(oracle_env["root"]), "--out", str(out), "--csv", str(csv_path),
                      "--camera", PRESET, "--altitude-file", str(alt), "--estimator", ORACLE,
                      "--quiet"])
    assert code == 1
    rows = {r["path"]: r for r in _lines_are_json(out)}
    est = oracle_pipeline(OracleDetector(json.loads(oracle_env["oracle"].read_text())))
    cam = lp.Camera.preset(PRESET)
    for rel in with_alt:  # each frame got its own altitude
        want = est(read_frame(oracle_env["root"] / rel), camera=cam,
                   altitude_m=truth[rel].altitude_m)
        got = rows[rel]["pose"]
        assert (got is None) == (want is None), rel
        if want is not None:
            assert got["width_m"] == pytest.approx(want.width_m, rel=1e-9), rel
            assert got["center_m"][2] == pytest.approx(truth[rel].altitude_m, rel=1e-6)
    assert rows["sub/b_01.png"]["pose"]["width_m"] is None  # no altitude for it: pixels only
    assert rows["sub/b_01.png"]["pose"]["width_px"] > 0
    assert "frames not in the altitude file" in capsys.readouterr().err
    with open(csv_path, newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [t["path"] for t in table] == _all_files()
    by = {t["path"]: t for t in table}
    assert float(by["a_02.png"]["width_m"]) == pytest.approx(rows["a_02.png"]["pose"]["width_m"])
    assert by["empty.png"]["error"] and by["empty.png"]["width_m"] == ""


def test_overlays_written(oracle_env, tmp_path):
    over = tmp_path / "ov"
    cli_batch([str(oracle_env["root"]), "--out", str(tmp_path / "o.jsonl"), "--overlays",
               str(over), "--estimator", ORACLE, "--quiet", "--camera", PRESET,
               "--altitude", "3"])
    img = cv2.imread(str(over / "sub/deeper/c_00.png"))
    assert img is not None and img.shape == (576, 764, 3)
    assert not (over / "empty.png").exists()


@pytest.mark.parametrize("args", [
    ["/definitely/not/here", "--out", "x.jsonl"],
    ["{root}", "--out", "{tmp}/x.jsonl", "--altitude", "-3"],
    ["{root}", "--out", "{tmp}/x.jsonl", "--altitude", "3", "--altitude-file", "a.csv"],
    ["{root}", "--out", "{tmp}/x.jsonl", "--camera", "no-such-camera"],
    ["{root}", "--out", "{tmp}/x.jsonl", "--altitude-file", "{tmp}/missing.csv"],
    ["{root}", "--out", "{tmp}/x.jsonl", "--workers", "0"],
    ["{root}"],
])
def test_usage_errors_exit_2(oracle_env, tmp_path, args):
    argv = [a.format(root=oracle_env["root"], tmp=tmp_path) for a in args]
    assert cli_batch([*argv, "--estimator", ORACLE, "--quiet"]) == 2
    assert not (tmp_path / "x.jsonl").exists()


def test_detect_prints_pose_json(oracle_env, tmp_path, capsys):
    rel = "a_02.png"
    overlay = tmp_path / "d.png"
    code = cli_detect([str(oracle_env["root"] / rel), "--overlay", str(overlay), "--camera",
                       PRESET, "--altitude", str(oracle_env["truth"][rel].altitude_m),
                       "--estimator", ORACLE])
    assert code == 0
    pose = json.loads(capsys.readouterr().out)
    led = oracle_env["truth"][rel].ledge
    assert pose["width_m"] == pytest.approx(led.width_m, rel=0.15)
    assert cv2.imread(str(overlay)) is not None
    assert cli_detect([str(oracle_env["root"] / "empty.png"), "--estimator", ORACLE]) == 1
    assert cli_detect([str(oracle_env["root"] / NEG), "--estimator", ORACLE]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out) is None
    # no pose without a camera and an altitude: the user is told why, and what to pass
    assert "without --camera and --altitude the pose verifier cannot score" in out.err
    assert cli_detect([str(oracle_env["root"] / NEG), "--estimator", ORACLE, "--camera",
                       PRESET, "--altitude", "3", "--min-score", "0.5"]) == 0
    assert "verifier cannot score" not in capsys.readouterr().err


def test_sample_is_package_data_and_small():
    root = sample_dir()
    frames = list_frames(root)
    assert len(frames) >= 5 and all(f.endswith(".png") for f in frames)
    assert sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) < 1_000_000
    for rel in frames:
        frame = cv2.imread(str(root / rel), cv2.IMREAD_UNCHANGED)
        assert frame.dtype == np.uint16 and frame.shape == (288, 382)
        assert (root / rel).with_suffix(".json").is_file()
    assert (root / "calib.yaml").is_file() and (root / "altitude.csv").is_file()


def test_demo_runs_the_shipped_model(tmp_path, capsys):
    out = tmp_path / "demo"
    code = cli_demo(["--out", str(out), "--quiet"])
    assert code == 0
    rows = _lines_are_json(out / "results.jsonl")
    assert len(rows) == len(list_frames(sample_dir()))
    assert all(r["error"] is None for r in rows)
    hits = 0
    for r in rows:
        truth = json.loads((sample_dir() / r["path"]).with_suffix(".json").read_text())["ledge"]
        if truth is None or r["pose"] is None:
            hits += truth is None and r["pose"] is None
            continue
        d = abs(r["pose"]["orientation_deg"] - truth["orientation_deg"]) % 180
        hits += min(d, 180 - d) < 2.0 and abs(r["pose"]["width_m"] / truth["width_m"] - 1) < 0.1
    # Regression floor below the shipped model's measured level (6 of 8 at 2026-12-20 with
    # the wide-patch pose verifier: 6 poses, 5 right (frame_00's width is 12 % off),
    # frame_01 withheld, the negative rejected; 6 of 8 at 2026-12-18 with the strip patch
    # alone (frame_02 withheld instead); the five-perceptron feature verifier: 4 of 8); the
    # issue's target (>= 97 % success) is not met: see README "Pipeline end to end".
    assert hits >= 5, capsys.readouterr().out  # of 8 (7 ledges, 1 negative)
    assert len(list((out / "overlays").glob("*.png"))) == len(rows)
    assert "orient" in capsys.readouterr().out


def test_detect_with_int8_runtime(capsys):
    """``ledgepose detect --runtime onnx-int8`` runs the shipped INT8 detector on a bundled
    frame; an unknown runtime is a usage error (2)."""
    frame = sorted(sample_dir().glob("frame_*.png"))[0]
    truth = json.loads(frame.with_suffix(".json").read_text())
    args = [str(frame), "--camera", truth["camera"]["name"], "--altitude",
            str(truth["altitude_m"])]
    # --min-score 0: every pose is printed (this tests the runtime, not the threshold)
    assert cli_detect(args + ["--runtime", "onnx-int8", "--min-score", "0"]) == 0
    pose = json.loads(capsys.readouterr().out)
    assert pose is not None and 0.0 <= pose["orientation_deg"] < 180.0
    assert cli_detect(args + ["--runtime", "int4"]) == 2


def test_min_score_option(capsys):
    """``--min-score`` replaces the estimator's threshold; bad values and estimators without
    one are usage errors (2)."""
    from ledgepose.batch import UsageError, with_overrides

    frame = sorted(sample_dir().glob("frame_*.png"))[0]
    truth = json.loads(frame.with_suffix(".json").read_text())
    args = [str(frame), "--camera", truth["camera"]["name"], "--altitude",
            str(truth["altitude_m"])]
    assert cli_detect(args + ["--min-score", "0"]) == 0
    low = json.loads(capsys.readouterr().out)
    assert low is not None and 0.0 <= low["score"] <= 1.0
    assert cli_detect(args + ["--min-score", str(min(1.0, low["score"] + 1e-6))]) == 0
    assert json.loads(capsys.readouterr().out) is None  # the same pose, now below the bar
    assert cli_detect(args + ["--min-score", "1.5"]) == 2
    assert cli_detect(args + ["--min-score", "x"]) == 2

    class NoConfig:
        def __call__(self, frame, **kw):
            return None

    with pytest.raises(UsageError, match="min-score"):
        with_overrides(NoConfig(), 0.3)
    with pytest.raises(UsageError, match="retry-growth"):
        with_overrides(NoConfig(), retry_growth=0.3)
    est = NoConfig()
    assert with_overrides(est, None) is est
    # --retry-growth: bad values are usage errors; a good one reaches the estimator
    assert cli_detect(args + ["--retry-growth", "-1"]) == 2
    assert cli_detect(args + ["--retry-growth", "x"]) == 2
    assert cli_detect(args + ["--retry-growth", "0.3"]) == 0
    capsys.readouterr()
    from ledgepose.pipeline import LedgePoseEstimator, PipelineConfig

    shipped = LedgePoseEstimator(lambda f: [], config=PipelineConfig(min_score=0.2))
    got = with_overrides(shipped, retry_growth=0.3)
    assert got.config.retry_growth == 0.3 and got.config.min_score == 0.2
    # --pair-alternatives: an integer >= 1; 1 gives the search's best pair (pair_choice 0)
    assert cli_detect(args + ["--pair-alternatives", "0"]) == 2
    assert cli_detect(args + ["--pair-alternatives", "1.5"]) == 2
    assert cli_detect(args + ["--pair-alternatives", "1"]) == 0
    capsys.readouterr()
    assert with_overrides(shipped, pair_alternatives=3).config.pair_alternatives == 3
    with pytest.raises(UsageError, match="pair-alternatives"):
        with_overrides(NoConfig(), pair_alternatives=2)


def test_run_batch_min_score_reaches_the_workers(tmp_path):
    """``run_batch(min_score=...)`` (``batch --min-score``) replaces the threshold in the
    worker processes: 0 returns at least the poses the default returns, 1 fewer, all of
    them scored in [0, 1]."""
    from ledgepose.batch import run_batch

    sample = sample_dir()
    kw = dict(camera=lp.Camera.from_file(sample / "calib.yaml"),
              altitude_table=read_altitude_file(sample / "altitude.csv"), workers=2,
              progress=False)
    default = run_batch(sample, tmp_path / "d.jsonl", **kw)
    every = run_batch(sample, tmp_path / "e.jsonl", min_score=0.0, **kw)
    none = run_batch(sample, tmp_path / "n.jsonl", min_score=1.0, **kw)
    assert every.poses >= default.poses >= none.poses and every.poses > none.poses
    rows = load_rows(tmp_path / "e.jsonl")
    assert all(0.0 <= r["pose"]["score"] <= 1.0 for r in rows if r["pose"])


def test_the_workers_estimator_gets_the_overrides():
    """What ``batch --min-score S --retry-growth G --pair-alternatives K`` hands each worker:
    the shipped estimator with those ``config`` fields replaced (the rest left as they
    are)."""
    import cv2
    import torch

    from ledgepose.batch import _WORKER, DEFAULT_FACTORY, _init_worker, _Job
    from ledgepose.pipeline import PipelineConfig

    threads = torch.get_num_threads(), cv2.getNumThreads()  # _init_worker sets them
    try:
        _init_worker(_Job("/nonexistent", None, None, DEFAULT_FACTORY, "onnx", 1, 0.25, 0.3,
                          1))
        cfg = _WORKER["est"].config
        assert cfg.min_score == 0.25 and cfg.retry_growth == 0.3 and cfg.max_candidates == \
            PipelineConfig().max_candidates
        assert cfg.pair_alternatives == 1
        _init_worker(_Job("/nonexistent", None, None, DEFAULT_FACTORY, "onnx", 1))
        assert _WORKER["est"].config.retry_growth == 0.0 and _WORKER["est"].config.min_score \
            is None and _WORKER["est"].config.pair_alternatives == \
            PipelineConfig().pair_alternatives == 3  # the default, untouched
    finally:
        _WORKER.clear()
        torch.set_num_threads(threads[0])
        cv2.setNumThreads(threads[1])
