"""Contact sheet of geometry-bench failures: each tile is the working crop with the true
edges (green), the chosen pose's edges (red) and the next two measured pairs (blue, cyan).

usage: python view_fail.py ORACLE.json SEED KIND OUT.png [N]
(ORACLE.json from docs/experiments/s22/geo_oracle.py; KIND A, B, C or all)
"""

import json
import sys

import cv2
import numpy as np
from ledgepose.geometry import GeometryConfig, estimate

from ledgepose.synth.thermal import render_scene, scene_seed


def tile(i, seed, row, size=240):
    sc = render_scene(scene_seed(seed, i), negative=False)
    t = sc.ledge
    pose, dbg = estimate(sc.frame, t.box, camera=sc.camera, altitude_m=sc.altitude_m,
                         config=GeometryConfig(alternatives=3), return_debug=True)
    img = (255 * np.clip(dbg["crop_image"], 0, 1)).astype(np.uint8)
    o = dbg["crop_origin"]
    s = size / max(img.shape)
    big = cv2.cvtColor(cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_NEAREST),
                       cv2.COLOR_GRAY2BGR)

    def draw(edges, colour, th=1):
        for e in np.asarray(edges, np.float64).reshape(-1, 4):
            p = ((e.reshape(2, 2) - o + 0.5) * s).astype(int)
            cv2.line(big, tuple(p[0]), tuple(p[1]), colour, th, cv2.LINE_AA)

    draw(t.edges, (0, 200, 0), 2)
    for alt, col in zip(dbg["alternatives"][:2], [(255, 80, 0), (255, 255, 0)], strict=False):
        draw(alt["pose"].edges, col)
    if pose is not None:
        draw(pose.edges, (0, 0, 255))
    out = np.zeros((size + 30, size, 3), np.uint8)
    out[:big.shape[0], :big.shape[1]] = big
    txt = (f"{i} {row.get('kind')} w{t.width_px:.0f} ew{row.get('ew', 0):+.2f} "
           f"r{row.get('near_rank')}")
    cv2.putText(out, txt, (2, size + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1)
    return out


def main(path, seed, kind, out, n=24):
    rows = [r for r in json.load(open(path)) if not r["ok"]
            and (kind == "all" or r.get("kind") == kind)][: int(n)]
    tiles = [tile(r["i"], int(seed), r) for r in rows]
    while len(tiles) % 6:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.vstack([np.hstack(tiles[k:k + 6]) for k in range(0, len(tiles), 6)])
    cv2.imwrite(out, grid)
    print(f"{len(rows)} tiles -> {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
