"""The ledge tracker (ledgepose.track) and its bench's scoring (ledgepose.bench.track)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ledgepose.track import LedgeTracker, TrackerConfig, track_poses
from ledgepose.types import LedgePose


def make_pose(theta: float, width: float, score: float = 0.9, s_o: float = 0.1,
              s_w: float = 0.003, center: tuple[float, float, float] = (0.1, -0.2, 4.0)
              ) -> LedgePose:
    return LedgePose(box=(0.0, 0.0, 10.0, 10.0), score=score,
                     edges=((0.0, 0.0, 10.0, 0.0), (0.0, 5.0, 10.0, 5.0)),
                     orientation_deg=theta % 180.0, width_px=5.0, width_m=width,
                     yaw_deg=theta % 180.0, center_m=center, sigma_orientation_deg=s_o,
                     sigma_width_m=s_w)


def ang_err(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


def test_fuses_noisy_poses_of_one_ledge() -> None:
    rng = np.random.default_rng(0)
    n, fps = 30, 4.0
    poses = [make_pose(30.0 + rng.normal(0, 0.1), 0.30 + rng.normal(0, 0.003)) for _ in range(n)]
    # a near-constant orientation model, so the filter averages (the default follows yaw)
    cfg = TrackerConfig(floor_by_frames=False, orientation_accel=0.05)
    states = track_poses(np.arange(n) / fps, poses, cfg)
    assert states[0] is None  # one pose is not yet a confirmed track
    last = states[-1]
    assert last is not None and last.measured and last.hits == n
    fused = np.mean([ang_err(s.orientation_deg, 30.0) for s in states[10:]])
    single = np.mean([ang_err(p.orientation_deg, 30.0) for p in poses[10:]])
    assert fused < 0.75 * single
    fused_w = np.mean([abs(s.width_m - 0.30) for s in states[10:]])
    assert fused_w < 0.5 * np.mean([abs(p.width_m - 0.30) for p in poses[10:]])
    assert abs(last.width_m - 0.30) < 0.0015
    # the fused estimate is surer than one pose (1.5 x 0.003 m each)
    assert last.sigma_width_m < 0.003
    assert last.sigma_orientation_deg < 1.5 * 0.1
    floored = track_poses(np.arange(n) / fps, poses, replace(cfg, floor_by_frames=True))[-1]
    assert floored.sigma_width_m >= 0.003 - 1e-12  # floored by the surest single pose
    assert floored.width_m == pytest.approx(last.width_m)


def test_filters_match_filterpy() -> None:
    """Away from the wrap, with every pose agreeing, the orientation filter is filterpy's
    constant-velocity Kalman filter and the width filter its one-state random walk."""
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import KalmanFilter

    rng = np.random.default_rng(5)
    cfg = TrackerConfig(floor_by_frames=False)
    t = np.cumsum(rng.uniform(0.2, 0.3, 25))
    th = 60.0 + 4.0 * (t - t[0]) + rng.normal(0, 0.2, len(t))
    w = 0.25 + rng.normal(0, 0.004, len(t))
    poses = [make_pose(a, b, s_o=0.2, s_w=0.004) for a, b in zip(th, w, strict=True)]
    states = track_poses(t, poses, cfg)
    r_o, r_w = (cfg.sigma_scale * 0.2) ** 2, (cfg.sigma_scale * 0.004) ** 2
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.x = np.array([th[0], 0.0])
    kf.P = np.diag([r_o, cfg.initial_rate_sd_deg_s ** 2])
    kf.H, kf.R = np.array([[1.0, 0.0]]), np.array([[r_o]])
    kw = KalmanFilter(dim_x=1, dim_z=1)
    kw.x, kw.P, kw.H, kw.R = np.array([w[0]]), np.array([[r_w]]), np.eye(1), np.array([[r_w]])
    kw.F = np.eye(1)
    for k in range(1, len(t)):
        dt = t[k] - t[k - 1]
        kf.F = np.array([[1.0, dt], [0.0, 1.0]])
        kf.Q = Q_continuous_white_noise(2, dt, cfg.orientation_accel)
        kf.predict()
        kf.update(np.array([th[k]]))
        kw.Q = np.array([[cfg.width_drift * float(kw.x[0]) ** 2 * dt]])
        kw.predict()
        kw.update(np.array([w[k]]))
        st = states[k]
        assert st.measured
        assert st.orientation_deg == pytest.approx(kf.x[0], abs=1e-9)
        assert st.orientation_rate_deg_s == pytest.approx(kf.x[1], abs=1e-9)
        assert st.sigma_orientation_deg == pytest.approx(math.sqrt(kf.P[0, 0]), rel=1e-9)
        assert st.width_m == pytest.approx(kw.x[0], abs=1e-12)
        assert st.sigma_width_m == pytest.approx(math.sqrt(kw.P[0, 0]), rel=1e-9)


def test_follows_a_steady_yaw_and_wraps_at_180() -> None:
    n, fps, rate = 40, 4.0, 6.0
    t = np.arange(n) / fps
    truth = (170.0 + rate * t) % 180.0  # crosses 180 -> 0 after 1.7 s
    states = track_poses(t, [make_pose(th, 0.2) for th in truth])
    assert all(s is not None for s in states[1:])
    errs = [ang_err(s.orientation_deg, th) for s, th in zip(states[5:], truth[5:], strict=True)]
    assert max(errs) < 0.5
    assert states[-1].orientation_rate_deg_s == pytest.approx(rate, abs=0.5)
    assert all(0.0 <= s.orientation_deg < 180.0 for s in states[1:])


def test_follows_a_fast_yaw_from_the_second_pose() -> None:
    t = np.arange(12) / 4.0
    truth = (20.0 + 50.0 * t) % 180.0  # 12.5 deg a frame
    states = track_poses(t, [make_pose(th, 0.2) for th in truth])
    assert all(s is not None and s.measured for s in states[1:])
    assert max(ang_err(s.orientation_deg, th) for s, th in zip(states[1:], truth[1:],
                                                               strict=True)) < 0.5


def test_rejects_poses_of_another_ledge() -> None:
    n, fps = 32, 4.0
    poses = [make_pose(95.0, 0.12, score=0.7) if k % 4 == 3 else make_pose(40.0, 0.35)
             for k in range(n)]
    states = track_poses(np.arange(n) / fps, poses)
    for k, s in enumerate(states[1:], start=1):
        assert s is not None
        assert ang_err(s.orientation_deg, 40.0) < 0.3 and abs(s.width_m - 0.35) < 0.005
        assert s.measured == (k % 4 != 3)
        assert (s.pose is poses[k]) == s.measured


def test_needs_evidence_before_reporting() -> None:
    t = np.arange(10) / 4.0
    # poses the verifier doubts (score 0.4: log-odds below 0) never make a reported track
    low = track_poses(t, [make_pose(20.0, 0.2, score=0.4) for _ in t])
    assert all(s is None for s in low)
    # under the tracker's min_score they are ignored altogether
    assert all(s is None for s in track_poses(t, [make_pose(20.0, 0.2, score=0.3)] * 10))
    # two sure poses do
    sure = track_poses(t[:2], [make_pose(20.0, 0.2, score=0.95)] * 2)
    assert sure[0] is None and sure[1] is not None and sure[1].hits == 2
    # two log-odds of 0.95, the first decayed over the frame's 0.25 s
    lo = math.log(0.95 / 0.05)
    assert sure[1].evidence == pytest.approx(lo * math.exp(-0.25 / 6.0) + lo)


def test_switches_to_the_other_ledge_after_the_timeout() -> None:
    fps = 4.0
    cfg = TrackerConfig()
    a = [make_pose(10.0, 0.3) for _ in range(12)]
    b = [make_pose(70.0, 0.15) for _ in range(20)]
    states = track_poses(np.arange(32) / fps, a + b, cfg)
    assert ang_err(states[11].orientation_deg, 10.0) < 0.2
    # while A is remembered it stays reported (predicted, not measured)
    assert ang_err(states[12].orientation_deg, 10.0) < 0.5 and not states[12].measured
    assert states[0] is None and all(s is not None for s in states[1:])
    switched = [k for k, s in enumerate(states[1:], start=1)
                if ang_err(s.orientation_deg, 70.0) < 0.2]
    assert switched, "the tracker never took the second ledge"
    first = switched[0]
    assert states[first].t_s - states[11].t_s <= cfg.timeout_s + 1 / fps + 1e-9
    assert all(k in switched for k in range(first, 32))


def test_a_gap_is_predicted_then_dropped() -> None:
    fps = 4.0
    poses = [make_pose(30.0, 0.3)] * 6 + [None] * 14
    states = track_poses(np.arange(20) / fps, poses)
    gap = states[6:]
    kept = [s for s in gap if s is not None]
    assert kept and all(not s.measured for s in kept)
    assert kept[-1].age_s <= TrackerConfig().timeout_s
    assert gap[-1] is None


def test_deterministic_and_reset() -> None:
    rng = np.random.default_rng(3)
    poses = [make_pose(50 + rng.normal(0, 0.2), 0.25 + rng.normal(0, 0.004)) for _ in range(15)]
    t = np.arange(15) / 4.0
    a, b = track_poses(t, poses), track_poses(t, poses)
    assert [s and (s.orientation_deg, s.width_m) for s in a] == \
        [s and (s.orientation_deg, s.width_m) for s in b]
    tr = LedgeTracker()
    for tt, p in zip(t, poses, strict=True):
        tr.update(tt, p)
    tr.reset()
    assert tr.update(0.0, poses[0]) is None  # back to no track; time may start again


def test_bad_input_is_named() -> None:
    tr = LedgeTracker()
    tr.update(1.0, make_pose(10.0, 0.2))
    with pytest.raises(ValueError, match="t_s must not decrease"):
        tr.update(0.5, None)
    with pytest.raises(ValueError, match="t_s must be finite"):
        tr.update(math.nan, None)
    with pytest.raises(TypeError, match="pose must be a LedgePose"):
        tr.update(2.0, {"orientation_deg": 3.0})
    with pytest.raises(ValueError, match="width_m"):
        tr.update(2.0, replace(make_pose(10.0, 0.2), width_m=None, center_m=None))
    with pytest.raises(ValueError, match="non-finite"):
        tr.update(2.0, replace(make_pose(10.0, 0.2), width_m=math.inf))
    with pytest.raises(TypeError, match="config must be a TrackerConfig"):
        LedgeTracker(config={"gate": 3})
    with pytest.raises(ValueError, match="min_score"):
        TrackerConfig(min_score=1.5)
    with pytest.raises(ValueError, match="confirm_hits"):
        TrackerConfig(confirm_hits=0)
    with pytest.raises(ValueError, match="gate"):
        TrackerConfig(gate=-1.0)
    with pytest.raises(ValueError, match="max_tracks"):
        TrackerConfig(max_tracks=0)
    with pytest.raises(ValueError, match="switch_margin"):
        TrackerConfig(switch_margin=-1.0)
    with pytest.raises(ValueError, match="min_evidence"):
        TrackerConfig(min_evidence=math.nan)
    with pytest.raises(ValueError, match="times_s has 2 entries but poses 3"):
        track_poses([0.0, 1.0], [None, None, None])


def test_bench_scoring_counts_each_frame() -> None:
    from ledgepose.bench.track import score_rows

    truth = {"orientation_deg": 30.0, "width_m": 0.3, "center_m": [0.1, -0.2, 4.03]}
    right, wrong = make_pose(30.5, 0.31), make_pose(30.0, 0.2)
    seq = {"t": [0.0, 0.25, 0.5, 0.75], "threshold": 0.5,
           "frames": [{"truth": truth, "pose": p.to_dict() if p else None}
                      for p in (right, wrong, None, replace(right, score=0.4))]}
    rows = score_rows([seq], {"alone": None, "tracker": TrackerConfig()})
    alone = rows["alone"]
    assert (alone["right"], alone["wrong"], alone["none"]) == (0.25, 0.25, 0.5)
    assert alone["frames"] == 4 and alone["sequences_half_right"] == 0.0
    assert alone["width_err_median"] == pytest.approx(1 / 30)
    assert alone["center_err_median_m"] == pytest.approx(0.03)
    # the tracker: the first pose is not confirmed yet, the wrong one (another width) starts
    # a hypothesis of its own, and the last (score 0.4, over its min_score 0.35) agrees with
    # the first: that track is reported there
    tr = rows["tracker"]
    assert (tr["right"], tr["wrong"], tr["none"]) == (0.25, 0.0, 0.75)
    assert alone["false_on_empty"] is None and alone["empty_frames"] == 0


def test_bench_scoring_counts_outputs_on_empty_sequences() -> None:
    """An empty sequence's frames count only towards false_on_empty, not right/wrong/none."""
    from ledgepose.bench.track import score_rows

    truth = {"orientation_deg": 30.0, "width_m": 0.3, "center_m": [0.1, -0.2, 4.03]}
    right = make_pose(30.5, 0.31)
    ledge = {"t": [0.0, 0.25], "threshold": 0.5,
             "frames": [{"truth": truth, "pose": right.to_dict()}] * 2}
    ghost = make_pose(80.0, 0.2)
    empty = {"t": [0.0, 0.25, 0.5, 0.75], "threshold": 0.5, "negative": True,
             "frames": [{"truth": None, "pose": p.to_dict() if p else None}
                        for p in (ghost, None, replace(ghost, score=0.3), ghost)]}
    rows = score_rows([ledge, empty], {"alone": None, "tracker": TrackerConfig()})
    alone = rows["alone"]
    assert alone["frames"] == 2 and alone["right"] == 1.0
    assert alone["empty_frames"] == 4 and alone["false_on_empty"] == 0.5
    # the tracker confirms the ghost at its second pose over min_score (the 0.3 one is not)
    tr = rows["tracker"]
    assert tr["empty_frames"] == 4 and tr["false_on_empty"] == 0.25
    only = score_rows([empty], {"alone": None})["alone"]
    assert only["frames"] == 0 and only["sequences_half_right"] is None


