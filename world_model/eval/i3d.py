"""Inception-v1 I3D (Carreira and Zisserman, "Quo Vadis, Action Recognition?"), the network FVD
measures videos with, in the module layout of the widely used PyTorch port (pytorch-i3d's
`InceptionI3d`, which TATS, VideoGPT-style and other FVD code load): its state dicts
(`rgb_imagenet.pt`, `i3d_pretrained_400.pt`, ...) load here unchanged, key for key.

Written from the paper's architecture: TensorFlow-style "same" padding computed from each input's
size, batch norm eps 1e-3, Inception blocks of four branches, a [2, 7, 7] average pool and a 1x1x1
logits convolution. `width` scales every channel count (1.0 is the published network; the tests
save a tiny random one); `num_classes` is the logits size (400 for Kinetics-400).
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

# (name, output channels of the branches: 1x1 | 1x1 -> 3x3 | 1x1 -> 3x3 | pool -> 1x1)
INCEPTION = {
    "Mixed_3b": (64, 96, 128, 16, 32, 32), "Mixed_3c": (128, 128, 192, 32, 96, 64),
    "Mixed_4b": (192, 96, 208, 16, 48, 64), "Mixed_4c": (160, 112, 224, 24, 64, 64),
    "Mixed_4d": (128, 128, 256, 24, 64, 64), "Mixed_4e": (112, 144, 288, 32, 64, 64),
    "Mixed_4f": (256, 160, 320, 32, 128, 128), "Mixed_5b": (256, 160, 320, 32, 128, 128),
    "Mixed_5c": (384, 192, 384, 48, 128, 128),
}


def _same_pad(x: torch.Tensor, kernel, stride) -> torch.Tensor:
    """TensorFlow's 'SAME' padding (the extra pixel after, not before) for this input's size."""
    pad = []
    for size, k, s in zip(reversed(x.shape[2:]), reversed(kernel), reversed(stride)):
        total = max(k - s, 0) if size % s == 0 else max(k - size % s, 0)
        pad += [total // 2, total - total // 2]
    return F.pad(x, pad)


class MaxPoolSame(nn.MaxPool3d):
    def forward(self, x):
        return super().forward(_same_pad(x, self.kernel_size, self.stride))


class Unit3D(nn.Module):
    """Conv3d (no bias) + BatchNorm + ReLU, or a plain biased conv for the logits."""

    def __init__(self, cin: int, cout: int, kernel=(1, 1, 1), stride=(1, 1, 1), bn_relu: bool = True):
        super().__init__()
        self.kernel, self.stride, self.bn_relu = tuple(kernel), tuple(stride), bn_relu
        self.conv3d = nn.Conv3d(cin, cout, self.kernel, self.stride, padding=0, bias=not bn_relu)
        if bn_relu:
            self.bn = nn.BatchNorm3d(cout, eps=0.001, momentum=0.01)

    def forward(self, x):
        x = self.conv3d(_same_pad(x, self.kernel, self.stride))
        return F.relu(self.bn(x)) if self.bn_relu else x


class InceptionBlock(nn.Module):
    def __init__(self, cin: int, c: tuple):
        super().__init__()
        self.b0 = Unit3D(cin, c[0])
        self.b1a, self.b1b = Unit3D(cin, c[1]), Unit3D(c[1], c[2], (3, 3, 3))
        self.b2a, self.b2b = Unit3D(cin, c[3]), Unit3D(c[3], c[4], (3, 3, 3))
        self.b3a, self.b3b = MaxPoolSame((3, 3, 3), (1, 1, 1)), Unit3D(cin, c[5])
        self.out_channels = c[0] + c[2] + c[4] + c[5]

    def forward(self, x):
        return torch.cat([self.b0(x), self.b1b(self.b1a(x)), self.b2b(self.b2a(x)), self.b3b(self.b3a(x))], 1)


class InceptionI3d(nn.Module):
    """[B, 3, T, 224, 224] RGB in [-1, 1] -> logits [B, num_classes] (averaged over what is left of
    time; a 16-frame clip leaves one step)."""

    def __init__(self, num_classes: int = 400, width: float = 1.0):
        super().__init__()
        w = lambda c: max(1, int(math.floor(c * width + 0.5)))  # noqa: E731
        self.num_classes, self.width = num_classes, width
        self.Conv3d_1a_7x7 = Unit3D(3, w(64), (7, 7, 7), (2, 2, 2))
        self.MaxPool3d_2a_3x3 = MaxPoolSame((1, 3, 3), (1, 2, 2))
        self.Conv3d_2b_1x1 = Unit3D(w(64), w(64))
        self.Conv3d_2c_3x3 = Unit3D(w(64), w(192), (3, 3, 3))
        self.MaxPool3d_3a_3x3 = MaxPoolSame((1, 3, 3), (1, 2, 2))
        cin = w(192)
        for name, chans in INCEPTION.items():
            if name == "Mixed_4b":
                self.MaxPool3d_4a_3x3 = MaxPoolSame((3, 3, 3), (2, 2, 2))
            if name == "Mixed_5b":
                self.MaxPool3d_5a_2x2 = MaxPoolSame((2, 2, 2), (2, 2, 2))
            block = InceptionBlock(cin, tuple(w(c) for c in chans))
            setattr(self, name, block)
            cin = block.out_channels
        self.avg_pool = nn.AvgPool3d((2, 7, 7), stride=(1, 1, 1))
        self.dropout = nn.Dropout(0.5)
        self.logits = Unit3D(cin, num_classes, bn_relu=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for module in list(self.children())[:-3]:
            x = module(x)
        x = self.logits(self.dropout(self.avg_pool(x)))
        return x.mean(dim=(2, 3, 4))
