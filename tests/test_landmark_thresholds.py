from __future__ import annotations

import json
import tempfile
from pathlib import Path

import pytest

from ledgepose.cli import main
from ledgepose.landmarks import LandmarkDetector, weights_dir
from ledgepose.synth.landmarks import LandmarkSceneConfig, write_dataset
from ledgepose.train.landmark_refiner import _iou, read_truth
from ledgepose.train.landmark_thresholds import (
    GRID,
    load_scenes,
    refiner_outcomes,
    select_thresholds,
    threshold_grid,
)
from ledgepose.types import LANDMARK_CLASSES


def _row(label, first=None, tile=None):
    return {"set": "s", "file": "f", "label": label, "first": first, "tile": tile}


def test_grid_combines_the_first_and_tile_looks():
    res = [_row(0, [0.9, True, "t_shape"]),  # sure and right
           _row(1, [0.6, True, "h_shape"], [0.8, True, "h_shape"]),  # first low, tile sure
           _row(2, None, [0.7, False, "t_shape"]),  # only a wrong tile answer
           _row(-1, None, [0.72, False, "t_shape"])]  # a negative through the tiles
    g = {(x["refiner"], x["tile"]): x for x in threshold_grid(res, (0.5, 0.7), (0.7, 0.75))}
    assert g[0.5, 0.7]["right"] == 2 and g[0.5, 0.7]["neg_accepted"] == 1
    assert g[0.7, 0.7]["right"] == 2 and g[0.7, 0.7]["neg_accepted"] == 1  # tile 0.8 >= 0.7
    assert g[0.7, 0.75]["right"] == 2 and g[0.7, 0.75]["neg_accepted"] == 0
    assert g[0.5, 0.75]["accuracy"] == pytest.approx(2 / 3) and g[0.5, 0.75]["n_neg"] == 1


def test_selection_needs_a_clean_lower_neighbour():
    def cell(r, t, right, neg):
        return {"refiner": r, "tile": t, "right": right, "neg_accepted": neg}
    grid = [cell(0.5, 0.5, 99, 1), cell(0.55, 0.55, 98, 0), cell(0.6, 0.6, 97, 0),
            cell(0.5, 0.55, 90, 0), cell(0.55, 0.6, 96, 0), cell(0.6, 0.65, 96, 0)]
    # 0.55 / 0.55 is the most accurate clean point, but 0.50 / 0.50 below it accepts one
    best = select_thresholds(grid)
    assert (best["refiner"], best["tile"]) == (0.6, 0.6)
    # a tie goes to the lower thresholds; nothing qualifies: None
    grid[2]["right"] = 96
    assert (select_thresholds(grid)["refiner"], select_thresholds(grid)["tile"]) == (0.55, 0.6)
    assert select_thresholds([cell(0.5, 0.5, 9, 0), cell(0.55, 0.55, 9, 1)]) is None


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("thr") / "val", 24, seed=77,
                         config=LandmarkSceneConfig(p_fake=0.2, p_none=0.2))


def test_offline_grid_matches_the_detector(folder):
    def make(r, t):
        return LandmarkDetector.from_pretrained(refiner_threshold=r, tile_threshold=t)
    det = make(0.65, 0.75)
    fraction = det.tile_fraction
    res = refiner_outcomes(det, [folder], batch_size=8, log=lambda *a: None)
    # the caller's detector is left as it was
    assert (det.refiner_threshold, det.tile_threshold, det.tile_fraction) == (0.65, 0.75,
                                                                               fraction)
    rows = read_truth(folder)
    assert [r["file"] for r in res] == [r["file"] for r in rows]
    assert any(r["label"] < 0 for r in rows) and any(r["first"] for r in res)
    grid = {(g["refiner"], g["tile"]): g for g in threshold_grid(res)}
    assert len(grid) == len(GRID) ** 2
    _, frames = load_scenes(folder)
    assert len(frames) == len(rows) and load_scenes(folder, frames=False)[1] is None
    for r, t in ((0.5, 0.5), (0.65, 0.75), (0.9, 0.6), (0.95, 0.95)):
        det = make(r, t)
        right = accepted = 0
        for row, found in zip(rows, det.batch(frames), strict=True):
            if row["label"] >= 0:
                right += found is not None and found.label == LANDMARK_CLASSES[row["label"]] \
                    and _iou(found.box, row["box"]) >= 0.5
            else:
                accepted += found is not None
        assert (grid[r, t]["right"], grid[r, t]["neg_accepted"]) == (right, accepted), (r, t)