def test_bench_track_cli_runs_the_estimator(tmp_path, capsys) -> None:
    import json

    from ledgepose.bench.track import cli, flight_plan

    plan = flight_plan(7, 5)
    assert plan == flight_plan(7, 5) and len(plan["t"]) == 5
    assert plan["altitude_m"][0] > plan["altitude_m"][-1]
    out = tmp_path / "t.json"
    assert cli(["--sequences", "1", "--frames", "3", "--workers", "1", "--quiet",
                "--negatives", "0", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| estimator alone (its threshold) |" in text and "| tracker (defaults) |" in text
    rep = json.loads(out.read_text())
    assert len(rep["data"]) == 1 and len(rep["data"][0]["frames"]) == 3
    row = rep["rows"]["estimator alone (its threshold)"]
    assert row["frames"] == 3 and row["right"] + row["wrong"] + row["none"] == pytest.approx(1)
    assert rep["negatives"] == 0 and row["false_on_empty"] is None
    with pytest.raises(SystemExit):
        cli(["--frames", "0"])
    with pytest.raises(SystemExit):
        cli(["--negatives", "-1"])
    assert "--negatives must be >= 0, got -1" in capsys.readouterr().err


def test_track_command_over_a_batch_folder(tmp_path, capsys) -> None:
    """A rendered descent written as a folder of frames, 'ledgepose batch' over it with every
    pose returned, then 'ledgepose track' over the results."""
    import json

    import cv2

    from ledgepose.bench.track import flight_plan
    from ledgepose.cli import main
    from ledgepose.synth.thermal import render_scene

    plan = flight_plan(16, 6)
    frames = tmp_path / "flight"
    frames.mkdir()
    alt_lines = []
    for k, (a, y) in enumerate(zip(plan["altitude_m"], plan["yaw_deg"], strict=True)):
        sc = render_scene(16, preset="optris-pi450-o53", negative=False, altitude_m=a,
                          yaw_deg=y, width_m=plan["width_m"])
        cv2.imwrite(str(frames / f"f_{k:03d}.png"), sc.frame)
        alt_lines.append(f"f_{k:03d}.png,{a}")
    (tmp_path / "alt.csv").write_text("\n".join(alt_lines) + "\n")
    res, out = tmp_path / "r.jsonl", tmp_path / "t.jsonl"
    assert main(["batch", str(frames), "--out", str(res), "--camera", "optris-pi450-o53",
                 "--altitude-file", str(tmp_path / "alt.csv"), "--min-score", "0",
                 "--quiet"]) == 0
    assert main(["track", str(res), "--fps", "4", "--out", str(out)]) == 0
    assert "tracked 6 frames" in capsys.readouterr().out
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["path"] for r in rows] == [f"f_{k:03d}.png" for k in range(6)]
    assert [r["t_s"] for r in rows] == [k / 4 for k in range(6)]
    tracked = [r["track"] for r in rows if r["track"] is not None]
    assert tracked, rows
    assert {"orientation_deg", "width_m", "center_m", "sigma_width_m", "measured",
            "evidence"} <= set(
        tracked[-1])
    truth = plan["width_m"]
    assert len(tracked) >= 4 and tracked[-1]["measured"]
    assert all(abs(t["width_m"] / truth - 1) < 0.1 for t in tracked)
    # an existing --out is kept unless --overwrite
    assert main(["track", str(res), "--fps", "4", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    csv_path, png = tmp_path / "t.csv", tmp_path / "t.png"
    assert main(["track", str(res), "--fps", "4", "--out", str(out), "--overwrite",
                 "--csv", str(csv_path), "--plot", str(png)]) == 0
    picture = cv2.imread(str(png))
    assert picture is not None and picture.shape[0] > 300 and picture.shape[1] > 500
    assert picture.std() > 10  # drawn, not blank
    import csv

    from ledgepose.track import TRACK_CSV_COLUMNS

    table = list(csv.DictReader(csv_path.open()))
    assert tuple(table[0]) == TRACK_CSV_COLUMNS and len(table) == 6
    for row, js in zip(table, rows, strict=True):
        assert row["path"] == js["path"]
        if js["track"] is None:
            assert row["width_m"] == ""
        else:
            assert float(row["width_m"]) == pytest.approx(js["track"]["width_m"])
            assert row["measured"] == str(int(js["track"]["measured"]))
    # frames at a flight log's times (a header, out of order in the file, a dropped frame's
    # gap): rows in time order with those times
    t0 = 1734567890.0
    stamps = [0.0, 0.25, 0.5, 1.0, 1.25, 1.5]  # the frame after 0.5 s was dropped
    times_csv = tmp_path / "times.csv"
    times_csv.write_text("file,t_s\n" + "".join(
        f"f_{k:03d}.png,{t0 + stamps[k]}\n"
        for k in reversed(range(6))))
    assert main(["track", str(res), "--times", str(times_csv), "--out", str(out),
                 "--overwrite"]) == 0
    timed = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["path"] for r in timed] == [f"f_{k:03d}.png" for k in range(6)]
    assert [r["t_s"] - t0 for r in timed] == pytest.approx(stamps)
    assert [r["track"] is None for r in timed] == [r["track"] is None for r in rows]
    # a frame the times file does not list is named; --fps and --times exclude each other
    times_csv.write_text("f_000.png,0\nf_001.png,0.25\n")
    capsys.readouterr()
    assert main(["track", str(res), "--times", str(times_csv), "--out", str(out),
                 "--overwrite"]) == 2
    assert "4 frame(s) have no time in the times table: f_002.png, f_003.png" in \
        capsys.readouterr().err
    assert main(["track", str(res), "--fps", "4", "--times", str(times_csv), "--out",
                 str(out)]) == 2
    assert "not allowed with argument" in capsys.readouterr().err
    times_csv.write_text("f_000.png,0\nf_001.png,soon\n")
    assert main(["track", str(res), "--times", str(times_csv), "--out", str(out),
                 "--overwrite"]) == 2
    assert "line 2: time 'soon' is not a number" in capsys.readouterr().err
    assert main(["track", str(res), "--times", str(tmp_path / "none.csv"), "--out",
                 str(out), "--overwrite"]) == 2
    assert "time file not found" in capsys.readouterr().err
    # a torn last line (a killed batch) is left out, and said
    with open(res, "a") as f:
        f.write('{"path": "f_999.png", "err')
    capsys.readouterr()
    assert main(["track", str(res), "--fps", "4", "--out", str(out), "--overwrite"]) == 0
    cap = capsys.readouterr()
    assert "1 line(s) after row 6 are torn" in cap.err and "tracked 6 frames" in cap.out


def test_track_command_bad_input(tmp_path, capsys) -> None:
    import json

    from ledgepose.cli import main
    from ledgepose.track import track_rows

    out = str(tmp_path / "t.jsonl")
    assert main(["track", str(tmp_path / "missing.jsonl"), "--fps", "4", "--out", out]) == 2
    assert "no such file" in capsys.readouterr().err
    junk = tmp_path / "junk.jsonl"
    junk.write_text("not json\n")
    assert main(["track", str(junk), "--fps", "4", "--out", out]) == 2
    assert "not a JSON Lines file" in capsys.readouterr().err
    pixel_only = make_pose(10.0, 0.2)
    pixel_only = replace(pixel_only, width_m=None, center_m=None).to_dict()
    rows = tmp_path / "r.jsonl"
    rows.write_text(json.dumps({"path": "a.png", "error": None, "pose": pixel_only}) + "\n")
    assert main(["track", str(rows), "--fps", "4", "--out", out]) == 2
    assert "--camera and --altitude" in capsys.readouterr().err
    assert main(["track", str(rows), "--fps", "0", "--out", out]) == 2
    assert "fps" in capsys.readouterr().err
    assert main(["track", str(rows), "--fps", "4", "--out", out, "--plot",
                 str(tmp_path / "no" / "p.png")]) == 2
    assert "--plot" in capsys.readouterr().err and not (tmp_path / "t.jsonl").exists()
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    assert main(["track", str(empty), "--fps", "4", "--out", out, "--plot",
                 str(tmp_path / "p.png")]) == 0
    assert "no frames, no plot written" in capsys.readouterr().err
    assert not (tmp_path / "p.png").exists()
    with pytest.raises(ValueError, match="row 2: not a ledgepose batch row"):
        track_rows([{"path": "a.png", "pose": None}, {"pose": None}], 4.0)
    # error rows and rows without a pose are frames without one
    ok = track_rows([{"path": "b.png", "error": "could not decode", "pose": None},
                     {"path": "a.png", "error": None, "pose": make_pose(5.0, 0.3).to_dict()}],
                    2.0)
    assert [r["path"] for r in ok] == ["a.png", "b.png"] and [r["t_s"] for r in ok] == [0, 0.5]
    assert all(r["track"] is None for r in ok)  # one pose does not confirm a track
    from ledgepose.track import plot_track

    with pytest.raises(ValueError, match="one entry per frame, got 2, 1 and 1"):
        plot_track([0.0, 1.0], [None], [None], tmp_path / "p.png")
    with pytest.raises(ValueError, match="exactly one of fps"):
        track_rows([], 4.0, times={})
    with pytest.raises(ValueError, match="exactly one of fps"):
        track_rows([])
    with pytest.raises(ValueError, match="time of 'a.png' must be finite"):
        track_rows([{"path": "a.png", "pose": None}], times={"a.png": math.nan})
    # a name is a path relative to the batch folder or a bare file name; ties go by path
    timed = track_rows([{"path": "sub/b.png", "pose": None}, {"path": "a.png", "pose": None},
                        {"path": "sub/c.png", "pose": None}],
                       times={"b.png": 1.0, "a.png": 2.5, "sub/c.png": 1.0, "c.png": 9.0})
    assert [(r["path"], r["t_s"]) for r in timed] == [("sub/b.png", 1.0), ("sub/c.png", 1.0),
                                                      ("a.png", 2.5)]


def test_pose_dict_round_trip() -> None:
    p = make_pose(12.5, 0.21, score=0.77)
    assert LedgePose.from_dict(p.to_dict()) == p
    pixel = replace(p, width_m=None, center_m=None, yaw_deg=None)
    assert LedgePose.from_dict(pixel.to_dict()) == pixel
    with pytest.raises(ValueError, match="not a ledgepose pose"):
        LedgePose.from_dict({"box": [0, 0, 1, 1]})
    with pytest.raises(ValueError, match="must be a dict"):
        LedgePose.from_dict([1, 2, 3])
