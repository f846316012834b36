"""A learned correction of the nadir-side edge of the chosen pair (beyond the paper).

In a nadir view the wall below a ledge edge is visible only on the side of the ledge that
faces the image's nadir point: the parapet's inner wall when the camera is over the roof,
the facade when it is over the ground. On the rendered scenes that wall is often only 1-3 px
wide, so it and the top/wall corner blur into one step and the refined edge on that side
lands up to a few pixels outside the top (the far edge, which has no wall in view, is
exact). How wide that wall looks is known up to its height: ``h * d / A`` pixels for a wall
of height ``h`` metres, a near edge ``d`` pixels from the nadir point and an altitude ``A``.

:class:`EdgeOffsetModel`, a small perceptron, reads the two edges' cross-section profiles
(median over the edge's length, sampled every 0.5 px outwards from each refined edge) and
the geometry (width, distance to the nadir point) and predicts how far the true
top edge lies from the refined near edge, along the outward normal (pixels, negative:
inwards). :func:`correct_edges` moves the near edge by that amount, clipped to
``max_shift_px``. The far edge is left alone: predicting its offset too made it worse on
validation scenes.

Trained by ``ledgepose train edge-offsets`` (:mod:`ledgepose.train.edge_offsets`) on rendered
scenes with true boxes, on the pairs the geometry stage got right (both edges within 4 px of
the truth); shipped as ``models/weights/edge_offsets.json`` (plain JSON: feature layout,
normalisation, weights, the training recipe and its validation numbers). It learned the
renderer's walls, and with them a prior: the renderer's walls are often at the top's
temperature, so a clean-looking step on the nadir side may be a wall's foot, and on a drawn
strip with no wall at all (``tests/test_geometry_edge_offsets.py``) it still moves the near
edge 0.4-0.8 px inwards (a wall-broadened edge there: 0.9 px out before, 0.0-0.7 px after).
Turn it off (``GeometryConfig(edge_offsets=False)``) for ledges without walls in view (a
flat strip) or scenes unlike the renderer's.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["NEAR_R", "FAR_R", "N_SCALARS", "n_features", "edge_offset_features",
           "EdgeOffsetModel", "correct_edges", "default_edge_model", "ship_edge_model"]

#: Sample positions (pixels, outwards from the refined edge) of the near-side profile:
#: it reaches further out, where a wide wall ends.
NEAR_R: np.ndarray = np.arange(-6.0, 12.0 + 1e-9, 0.5)
#: ... and of the far-side profile.
FAR_R: np.ndarray = np.arange(-6.0, 8.0 + 1e-9, 0.5)
#: Scalars after the two profiles: width / 20, log width, nadir distance / 100, nadir
#: between the edges (0/1). Nothing metric: the same pixels get the same shift at any
#: altitude (so doubling the altitude doubles the width). Measured: the altitude as two more
#: inputs (``d / A`` and ``1 / A``) gave 85.7 against 85.6 % validation success.
N_SCALARS = 4
_N_ALONG = 48


def n_features() -> int:
    """Length of one feature vector of :func:`edge_offset_features`."""
    return len(NEAR_R) + len(FAR_R) + N_SCALARS


def _profiles(img: np.ndarray, specs: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
              ) -> list[np.ndarray]:
    """For each ``(line, outward, r)``: the median over ``_N_ALONG`` stations along ``line``
    of the image sampled at ``line + r * outward`` (bilinear), ``(len(r),)``; one
    ``cv2.remap`` call for all of them."""
    import cv2

    f = (np.arange(_N_ALONG) + 0.5) / _N_ALONG
    pts = []
    for line, outward, r in specs:
        base = line[:2][None] + f[:, None] * (line[2:] - line[:2])[None]
        pts.append(base[:, None] + r[None, :, None] * outward[None, None])
    grid = np.concatenate(pts, axis=1).astype(np.float32)
    v = np.median(cv2.remap(img, grid[..., 0], grid[..., 1], cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE), axis=0)
    return np.split(v, np.cumsum([len(r) for _, _, r in specs])[:-1])


def edge_offset_features(image: Any, lines: Any, nadir_px: Any
                         ) -> tuple[np.ndarray, int, np.ndarray]:
    """Features of a chosen pair's edges for :class:`EdgeOffsetModel`.

    Args:
        image: ``(H, W)`` float image (the geometry stage's normalised crop).
        lines: ``(2, 4)`` the two refined edges, same pixels as ``image``.
        nadir_px: ``(u, v)`` where the plane normal through the camera meets the image, same
            pixels; ``None``: unknown (edge 0 is taken as the near one, "between" set).

    Returns:
        ``(x, near, outward)``: ``x`` ``(n_features(),)`` float32 (near profile, far profile,
        scalars, see :data:`N_SCALARS`), profiles centred on the strip's middle and scaled by
        their joint std; ``near`` the index (0/1) of the edge facing the nadir point;
        ``outward`` ``(2, 2)`` the unit normal of each edge pointing away from the other.
    """
    img = np.ascontiguousarray(image, np.float32)
    e = np.asarray(lines, np.float64).reshape(2, 4)
    t = e[0, 2:] - e[0, :2]
    t = t / max(float(np.linalg.norm(t)), 1e-12)
    nrm = np.array([-t[1], t[0]])
    rho = np.array([float((0.5 * (x[:2] + x[2:])) @ nrm) for x in e])
    w = abs(rho[1] - rho[0])
    outward = np.stack([nrm * (1.0 if rho[k] >= rho[1 - k] else -1.0) for k in range(2)])
    if nadir_px is None:
        near, dn, between = 0, 0.0, 1.0
    else:
        rn = float(np.asarray(nadir_px, np.float64) @ nrm)
        near = int(np.argmin(np.abs(rho - rn)))
        between = float(rho.min() <= rn <= rho.max())
        dn = abs(rho[near] - rn)
    far = 1 - near
    # the strip's middle line: edge 1 re-ordered to run the same way as edge 0
    e1 = e[1] if np.dot(e[0, 2:] - e[0, :2], e[1, 2:] - e[1, :2]) >= 0 else e[1][[2, 3, 0, 1]]
    p_near, p_far, p_mid = _profiles(img, [(e[near], outward[near], NEAR_R),
                                           (e[far], outward[far], FAR_R),
                                           (0.5 * (e[0] + e1), outward[0], np.zeros(1))])
    mid = float(p_mid[0])
    s = float(np.std(np.concatenate([p_near, p_far]))) + 1e-3
    sc = np.array([w / 20.0, np.log(max(w, 1.0)), min(dn, 400.0) / 100.0, between])
    x = np.concatenate([(p_near - mid) / s, (p_far - mid) / s, sc]).astype(np.float32)
    return x, near, outward


class EdgeOffsetModel:
    """A perceptron (ReLU hidden layers) over :func:`edge_offset_features`: the offset of the
    true near edge from the refined one, pixels along the outward normal.

    Args:
        mean, std: ``(F,)`` feature normalisation.
        layers: ``[(W (in, out), b (out,)), ...]``; the last layer has one output.
        meta: the training recipe and measured numbers (kept in the JSON).
    """

    def __init__(self, mean: Any, std: Any, layers: list[tuple[Any, Any]],
                 meta: dict[str, Any] | None = None):
        self.mean = np.asarray(mean, np.float64)
        self.std = np.asarray(std, np.float64)
        self.layers = [(np.asarray(w, np.float64), np.asarray(b, np.float64))
                       for w, b in layers]
        dims = [self.mean.shape[0]] + [w.shape[1] for w, _ in self.layers]
        ok = (self.mean.shape == self.std.shape == (n_features(),) and self.layers
              and all(w.shape == (dims[k], dims[k + 1]) and b.shape == (dims[k + 1],)
                      for k, (w, b) in enumerate(self.layers)) and dims[-1] == 1)
        if not ok:
            shapes = [(w.shape, b.shape) for w, b in self.layers]
            raise ValueError(f"edge offset model: inconsistent shapes (features "
                             f"{self.mean.shape}, expected ({n_features()},); layers {shapes})")
        self.meta = meta or {}

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``(N, F)`` (or ``(F,)``) features -> ``(N,)`` (or scalar) offsets, pixels."""
        z = (np.asarray(x, np.float64) - self.mean) / self.std
        for k, (w, b) in enumerate(self.layers):
            z = z @ w + b
            if k < len(self.layers) - 1:
                z = np.maximum(z, 0.0)
        return z[..., 0]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "edge_offsets", "near_r": NEAR_R.tolist(), "far_r": FAR_R.tolist(),
                "n_scalars": N_SCALARS, "mean": self.mean.tolist(), "std": self.std.tolist(),
                "layers": [[w.tolist(), b.tolist()] for w, b in self.layers],
                "meta": self.meta}

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict()) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> EdgeOffsetModel:
        """Read a model JSON; ``ValueError`` naming the file when it is missing or bad."""
        path = Path(path)
        try:
            d = json.loads(path.read_text())
            if (d.get("kind") != "edge_offsets" or d["near_r"] != NEAR_R.tolist()
                    or d["far_r"] != FAR_R.tolist() or d["n_scalars"] != N_SCALARS):
                raise ValueError("its feature layout differs from this version's")
            return cls(d["mean"], d["std"], [tuple(x) for x in d["layers"]], d.get("meta"))
        except (OSError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"edge offset model {path}: cannot be read ({exc})") from exc


