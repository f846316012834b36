"""The cross-section network: where a crop's ledge edges lie across the ledge.

**Beyond the paper.** :mod:`ledgepose.geometry.cross_section` samples a crop across the
direction of the pair search's best pair into a 1-D profile (one value per pixel of offset
from the box centre, several channels); this network reads the whole profile at once and
gives, for each offset, the log-probability that the ledge's first / second edge (in the
order of the offsets) lies there. Seeing the whole cross-section -- roof, ledge top, wall,
ground, and the pipes and seams beside it -- is what the pair ranker's per-candidate factors
do not.

Layout (``width = 48``; every convolution keeps the length ``L``):

====== ============================================================ ==============
stage  operation                                                    output
====== ============================================================ ==============
in     conv 5 + batch norm + ReLU                                   48 x L
blocks 8 residual blocks: conv 3 (dilation 1, 2, 4, 8, 16, 32, 1,   48 x L
       2) + batch norm + ReLU, added to the block's input
out    conv 1                                                       2 x L logits
====== ============================================================ ==============

The receptive field (about 140 px) covers most of a 192-px profile, so the logit at one
offset depends on what lies on both sides of it.
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["CrossSectionNet"]


class _Block(nn.Module):
    def __init__(self, width: int, dilation: int) -> None:
        super().__init__()
        self.conv = nn.Conv1d(width, width, 3, padding=dilation, dilation=dilation)
        self.bn = nn.BatchNorm1d(width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + torch.relu(self.bn(self.conv(x)))


class CrossSectionNet(nn.Module):
    """Edge logits along a cross-section profile.

    Args:
        in_channels: channels of the profile (:data:`ledgepose.geometry.cross_section.CHANNELS`).
        width: channels of the hidden convolutions.
        dilations: one residual block per entry.

    Input ``(B, in_channels, L)``, output ``(B, 2, L)``: per offset, the logit of the first
    and of the second edge (softmax over ``L`` gives each edge's distribution).
    """

    def __init__(self, in_channels: int = 6, width: int = 48,
                 dilations: tuple[int, ...] = (1, 2, 4, 8, 16, 32, 1, 2)) -> None:
        super().__init__()
        self.config = {"in_channels": int(in_channels), "width": int(width),
                       "dilations": [int(d) for d in dilations]}
        self.inp = nn.Sequential(nn.Conv1d(in_channels, width, 5, padding=2),
                                 nn.BatchNorm1d(width), nn.ReLU())
        self.blocks = nn.Sequential(*[_Block(width, d) for d in dilations])
        self.out = nn.Conv1d(width, 2, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 3 or x.shape[1] != self.config["in_channels"]:
            raise ValueError(f"CrossSectionNet: expected (B, {self.config['in_channels']}, L), "
                             f"got {tuple(x.shape)}")
        return self.out(self.blocks(self.inp(x)))
