"""The diffusion policy: observation encoder, transformer denoiser under DDIM, normalisers."""

from srg.policy.policy import DiffusionPolicy, PolicyConfig

__all__ = ["DiffusionPolicy", "PolicyConfig"]
