"""Time of `back_project_many` on three poses with uncertainties against three
`back_project` calls (one core; the shipped camera preset, random edges).

usage: python projection_cost.py [REPEATS]
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch
from ledgepose.geometry import back_project, back_project_many

from ledgepose.camera import Camera


def ms(fn, repeats: int) -> float:
    for _ in range(20):
        fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return 1e3 * (time.perf_counter() - t0) / repeats


def main() -> None:
    torch.set_num_threads(1)
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    cam = Camera.preset("optris-pi450-o53")
    rng = np.random.default_rng(0)
    lines = torch.tensor(rng.uniform(0, 380, (3, 2, 4)))
    sig = rng.uniform(0.1, 0.5, (3, 2))

    def many() -> None:
        back_project_many(lines, cam, 3.0, undistorted=True, sigma_px=sig)

    def each() -> None:
        for k in range(3):
            back_project(lines[k], cam, 3.0, undistorted=True, sigma_px=sig[k])

    for _ in range(3):
        print(f"back_project_many {ms(many, repeats):.2f} ms, three back_project "
              f"{ms(each, repeats):.2f} ms")


if __name__ == "__main__":
    main()
