"""DarkNet-19 (YOLO9000 paper; Table II of the thermal-ledge paper), with a width multiplier.

Layers are conv-BN-leaky(0.1) blocks and five 2x2 max-pools; every filter count is scaled by
``width`` (rounded to a multiple of 8, at least 8). ``width=1.0`` is the paper's network.
The 1000-way classifier (1x1 conv, global average pool) is built when ``num_classes`` is set.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

__all__ = ["ConvBNLeaky", "DarkNet19", "DarkNet19Config", "scaled_channels", "DARKNET19_LAYERS"]

# Table II: ("C", filters, kernel) or ("M",) for a 2x2/2 max-pool.
DARKNET19_LAYERS: tuple[tuple, ...] = (
    ("C", 32, 3), ("M",),
    ("C", 64, 3), ("M",),
    ("C", 128, 3), ("C", 64, 1), ("C", 128, 3), ("M",),
    ("C", 256, 3), ("C", 128, 1), ("C", 256, 3), ("M",),
    ("C", 512, 3), ("C", 256, 1), ("C", 512, 3), ("C", 256, 1), ("C", 512, 3), ("M",),
    ("C", 1024, 3), ("C", 512, 1), ("C", 1024, 3), ("C", 512, 1), ("C", 1024, 3),
)
# Index (in DARKNET19_LAYERS) of the last layer at stride 16: YOLOv2's passthrough source.
_STRIDE16_END = 16


def scaled_channels(channels: int, width: float) -> int:
    """``channels * width`` rounded to a multiple of 8 (at least 8)."""
    return max(8, int(round(channels * width / 8.0)) * 8)


@dataclass(frozen=True)
class DarkNet19Config:
    """Args:
    width: filter multiplier (1.0 = the paper's DarkNet-19).
    in_channels: 1 for thermal frames, 3 for RGB.
    num_classes: build the classifier head with this many classes (None: features only).
    """

    width: float = 1.0
    in_channels: int = 1
    num_classes: int | None = None


class ConvBNLeaky(nn.Sequential):
    """Conv (no bias, 'same' padding) -> BatchNorm -> LeakyReLU(0.1), as darknet builds it."""

    def __init__(self, c_in: int, c_out: int, kernel: int) -> None:
        super().__init__(
            nn.Conv2d(c_in, c_out, kernel, padding=kernel // 2, bias=False),
            nn.BatchNorm2d(c_out),
            nn.LeakyReLU(0.1, inplace=True),
        )


class DarkNet19(nn.Module):
    """DarkNet-19 backbone.

    ``forward(x)`` returns ``(c4, c5)``: the last stride-16 feature map (``512*width``
    channels; YOLOv2's passthrough source) and the stride-32 map (``1024*width`` channels).
    ``classify(x)`` returns class logits ``(B, num_classes)`` when the head was built.

    Shape:
        x: ``(B, in_channels, H, W)`` with H, W multiples of 32.
        c4: ``(B, C4, H/16, W/16)``; c5: ``(B, C5, H/32, W/32)``.
    """

    def __init__(self, config: DarkNet19Config = DarkNet19Config()) -> None:
        super().__init__()
        self.config = config
        layers: list[nn.Module] = []
        c_in = config.in_channels
        for spec in DARKNET19_LAYERS:
            if spec[0] == "M":
                layers.append(nn.MaxPool2d(2, 2))
            else:
                c_out = scaled_channels(spec[1], config.width)
                layers.append(ConvBNLeaky(c_in, c_out, spec[2]))
                c_in = c_out
        self.stage4 = nn.Sequential(*layers[: _STRIDE16_END + 1])
        self.stage5 = nn.Sequential(*layers[_STRIDE16_END + 1:])
        self.c4_channels = scaled_channels(512, config.width)
        self.c5_channels = c_in
        self.classifier: nn.Module | None = None
        if config.num_classes is not None:
            self.classifier = nn.Conv2d(c_in, config.num_classes, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        c4 = self.stage4(x)
        return c4, self.stage5(c4)

    def classify(self, x: torch.Tensor) -> torch.Tensor:
        """Class logits ``(B, num_classes)`` (1x1 conv then global average pool)."""
        if self.classifier is None:
            raise RuntimeError("DarkNet19 was built without a classifier (num_classes=None)")
        return self.classifier(self(x)[1]).mean(dim=(2, 3))
