"""Min-max normalisation of actions and states to [-1, 1], fitted on the training demos and
saved with the checkpoint (as state-dict buffers, so it travels with the weights)."""

from __future__ import annotations

import torch
import torch.nn as nn


class RangeNormalizer(nn.Module):
    def __init__(self, dim: int, eps: float = 1e-4):
        super().__init__()
        self.register_buffer("low", -torch.ones(dim))
        self.register_buffer("high", torch.ones(dim))
        self.register_buffer("fitted", torch.tensor(False))
        self.eps = eps

    @torch.no_grad()
    def fit(self, data: torch.Tensor) -> "RangeNormalizer":
        """data (..., dim); dimensions that never change keep a unit range around their value."""
        flat = data.reshape(-1, data.shape[-1]).float()
        low, high = flat.min(0).values, flat.max(0).values
        flat_dims = (high - low) < self.eps
        low = torch.where(flat_dims, low - 1, low)
        high = torch.where(flat_dims, high + 1, high)
        self.low.copy_(low)
        self.high.copy_(high)
        self.fitted.fill_(True)
        return self

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return 2 * (x - self.low) / (self.high - self.low) - 1

    def unnormalize(self, y: torch.Tensor) -> torch.Tensor:
        return (y + 1) / 2 * (self.high - self.low) + self.low
