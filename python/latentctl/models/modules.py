"""Building blocks of the networks."""

from __future__ import annotations

import torch
from torch import nn


def mlp(in_dim: int, hidden: int, out_dim: int | None, layers: int) -> nn.Sequential:
    """`layers` fully connected layers of width `hidden` with ELU, then a linear output layer (if out_dim)."""
    mods: list[nn.Module] = []
    width = in_dim
    for _ in range(layers):
        mods += [nn.Linear(width, hidden), nn.ELU()]
        width = hidden
    if out_dim is not None:
        mods.append(nn.Linear(width, out_dim))
    return nn.Sequential(*mods)


class Standardizer(nn.Module):
    """x_n = (x - mean) / std with train-split statistics kept as buffers (saved with the weights)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def set(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.mean.copy_(mean)
        self.std.copy_(torch.clamp(std, min=1e-6))  # constant columns (e.g. a zero force) stay finite

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def inverse(self, x_n: torch.Tensor) -> torch.Tensor:
        return x_n * self.std + self.mean