def test_detectors_the_grid_cannot_score(folder):
    fallback = LandmarkDetector.from_pretrained()
    fallback.fallback_proposals = 3
    no_tiles = LandmarkDetector.from_pretrained()
    no_tiles.tile_fraction = 0.0
    with pytest.raises(ValueError, match="fallback_proposals"):
        refiner_outcomes(fallback, [folder])
    with pytest.raises(ValueError, match="tile look"):
        refiner_outcomes(no_tiles, [folder])
    with pytest.raises(ValueError, match="tile look"):
        refiner_outcomes(LandmarkDetector.from_pretrained(refine=False), [folder])


def test_levels_source_and_cli_errors(tmp_path, capsys):
    rows, frames = load_scenes("levels:71")
    assert len(rows) == len(frames) == 740
    assert sum(r["label"] >= 0 for r in rows) == 540 and rows[-1]["box"] is None
    for seven in ("levels:7", "levels:07", "levels:101"):
        assert main(["train", "landmark-thresholds", "--val", seven]) == 1
        assert "bench's own seed" in capsys.readouterr().out
    assert main(["train", "landmark-thresholds", "--val", str(tmp_path / "none")]) == 1


def test_cli_writes_the_grid(folder, tmp_path, capsys):
    out = tmp_path / "sel.json"
    rc = main(["train", "landmark-thresholds", "--val", str(folder), "--json", str(out)])
    data = json.loads(out.read_text())
    assert len(data["grid"]) == len(GRID) ** 2 and len(data["outcomes"]) == 24
    assert rc == (0 if data["chosen"] else 1)
    assert "| refiner \\ tile |" in capsys.readouterr().out
    # --refiner: a candidate judged with the shipped network and settings; the shipped file
    # as the candidate gives the same outcomes, and its temporary manifest is removed
    tmp = Path(tempfile.gettempdir())
    before = set(tmp.glob("ledgepose-thresholds-*"))
    out2 = tmp_path / "sel2.json"
    rc2 = main(["train", "landmark-thresholds", "--val", str(folder), "--json", str(out2),
                "--refiner", str(weights_dir() / "landmark_refiner.pt")])
    again = json.loads(out2.read_text())
    assert rc2 == rc and again["outcomes"] == data["outcomes"] and again["grid"] == data["grid"]
    assert set(tmp.glob("ledgepose-thresholds-*")) == before
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    for bad in ("missing.pt", "junk.pt"):
        assert main(["train", "landmark-thresholds", "--val", str(folder),
                     "--refiner", str(tmp_path / bad)]) == 1
        assert bad in capsys.readouterr().out
    assert set(tmp.glob("ledgepose-thresholds-*")) == before


def test_cli_judges_a_candidate_network(folder, tmp_path, capsys):
    """--network: the shipped network file as the candidate gives the shipped outcomes; a
    missing or foreign file (a refiner given as the network) is named, exit 1, and no
    temporary manifest is left."""
    tmp = Path(tempfile.gettempdir())
    before = set(tmp.glob("ledgepose-thresholds-*"))
    base = ["train", "landmark-thresholds", "--val", str(folder)]
    assert main([*base, "--json", str(tmp_path / "a.json")]) in (0, 1)
    assert main([*base, "--json", str(tmp_path / "b.json"), "--network",
                 str(weights_dir() / "landmark_net_fc128.pt")]) in (0, 1)
    a, b = (json.loads((tmp_path / f).read_text()) for f in ("a.json", "b.json"))
    assert b["network"].endswith("landmark_net_fc128.pt") and a["network"] is None
    assert b["outcomes"] == a["outcomes"]
    for bad in ("missing.pt", "landmark_refiner.pt"):
        path = tmp_path / bad if bad == "missing.pt" else weights_dir() / bad
        assert main([*base, "--network", str(path)]) == 1
        assert bad in capsys.readouterr().out
    assert set(tmp.glob("ledgepose-thresholds-*")) == before
