"""The 4D Point-E transformer: every point of the T clouds is a token (its xyz through a linear layer,
plus a learned embedding of its frame), preceded by a timestep token and one conditioning token; a
pre-norm transformer encoder over all tokens; a linear head gives each point's noise (epsilon).

Conditioning as the paper's 4D Point-E: the mean of an image embedding and a text embedding. The paper
takes both from CLIP; no CLIP weights are local here, so the image embedding is a small CNN over the
first frame trained with the model, and the text embedding the mean of the prompt's MiniLM tokens
(the world model's frozen text encoder) through a linear layer.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class PointEConfig:
    frames: int = 4            # T point clouds (the paper: 4)
    points: int = 256          # n points per cloud (the paper: 8,192; CPU-sized here)
    width: int = 64
    layers: int = 3
    heads: int = 4
    text_dim: int = 384        # MiniLM
    image_size: int = 32       # the first frame is resized to this square

    def to_dict(self) -> dict:
        return asdict(self)


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding [B, dim] of integer timesteps [B]."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=1)


class ImageEncoder(nn.Module):
    """First frame [B, 3, S, S] in [-1, 1] -> [B, width]."""

    def __init__(self, width: int):
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(3, 16, 3, 2, 1), nn.SiLU(), nn.Conv2d(16, 32, 3, 2, 1), nn.SiLU(),
                                 nn.Conv2d(32, 64, 3, 2, 1), nn.SiLU(), nn.AdaptiveAvgPool2d(1), nn.Flatten(),
                                 nn.Linear(64, width))

    def forward(self, img: torch.Tensor) -> torch.Tensor:
        return self.net(img)


class PointE4D(nn.Module):
    def __init__(self, cfg: PointEConfig):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.point_in = nn.Linear(3, w)
        self.frame_embed = nn.Parameter(torch.randn(cfg.frames, w) * 0.02)
        self.time_mlp = nn.Sequential(nn.Linear(w, w), nn.SiLU(), nn.Linear(w, w))
        self.image = ImageEncoder(w)
        self.text = nn.Linear(cfg.text_dim, w)
        layer = nn.TransformerEncoderLayer(w, cfg.heads, 4 * w, dropout=0.0, activation="gelu",
                                           batch_first=True, norm_first=True)
        self.blocks = nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(w)
        self.out = nn.Linear(w, 3)

    def condition(self, image: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """[B, width]: the mean of the image and the text embedding (the paper's conditioning)."""
        return 0.5 * (self.image(image) + self.text(text))

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """x [B, T * n, 3] noisy normalised points (frame-major), t [B], cond [B, width] -> eps."""
        B, N, _ = x.shape
        n = N // self.cfg.frames
        tokens = self.point_in(x) + self.frame_embed.repeat_interleave(n, dim=0)[None]
        t_tok = self.time_mlp(timestep_embedding(t, self.cfg.width))
        h = self.blocks(torch.cat([t_tok[:, None], cond[:, None], tokens], dim=1))
        return self.out(self.norm(h[:, 2:]))

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
