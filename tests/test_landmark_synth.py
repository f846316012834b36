from __future__ import annotations

import json

import numpy as np
import pytest

from ledgepose.cli import main
from ledgepose.data import read_voc_xml, read_yolo_labels
from ledgepose.synth.landmarks import (
    KINDS,
    LandmarkSceneConfig,
    apply_brightness,
    render_design,
    render_scene,
)
from ledgepose.types import LANDMARK_CLASSES


@pytest.mark.parametrize("kind", KINDS[:-1])
def test_designs_are_distinct_boards(kind):
    img = render_design(kind, 128)
    assert img.shape == (128, 128) and img.dtype == np.float32
    assert 0.05 < (img < 0.5).mean() < 0.8  # both ink and paper present
    others = [render_design(k, 128) for k in KINDS[:-1] if k != kind]
    assert all(np.abs(img - o).mean() > 0.02 for o in others)


def test_fake_is_asymmetric_and_circles_are_not():
    circles, fake = render_design("concentric_circles", 256), render_design("fake", 256)
    assert np.abs(circles - circles[:, ::-1]).mean() < 0.01
    assert np.abs(fake - fake[:, ::-1]).mean() > 0.05


def test_brightness_scale():
    img = np.linspace(0, 1, 11, dtype=np.float32)
    assert np.allclose(apply_brightness(img, 50), img)
    assert np.allclose(apply_brightness(img, 0), 0)
    assert np.allclose(apply_brightness(img, 100), 1)
    assert np.allclose(apply_brightness(img, 25), img / 2)
    assert np.allclose(apply_brightness(img, 75), img + (1 - img) / 2)
    with pytest.raises(ValueError, match="brightness"):
        apply_brightness(img, 101)


def test_scene_is_deterministic_and_box_matches_corners():
    a, ta = render_scene(3, kind="h_in_circles")
    b, tb = render_scene(3, kind="h_in_circles")
    assert np.array_equal(a, b) and ta == tb
    assert a.dtype == np.uint8 and a.shape == (ta.height, ta.width, 3)
    corners = np.array(ta.corners_px)
    assert np.allclose(ta.box, [*corners.min(0), *corners.max(0)])
    x1, y1, x2, y2 = ta.box
    assert 0 <= x1 < x2 <= ta.width and 0 <= y1 < y2 <= ta.height
    assert ta.label == LANDMARK_CLASSES.index("h_in_circles")


def test_board_size_shrinks_with_distance():
    cfg_near = LandmarkSceneConfig(distance_range_m=(1.0, 1.0), tilt_max_deg=0.0,
                                   image_sizes_px=((640, 480),), hfov_range_deg=(60, 60))
    cfg_far = LandmarkSceneConfig(distance_range_m=(5.0, 5.0), tilt_max_deg=0.0,
                                  image_sizes_px=((640, 480),), hfov_range_deg=(60, 60))
    _, near = render_scene(0, cfg_near, kind="t_shape")
    _, far = render_scene(0, cfg_far, kind="t_shape")
    side = lambda t: np.linalg.norm(np.subtract(t.corners_px[1], t.corners_px[0]))  # noqa: E731
    f = 320 / np.tan(np.radians(30))
    assert side(near) == pytest.approx(0.5 * f / 1.0, rel=1e-3)
    assert side(far) == pytest.approx(0.5 * f / 5.0, rel=1e-3)


def test_board_pixels_follow_the_design():
    cfg = LandmarkSceneConfig(brightness=50.0, tilt_max_deg=0.0, distance_range_m=(1.0, 1.2))
    rgb, t = render_scene(5, cfg, kind="eight_squares")
    x1, y1, x2, y2 = (int(v) for v in t.box)
    cx, cy = (x1 + x2) // 2, (y1 + y2) // 2
    # the centre cell of the eight-squares board is black ink, its border white
    assert rgb[cy - 2:cy + 3, cx - 2:cx + 3].mean() < 0.5 * np.median(rgb[y1:y2, x1:x2])


