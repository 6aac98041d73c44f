"""The paper's policy: inverse dynamics on point clouds, a_i = ID(s_i, s_{i+1}, instruction).

Each state's point cloud (world frame, background and floor removed: states.py; N points with
colour) goes through one shared PointNet (a per-point MLP, then max- and mean-pooling over the
points: Qi et al. 2017); the two global features, their difference and the instruction embedding
are joined and a 4-layer MLP gives the 7-DoF action (actions.py's 10 outputs). Training adds the
paper's relative Gaussian noise to the point coordinates (not the colours).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from .actions import OUT_DIM
from .mlp import mlp
from .states import State, relative_noise, sample_cloud
from .text import TEXT_DIM

# size presets: points sampled per state, per-point MLP widths, MLP hidden width
PRESETS = {
    "tiny": dict(points=256, widths=(32, 64, 128), hidden=128),
    "cpu": dict(points=1024, widths=(64, 128, 256), hidden=256),
    "paper": dict(points=8192, widths=(64, 128, 256, 1024), hidden=512),
}


class PointNetEncoder(nn.Module):
    """[B, N, 6] points -> [B, 2 * widths[-1]] (max and mean over the points)."""

    def __init__(self, widths=(64, 128, 256), in_dim: int = 6):
        super().__init__()
        layers, d = [], in_dim
        for i, w in enumerate(widths):
            layers.append(nn.Linear(d, w))         # per point (a matmul: far faster than Conv1d(k=1) on CPU)
            if i < len(widths) - 1:
                layers.append(nn.ReLU())
            d = w
        self.net = nn.Sequential(*layers)
        self.out_dim = 2 * d

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        f = self.net(points)
        return torch.cat([f.max(dim=1).values, f.mean(dim=1)], dim=1)


class PointCloudID(nn.Module):
    needs_future = True

    def __init__(self, points: int = 1024, widths=(64, 128, 256), hidden: int = 256, noise: float = 0.2):
        super().__init__()
        self.points, self.noise = int(points), float(noise)
        self.encoder = PointNetEncoder(tuple(widths))
        self.head = mlp(3 * self.encoder.out_dim + TEXT_DIM, hidden, OUT_DIM)

    def inputs(self, now: list[State], future: list[State], rng: np.random.Generator, train: bool) -> dict:
        return {"now": self._clouds(now, rng, train), "future": self._clouds(future, rng, train)}

    def _clouds(self, states: list[State], rng, train: bool) -> torch.Tensor:
        out = []
        for s in states:
            pts = sample_cloud(s.cloud(), self.points, rng)
            if train:
                pts[:, :3] = relative_noise(pts[:, :3], self.noise, rng)
            out.append(pts)
        return torch.from_numpy(np.stack(out))

    def forward(self, inputs: dict, text: torch.Tensor) -> torch.Tensor:
        a, b = self.encoder(inputs["now"]), self.encoder(inputs["future"])
        return self.head(torch.cat([a, b, b - a, text], dim=1))
