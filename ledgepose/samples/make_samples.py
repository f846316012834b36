"""Regenerate the bundled sample: ``python -m ledgepose.samples.make_samples [OUT_DIR]``.

Renders :data:`N_FRAMES` scenes with :func:`ledgepose.synth.thermal.render_scene` (seeds
``scene_seed(SEED, i)``, the Optris PI 450 O53 preset with its nominal intrinsics and no
distortion, so that one ``calib.yaml`` holds for every frame; the last frame has no ledge)
and writes, per frame, ``frame_XX.png`` (382x288 uint16 Optris counts) and ``frame_XX.json``
(the scene truth, :meth:`Scene.to_dict`), plus ``calib.yaml`` (OpenCV FileStorage),
``altitude.csv`` (file name, altitude_m) and ``manifest.json`` (seed, settings, files).
The frames are not chosen by how well the pipeline does on them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from ledgepose.camera import Camera
from ledgepose.synth.thermal import SceneConfig, render_scene, scene_seed

__all__ = ["make_samples", "SEED", "N_FRAMES", "PRESET"]

SEED = 20261213
N_FRAMES = 8
PRESET = "optris-pi450-o53"
CONFIG = SceneConfig(distortion=False, intrinsics_jitter_frac=0.0, principal_jitter_px=0.0)


def write_calibration(camera: Camera, path: Path) -> None:
    """``camera`` as an OpenCV calibration YAML (what :meth:`Camera.from_file` reads)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", camera.width)
    fs.write("image_height", camera.height)
    fs.write("camera_matrix", camera.K)
    fs.write("distortion_coefficients", np.asarray(camera.dist, np.float64)[None])
    fs.release()


def make_samples(out_dir: str | Path | None = None, seed: int = SEED,
                 n: int = N_FRAMES) -> list[Path]:
    """Render the sample into ``out_dir`` (default: this folder). Returns the frame paths."""
    out = Path(out_dir) if out_dir is not None else Path(__file__).resolve().parent
    out.mkdir(parents=True, exist_ok=True)
    frames, alt_rows, camera = [], ["file,altitude_m"], None
    for i in range(n):
        scene = render_scene(scene_seed(seed, i), CONFIG, preset=PRESET, negative=i == n - 1)
        if camera is None:
            camera = scene.camera
        elif scene.camera != camera:
            raise RuntimeError("sample scenes must share one camera (calib.yaml)")
        name = f"frame_{i:02d}.png"
        if not cv2.imwrite(str(out / name), scene.frame, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
            raise OSError(f"could not write {out / name}")
        (out / name).with_suffix(".json").write_text(json.dumps(scene.to_dict(), indent=1))
        alt_rows.append(f"{name},{scene.altitude_m:.6f}")
        frames.append(out / name)
    write_calibration(camera, out / "calib.yaml")
    (out / "altitude.csv").write_text("\n".join(alt_rows) + "\n")
    manifest = {"generator": "ledgepose.samples.make_samples", "seed": seed, "n": n,
                "preset": PRESET, "scene_seeds": [scene_seed(seed, i) for i in range(n)],
                "config": CONFIG.to_dict(), "files": [p.name for p in frames]}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return frames


if __name__ == "__main__":  # pragma: no cover
    make_samples(sys.argv[1] if len(sys.argv) > 1 else None)