def test_brightness_levels_change_the_frame():
    dark, _ = render_scene(1, LandmarkSceneConfig(brightness=10.0), kind="t_shape")
    light, _ = render_scene(1, LandmarkSceneConfig(brightness=90.0), kind="t_shape")
    assert dark.mean() < 60 and light.mean() > 190


def test_fake_and_none_have_no_label():
    _, fake = render_scene(0, kind="fake")
    _, none = render_scene(0, kind="none")
    assert fake.label == -1 and fake.box is not None
    assert none.label == -1 and none.box is None
    with pytest.raises(ValueError, match="kind"):
        render_scene(0, kind="circle")


def test_cli_writes_labelimg_layout(tmp_path):
    assert main(["synth", "landmarks", "--n", "6", "--out", str(tmp_path), "--seed", "4"]) == 0
    truths = [json.loads(line) for line in (tmp_path / "truth.jsonl").read_text().splitlines()]
    assert len(truths) == 6
    assert (tmp_path / "classes.txt").read_text().split() == list(LANDMARK_CLASSES)
    for i, t in enumerate(truths):
        stem = f"{i:06d}"
        assert (tmp_path / "images" / f"{stem}.jpg").is_file()
        boxes, cls = read_yolo_labels(tmp_path / "labels" / f"{stem}.txt", t["width"], t["height"])
        vboxes, names, wh = read_voc_xml(tmp_path / "annotations" / f"{stem}.xml")
        assert wh == (t["width"], t["height"])
        if t["label"] >= 0:
            assert cls.tolist() == [t["label"]] and names == [t["kind"]]
            assert np.allclose(boxes[0], t["box"], atol=0.01)
            assert np.allclose(vboxes[0], t["box"], atol=0.51)
        else:
            assert len(cls) == 0 and names == []


def test_cli_usage_errors(tmp_path):
    assert main(["synth", "landmarks", "--n", "0", "--out", str(tmp_path)]) == 2
    assert main(["synth", "landmarks", "--n", "2", "--out", str(tmp_path),
                 "--brightness", "150"]) == 2
    assert main(["synth", "landmarks", "--n", "2", "--out", str(tmp_path),
                 "--p-fake", "0.8", "--p-none", "0.4"]) == 2


def test_cli_fake_and_empty_mix(tmp_path):
    assert main(["synth", "landmarks", "--n", "12", "--out", str(tmp_path), "--seed", "5",
                 "--p-fake", "0.5", "--p-none", "0.5"]) == 0
    kinds = [json.loads(line)["kind"] for line in
             (tmp_path / "truth.jsonl").read_text().splitlines()]
    assert set(kinds) == {"fake", "none"}


def test_distractors_are_recorded_where_they_are_painted():
    seen = 0
    for seed in range(60):
        rgb, t = render_scene(seed, LandmarkSceneConfig(brightness=50.0), kind="none")
        for d in t.extra["distractors"]:
            assert d["kind"] in ("line", "patch", "ring", "disc")
            x1, y1, x2, y2 = d["box"]
            assert x2 > x1 and y2 > y1
            if d["kind"] != "disc" or x1 < 0 or y1 < 0 or x2 > t.width or y2 > t.height:
                continue
            # a filled disc differs from the picture around it: its centre pixel against the
            # median of a ring of pixels just outside its box
            cx, cy, r = int((x1 + x2) / 2), int((y1 + y2) / 2), (x2 - x1) / 2
            if r < 6:
                continue
            inside = rgb[cy - 1:cy + 2, cx - 1:cx + 2].reshape(-1, 3).mean(0)
            ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
            ox = np.clip((cx + 1.4 * r * np.cos(ang)).astype(int), 0, t.width - 1)
            oy = np.clip((cy + 1.4 * r * np.sin(ang)).astype(int), 0, t.height - 1)
            around = np.median(rgb[oy, ox].astype(float), 0)
            seen += 1
            assert np.abs(inside - around).max() > 3, (seed, d)
    assert seen >= 3
