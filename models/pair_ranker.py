"""The patch ranker's network: the pair search's candidates ranked on what they look like.

**Beyond the paper.** :mod:`ledgepose.geometry.ranker` explains why the candidates of a crop
need a learned ranking; this network reads, besides the hand-made features of a candidate
(:data:`ledgepose.geometry.ranker.FEATURES`), its *strip patch*
(:func:`ledgepose.geometry.ranker.pair_patches`): the image resampled into the pair's frame,
rows across the pair (its two edges at 1/3 and 2/3), columns along it. A ledge, a pipe, a
seam and a ledge measured from its wall foot differ there in ways the factors summarise
poorly (where the profile steps, what lies beyond each edge).

Layout (patch ``24 x 32``, ``channels = (16, 32, 32)``):

====== ================================================================= ==============
stage  operation                                                         output
====== ================================================================= ==============
C1     conv 3x3 + ReLU, max-pool 2                                       16 x 12 x 16
C2     conv 3x3 + ReLU, max-pool 2                                       32 x 6 x 8
C3     conv 3x3 + ReLU, mean over the columns (along the pair)           32 x 6
FC1    [C3 flattened, normalised features] -> ``hidden`` + ReLU          hidden
FC2    -> 1 ranking logit                                                1
====== ================================================================= ==============

The mean along the pair makes the output blind to where along the overlap something lies
and keeps the across-pair profile (6 rows of 4 patch rows each).
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["PairPatchNet"]


class PairPatchNet(nn.Module):
    """Ranking logit of candidate pairs from their strip patches and features.

    Args:
        n_features: length of a candidate's (normalised) feature vector.
        patch_hw: ``(rows, cols)`` of the patches (multiples of 4).
        channels: widths of the three convolutions.
        hidden: width of the fully connected layer.
    """

    def __init__(self, n_features: int, patch_hw: tuple[int, int] = (24, 32),
                 channels: tuple[int, int, int] = (16, 32, 32), hidden: int = 64) -> None:
        super().__init__()
        rows, cols = patch_hw
        if rows % 4 or cols % 4:
            raise ValueError(f"patch_hw must be multiples of 4, got {patch_hw}")
        c1, c2, c3 = channels
        self.config = {"n_features": int(n_features), "patch_hw": [int(rows), int(cols)],
                       "channels": [int(c1), int(c2), int(c3)], "hidden": int(hidden)}
        self.conv = nn.Sequential(
            nn.Conv2d(1, c1, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(c1, c2, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(c2, c3, 3, padding=1), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(c3 * (rows // 4) + n_features, hidden), nn.ReLU(),
                                  nn.Linear(hidden, 1))

    def forward(self, patches: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """``(B, rows, cols)`` or ``(B, 1, rows, cols)`` patches + ``(B, F)`` normalised
        features -> ``(B,)`` ranking logits."""
        if patches.dim() == 3:
            patches = patches[:, None]
        z = self.conv(patches).mean(dim=3).flatten(1)
        return self.head(torch.cat([z, features], 1))[:, 0]
