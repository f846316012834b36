"""``ledgepose bench geometry`` runs end to end on two scenes and writes its report."""

from __future__ import annotations

import json

import pytest


def test_bench_geometry_cli_small(tmp_path, capsys) -> None:
    pytest.importorskip("ledgepose.synth.thermal")
    from ledgepose.bench.geometry import METHODS, cli

    out = tmp_path / "g.json"
    assert cli(["--n", "2", "--seed", "3", "--json", str(out), "--quiet"]) == 0
    table = capsys.readouterr().out
    for m in METHODS:
        assert f"| {m} |" in table
    report = json.loads(out.read_text())
    assert report["n"] == 2 and set(report["summary"]) == set(METHODS)
    for m in METHODS:
        s = report["summary"][m]
        assert 0.0 <= s["success"] <= s["found"] <= 1.0
        assert len(report["scenes"][m]) == 2 and s["ms_per_crop_median"] > 0
        assert len(s["width_within_1_2_sigma"]) == 2
    # the fit-sigma row: the stage's poses, with the edge fit's (smaller) sigmas
    for a, b in zip(report["scenes"]["geometry"], report["scenes"]["geometry_fit_sigmas"],
                    strict=True):
        assert a["found"] == b["found"]
        if a["found"]:
            assert a["width_rel_err"] == b["width_rel_err"]
            assert b["width_z"] > a["width_z"] and b["orientation_z"] > a["orientation_z"]


def test_bench_geometry_usage_error() -> None:
    from ledgepose.bench.geometry import cli

    with pytest.raises(SystemExit) as exc:
        cli(["--n", "0"])
    assert exc.value.code == 2