def correct_edges(image: Any, lines: Any, nadir_px: Any, model: EdgeOffsetModel,
                  max_shift_px: float = 3.0) -> tuple[np.ndarray, float]:
    """Move the near (nadir-side) edge by the model's offset, clipped to ``max_shift_px``.

    Args:
        image, lines, nadir_px: as :func:`edge_offset_features`.
        model: the :class:`EdgeOffsetModel`.

    Returns:
        ``((2, 4) float64 edges (a copy), the shift applied in pixels along the near edge's
        outward normal)``.
    """
    x, near, outward = edge_offset_features(image, lines, nadir_px)
    shift = float(np.clip(model(x[None])[0], -max_shift_px, max_shift_px))
    e = np.array(lines, np.float64).reshape(2, 4)
    e[near] += np.tile(outward[near] * shift, 2)
    return e, shift


@functools.lru_cache(maxsize=1)
def default_edge_model() -> EdgeOffsetModel | None:
    """The shipped model (the ``edge_offsets`` entry of ``models/weights/manifest.json``,
    sha256 checked), or ``None`` if none is shipped.

    Raises:
        ValueError: the file fails the manifest's sha256 (corrupt or modified).
    """
    from ledgepose.weights import listed_file

    path = listed_file("edge_offsets", "edge_offsets.json", "edge offset model")
    return None if path is None else EdgeOffsetModel.load(path)


def ship_edge_model(path: str | Path, out_dir: str | Path | None = None) -> Path:
    """Copy a model JSON into the weights folder as ``edge_offsets.json`` and list it (sha256,
    recipe, measured numbers) as ``edge_offsets`` in ``manifest.json``."""
    from ledgepose.weights import ship_listed_file, weights_dir

    out_dir = Path(out_dir) if out_dir else weights_dir()
    model = EdgeOffsetModel.load(path)
    fields = {"hidden": [int(w.shape[1]) for w, _ in model.layers[:-1]],
              "training": model.meta.get("command"), "validation": model.meta.get("validation")}
    dst = ship_listed_file(path, out_dir, "edge_offsets.json", "edge_offsets", fields)
    default_edge_model.cache_clear()
    return dst
