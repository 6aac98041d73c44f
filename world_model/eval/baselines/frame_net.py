"""The frame estimator's network (frame_estimator.py trains and loads it; frame_estimator_config.py
builds it on the meta device for the header check): a small U-Net, per frame, RGB -> affine-invariant
depth and unit normals."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1), nn.SiLU(), nn.Conv2d(cout, cout, 3, 1, 1), nn.SiLU())


class FrameNet(nn.Module):
    """[N, 3, H, W] RGB in [-1, 1] -> ([N, H, W] affine-invariant depth, [N, 3, H, W] unit normals)."""

    def __init__(self, c: int = 24):
        super().__init__()
        self.e1, self.e2, self.e3 = _block(3, c), _block(c, 2 * c, 2), _block(2 * c, 4 * c, 2)
        self.d2, self.d1 = _block(6 * c, 2 * c), _block(3 * c, c)
        self.head = nn.Conv2d(c, 4, 1)

    def forward(self, x: torch.Tensor):
        a = self.e1(x)
        b = self.e2(a)
        c = self.e3(b)
        up = lambda t, ref: F.interpolate(t, size=ref.shape[-2:], mode="bilinear", align_corners=False)  # noqa: E731
        h = self.d1(torch.cat([up(self.d2(torch.cat([up(c, b), b], 1)), a), a], 1))
        out = self.head(h)
        return out[:, 0], F.normalize(out[:, 1:], dim=1, eps=1e-6)
