"""The MLP every policy ends with: the paper's 4-layer MLP from the joined features to the action."""

from __future__ import annotations

from torch import nn


def mlp(in_dim: int, hidden: int, out_dim: int, layers: int = 4) -> nn.Sequential:
    """`layers` linear layers (ReLU between), in_dim -> hidden -> ... -> out_dim."""
    dims = [in_dim] + [hidden] * (layers - 1) + [out_dim]
    mods: list[nn.Module] = []
    for i in range(layers):
        mods.append(nn.Linear(dims[i], dims[i + 1]))
        if i < layers - 1:
            mods.append(nn.ReLU())
    return nn.Sequential(*mods)
