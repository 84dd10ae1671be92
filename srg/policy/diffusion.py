"""The action head: a transformer denoiser with cross-attention to the observation tokens,
under diffusers' DDIM scheduler.

Actions (B, Tp, Da), normalised to [-1, 1], are projected into a latent token per step, refined
by decoder layers that self-attend over the chunk and cross-attend to the observation tokens
(B, To, d_model) and to the diffusion timestep, and projected back by a linear head to the
predicted noise (epsilon). DDIM: 100 training timesteps, 16 inference steps,
`squaredcos_cap_v2` betas. The training loss is the RMSE of the predicted noise, as the paper
writes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn as nn


@dataclass(frozen=True)
class HeadConfig:
    action_dim: int = 8
    horizon: int = 16  # Tp, predicted
    n_action_steps: int = 8  # Ta, executed
    d_model: int = 256
    layers: int = 4
    n_heads: int = 4
    train_timesteps: int = 100
    inference_steps: int = 16


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    half = dim // 2
    freqs = torch.exp(-math.log(10000) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None]
    return torch.cat([torch.sin(args), torch.cos(args)], dim=1)


class TransformerDenoiser(nn.Module):
    def __init__(self, cfg: HeadConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.inp = nn.Linear(cfg.action_dim, d)
        self.pos = nn.Parameter(torch.zeros(1, cfg.horizon, d))
        self.time = nn.Sequential(nn.Linear(d, 4 * d), nn.Mish(), nn.Linear(4 * d, d))
        layer = nn.TransformerDecoderLayer(d, cfg.n_heads, 4 * d, dropout=0.0, batch_first=True, norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, cfg.layers)
        self.norm = nn.LayerNorm(d)
        self.out = nn.Linear(d, cfg.action_dim)
        nn.init.normal_(self.pos, std=0.02)

    def forward(self, noisy_actions: torch.Tensor, t: torch.Tensor, obs_tokens: torch.Tensor) -> torch.Tensor:
        """noisy_actions (B, Tp, Da), t (B,), obs_tokens (B, To, d) -> predicted noise (B, Tp, Da)."""
        x = self.inp(noisy_actions) + self.pos[:, :noisy_actions.shape[1]]
        t_tok = self.time(timestep_embedding(t, self.cfg.d_model)).unsqueeze(1)
        memory = torch.cat([t_tok, obs_tokens], dim=1)  # the timestep is one more thing to attend to
        return self.out(self.norm(self.decoder(x, memory)))


def make_scheduler(cfg: HeadConfig):
    from diffusers import DDIMScheduler

    return DDIMScheduler(num_train_timesteps=cfg.train_timesteps, beta_schedule="squaredcos_cap_v2",
                         prediction_type="epsilon", clip_sample=True, set_alpha_to_one=True, steps_offset=0)
