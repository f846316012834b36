"""The patch pose verifier's network: is the pose the pipeline found a right one, judged on
what its strip looks like as well as on the pipeline's numbers.

**Beyond the paper.** :mod:`ledgepose.verifier` explains why a pose needs a verifier. This
network reads, besides the pose's features (:data:`ledgepose.verifier.FEATURES`), its
*strip patch* (:func:`ledgepose.verifier.strip_patch`): the frame resampled into the pose's
own frame, rows across the two edges with two widths and 8 px of context beyond each (the
nadir-facing side first), columns along the edges' overlap. A ledge top between a roof and
the ground far below, a pipe or a seam on a roof, and a facade strip differ there in ways
the pipeline's factors summarise poorly.

The shipped verifier (``train pose-verifier --patch``) gives it two patch channels
(``in_channels = 2``): the strip patch and the wide patch (six widths and 24 px of context
beyond each edge), each standardised on its own; the layout is otherwise the same.

Layout (patch ``40 x 32``, ``channels = (16, 32, 64)``):

====== ================================================================= ==============
stage  operation                                                         output
====== ================================================================= ==============
C1     conv 3x3 + ReLU, max-pool 2                                       16 x 20 x 16
C2     conv 3x3 + ReLU, max-pool 2                                       32 x 10 x 8
C3     conv 3x3 + ReLU, mean over the whole map                          64
FC1    [C3, normalised features] -> ``hidden`` + ReLU (+ dropout 0.1)    hidden
FC2    -> 1 logit (the pose is right)                                    1
====== ================================================================= ==============
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["PoseVerifierNet", "PoseVerifierEnsemble"]


class PoseVerifierNet(nn.Module):
    """Logit that a pose is right, from its strip patch and its features.

    Args:
        n_features: length of a pose's (normalised) feature vector.
        channels: widths of the three convolutions.
        hidden: width of the fully connected layer.
        dropout: dropout after FC1 while training.
        in_channels: patch channels: one per strip context the verifier reads (1: the
            strip patch; 2: it and the wide patch, see
            :attr:`ledgepose.verifier.PatchPoseVerifier.contexts`).
    """

    def __init__(self, n_features: int, channels: tuple[int, int, int] = (16, 32, 64),
                 hidden: int = 64, dropout: float = 0.1, in_channels: int = 1) -> None:
        super().__init__()
        c1, c2, c3 = (int(c) for c in channels)
        self.config = {"n_features": int(n_features), "channels": [c1, c2, c3],
                       "hidden": int(hidden), "dropout": float(dropout),
                       "in_channels": int(in_channels)}
        self.conv = nn.Sequential(
            nn.Conv2d(int(in_channels), c1, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(c1, c2, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(c2, c3, 3, padding=1), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(c3 + int(n_features), int(hidden)), nn.ReLU(),
                                  nn.Dropout(float(dropout)), nn.Linear(int(hidden), 1))

    @classmethod
    def from_config(cls, config: dict) -> PoseVerifierNet:
        """A network of the layout :attr:`config` describes (untrained); ``dropout`` and
        ``in_channels`` default to 0.1 and 1, as files written before they were kept."""
        return cls(config["n_features"], tuple(config["channels"]), config["hidden"],
                   config.get("dropout", 0.1), config.get("in_channels", 1))

    def forward(self, patches: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """``(B, C, rows, cols)`` (or ``(B, rows, cols)`` for one channel) normalised
        patches + ``(B, F)`` normalised features -> ``(B,)`` logits."""
        if patches.dim() == 3:
            patches = patches[:, None]
        z = self.conv(patches).mean(dim=(2, 3))
        return self.head(torch.cat([z, features], 1))[:, 0]


class PoseVerifierEnsemble(nn.Module):
    """The mean probability of several :class:`PoseVerifierNet`: one module, so that the
    patch verifier's networks export to one ONNX graph and run in one onnxruntime call.

    Args:
        nets: the networks (their eval mode is the caller's).
    """

    def __init__(self, nets: list[PoseVerifierNet]) -> None:
        super().__init__()
        self.nets = nn.ModuleList(nets)

    def forward(self, patches: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """As :meth:`PoseVerifierNet.forward`, -> ``(B,)`` mean probability."""
        return torch.stack([torch.sigmoid(net(patches, features)) for net in self.nets]).mean(0)
