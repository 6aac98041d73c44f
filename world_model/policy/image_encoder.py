"""A small convolutional image encoder for the RGB policies (Image-BC, the 2D inverse dynamics):
strided 3x3 convolutions, pooled to a 4x4 grid (so any image size works, and where things are in
the picture, the gripper or a handle, survives), flattened through a linear layer."""

from __future__ import annotations

import torch
from torch import nn

GRID = 4


class ConvEncoder(nn.Module):
    """[B, C, H, W] in [0, 1] -> [B, out_dim]."""

    def __init__(self, in_channels: int = 3, channels=(32, 64, 128, 128), out_dim: int = 256):
        super().__init__()
        layers, d = [], in_channels
        for c in channels:
            layers += [nn.Conv2d(d, c, 3, stride=2, padding=1), nn.ReLU()]
            d = c
        self.net = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(GRID), nn.Flatten())
        self.proj = nn.Linear(d * GRID * GRID, out_dim)
        self.out_dim = out_dim

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.proj(self.net(images * 2.0 - 1.0)))
