"""AugFusion (the paper's Algorithm 1) and the photometric operations it draws from.

Images are float tensors (B, C, H, W) in [0, 1], on any device; every random draw comes from
the caller's `torch.Generator`, so the same seed gives the same batch. Every operation is
photometric (no geometry changes), so augmented RGB stays aligned with depth and grasp boxes,
and every operation at severity 0 returns its input unchanged.

Algorithm 1, per image: draw xi ~ U(0, 1) and chain weights w ~ Dirichlet(alpha). If xi > beta
the image is a mix of k chains, chain i applying L_i ~ U{1..k} operations drawn from the
library, and y = lam * sum_i w_i chain_i(x) + (1 - lam) * x with lam ~ Beta(alpha, alpha). If
xi < beta, k operations are applied one after another to the image and lam is forced to 1.
The paper's listing initialises x_t with x before adding the weighted chains, which would
double the image's intensity; like AugMix (Hendrycks et al., 2020) this implementation starts
the mix from zero, so a mix of chains of identity operations is the image itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

Op = Callable[[torch.Tensor, torch.Tensor, torch.Generator], torch.Tensor]


class WindowDraws:
    """The generator as the operations see it when each image is a window of `frames`
    consecutive rows (B * frames rows in all): every draw is made once per window, in the order
    and of the size a call on one frame would make it, and repeated for the window's frames. So
    a window's frames get one augmentation, the very one each would get alone from the same
    generator state, at the cost of one call instead of `frames`."""

    def __init__(self, generator: torch.Generator, frames: int):
        self.generator, self.frames = generator, frames

    def per_row(self, v: torch.Tensor) -> torch.Tensor:
        return v.repeat_interleave(self.frames, dim=0) if self.frames > 1 else v


def _draws(g) -> WindowDraws:
    return g if isinstance(g, WindowDraws) else WindowDraws(g, 1)


def _u(n: int, g, device) -> torch.Tensor:
    d = _draws(g)
    return d.per_row(torch.rand(n // d.frames, generator=d.generator, device="cpu")).to(device)


def _sign(n: int, g, device) -> torch.Tensor:
    d = _draws(g)
    return d.per_row(torch.randint(0, 2, (n // d.frames,), generator=d.generator) * 2 - 1).to(device, torch.float32)


def _randn(shape, g, device) -> torch.Tensor:
    d = _draws(g)
    return d.per_row(torch.randn((shape[0] // d.frames, *shape[1:]), generator=d.generator)).to(device)


def _b(v: torch.Tensor) -> torch.Tensor:
    return v.view(-1, 1, 1, 1)


def _blend(x: torch.Tensor, y: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """x + s (y - x): operations with no natural strength reach full effect at severity 1."""
    return x + _b(s) * (y - x)


def _grey(x: torch.Tensor) -> torch.Tensor:
    return (0.299 * x[:, 0:1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:3]).expand_as(x)


def _srgb_to_linear(x):
    return torch.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(x):
    return torch.where(x <= 0.0031308, 12.92 * x, 1.055 * x.clamp_min(0.0031308) ** (1 / 2.4) - 0.055)


def _conv_per_image(x: torch.Tensor, kernels: torch.Tensor) -> torch.Tensor:
    """Convolve each image with its own (k, k) kernel (same for its channels), reflect padding."""
    B, C, H, W = x.shape
    k = kernels.shape[-1]
    xp = F.pad(x.reshape(1, B * C, H, W), (k // 2,) * 4, mode="reflect")
    w = kernels.repeat_interleave(C, dim=0).unsqueeze(1)  # (B*C, 1, k, k)
    return F.conv2d(xp, w, groups=B * C).reshape(B, C, H, W)


# --------------------------------------------------------------------- in-distribution (AugMix)


def autocontrast(x, s, g):
    lo = x.amin(dim=(2, 3), keepdim=True)
    hi = x.amax(dim=(2, 3), keepdim=True)
    y = torch.where(hi - lo > 1e-3, (x - lo) / (hi - lo).clamp_min(1e-3), x)
    return _blend(x, y, s)


def equalize(x, s, g):
    q = torch.round(x * 255).long().clamp(0, 255)
    B, C = x.shape[:2]
    flat = q.reshape(B * C, -1)
    hist = torch.zeros(B * C, 256, device=x.device).scatter_add_(1, flat, torch.ones_like(flat, dtype=torch.float32))
    cdf = hist.cumsum(1)
    cdf = (cdf - cdf[:, :1]) / (cdf[:, -1:] - cdf[:, :1]).clamp_min(1)
    y = cdf.gather(1, flat).reshape_as(x)
    return _blend(x, y, s)


def posterize(x, s, g):
    bits = 8 - torch.round(4 * s)  # 8 bits (identity) .. 4 bits
    levels = _b(2 ** bits - 1)
    y = torch.round(x * levels) / levels
    return torch.where(_b(bits) >= 8, x, y)


def solarize(x, s, g):
    threshold = _b(1 - s)  # severity 0: nothing is above 1
    return torch.where(x > threshold, 1 - x, x)


def sharpness(x, s, g):
    k = torch.tensor([[1, 1, 1], [1, 5, 1], [1, 1, 1]], dtype=x.dtype, device=x.device) / 13
    smooth = _conv_per_image(x, k.expand(x.shape[0], 3, 3))
    factor = 1 + 0.9 * s * _sign(len(s), g, x.device)  # sharper or softer
    return (smooth + _b(factor) * (x - smooth)).clamp(0, 1)


def color(x, s, g):
    factor = 1 + 0.9 * s * _sign(len(s), g, x.device)
    grey = _grey(x)
    return (grey + _b(factor) * (x - grey)).clamp(0, 1)


def contrast(x, s, g):
    factor = 1 + 0.9 * s * _sign(len(s), g, x.device)
    mean = _grey(x).mean(dim=(1, 2, 3), keepdim=True)
    return (mean + _b(factor) * (x - mean)).clamp(0, 1)


def brightness(x, s, g):
    factor = 1 + 0.9 * s * _sign(len(s), g, x.device)
    return (x * _b(factor)).clamp(0, 1)


# ------------------------------------------------------------- out-of-distribution corruptions


def exposure_gain(x, s, g):
    """Exposure change: a gain of up to 2 stops either way, applied to linear light."""
    stops = 2.0 * s * (2 * _u(len(s), g, x.device) - 1)
    return _linear_to_srgb((_srgb_to_linear(x) * _b(2 ** stops)).clamp(0, 1))


def gamma(x, s, g):
    exponent = 2 ** (1.2 * s * (2 * _u(len(s), g, x.device) - 1))
    return x.clamp_min(0) ** _b(exponent)


def colour_cast(x, s, g):
    """Colour temperature shift: warm (more red, less blue) or cool."""
    t = 0.3 * s * (2 * _u(len(s), g, x.device) - 1)
    gains = torch.stack([1 + t, torch.ones_like(t), 1 - t], dim=1).view(-1, 3, 1, 1)
    return (x * gains).clamp(0, 1)


def illumination_gradient(x, s, g):
    """Lighting shift: a linear ramp of brightness across the image in a random direction."""
    B, _, H, W = x.shape
    angle = 2 * math.pi * _u(B, g, x.device)
    yy, xx = torch.meshgrid(torch.linspace(-1, 1, H, device=x.device), torch.linspace(-1, 1, W, device=x.device),
                            indexing="ij")
    ramp = torch.cos(angle).view(-1, 1, 1) * xx + torch.sin(angle).view(-1, 1, 1) * yy
    return (x * (1 + 0.6 * _b(s) * ramp.unsqueeze(1) / math.sqrt(2))).clamp(0, 1)


def vignetting(x, s, g):
    B, _, H, W = x.shape
    yy, xx = torch.meshgrid(torch.linspace(-1, 1, H, device=x.device), torch.linspace(-1, 1, W, device=x.device),
                            indexing="ij")
    r2 = ((xx ** 2 + yy ** 2) / 2).expand(B, 1, H, W)
    return x * (1 - 0.8 * _b(s) * r2)


def gaussian_noise(x, s, g):
    n = _randn(x.shape, g, x.device)
    return (x + 0.12 * _b(s) * n).clamp(0, 1)


def shot_noise(x, s, g):
    """Photon noise: variance proportional to the signal (fewer photons at higher severity)."""
    n = _randn(x.shape, g, x.device)
    return (x + torch.sqrt(x.clamp_min(0) * 0.04 * _b(s)) * n).clamp(0, 1)


def _gaussian_kernels(sigma: torch.Tensor, k: int) -> torch.Tensor:
    r = torch.arange(k, device=sigma.device, dtype=torch.float32) - k // 2
    g1 = torch.exp(-(r[None] ** 2) / (2 * sigma[:, None].clamp_min(1e-3) ** 2))
    g1 = g1 / g1.sum(1, keepdim=True)
    return g1[:, :, None] * g1[:, None, :]


def gaussian_blur(x, s, g):
    sigma = 2.0 * s
    kernels = _gaussian_kernels(sigma, 9)
    y = _conv_per_image(x, kernels)
    return torch.where(_b(s) > 0, y, x)


def motion_blur(x, s, g):
    B = x.shape[0]
    k = 11
    length = 1 + 9 * s  # pixels
    angle = math.pi * _u(B, g, x.device)
    r = torch.arange(k, device=x.device, dtype=torch.float32) - k // 2
    yy, xx = torch.meshgrid(r, r, indexing="ij")
    c, sn = torch.cos(angle).view(-1, 1, 1), torch.sin(angle).view(-1, 1, 1)
    along = xx * c + yy * sn
    across = -xx * sn + yy * c
    kern = ((across.abs() <= 0.5) & (along.abs() <= _b(length).view(-1, 1, 1) / 2)).float()
    kern = kern / kern.sum(dim=(1, 2), keepdim=True)
    return torch.where(_b(s) > 0, _conv_per_image(x, kern), x)


def defocus_blur(x, s, g):
    k = 9
    radius = 0.5 + 3.5 * s
    r = torch.arange(k, device=x.device, dtype=torch.float32) - k // 2
    yy, xx = torch.meshgrid(r, r, indexing="ij")
    disk = ((xx ** 2 + yy ** 2)[None] <= _b(radius).view(-1, 1, 1) ** 2).float()
    disk = disk / disk.sum(dim=(1, 2), keepdim=True)
    return torch.where(_b(s) > 0, _conv_per_image(x, disk), x)


def jpeg(x, s, g):
    """JPEG compression at quality 95 (severity ~0) down to 10 (severity 1). The codec runs on
    the CPU (OpenCV), image by image; the result goes back to the input's device."""
    import cv2

    out = x.clone()
    for i in torch.nonzero(s > 0).flatten().tolist():
        quality = int(round(95 - 85 * float(s[i])))
        img = (x[i].clamp(0, 1) * 255).round().to(torch.uint8).permute(1, 2, 0).cpu().numpy()
        ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(img), [cv2.IMWRITE_JPEG_QUALITY, quality])
        dec = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED).reshape(img.shape)
        out[i] = torch.from_numpy(dec).permute(2, 0, 1).to(x.device, x.dtype) / 255
    return out


def _exact_at_zero(op: Op) -> Op:
    """Severity 0 returns the input bit for bit (float rounding aside, the formulas would too)."""
    def wrapped(x, s, g):
        return torch.where(_b(s.to(x.device)) > 0, op(x, s, g), x)

    wrapped.__name__ = op.__name__
    wrapped.__doc__ = op.__doc__
    return wrapped


IN_DISTRIBUTION: dict[str, Op] = {
    "autocontrast": autocontrast, "equalize": equalize, "posterize": posterize, "solarize": solarize,
    "sharpness": sharpness, "color": color, "contrast": contrast, "brightness": brightness,
}
OUT_OF_DISTRIBUTION: dict[str, Op] = {
    "exposure_gain": exposure_gain, "gamma": gamma, "colour_cast": colour_cast,
    "illumination_gradient": illumination_gradient, "vignetting": vignetting,
    "gaussian_noise": gaussian_noise, "shot_noise": shot_noise, "gaussian_blur": gaussian_blur,
    "motion_blur": motion_blur, "defocus_blur": defocus_blur, "jpeg": jpeg,
}
IN_DISTRIBUTION = {k: _exact_at_zero(v) for k, v in IN_DISTRIBUTION.items()}
OUT_OF_DISTRIBUTION = {k: _exact_at_zero(v) for k, v in OUT_OF_DISTRIBUTION.items()}
OPERATIONS: dict[str, Op] = {**IN_DISTRIBUTION, **OUT_OF_DISTRIBUTION}


# ---------------------------------------------------------------------------- Algorithm 1


@dataclass(frozen=True)
class AugFusionConfig:
    ops: tuple[str, ...] = tuple(OPERATIONS)
    k: int = 3  # chains, and the longest chain
    alpha: float = 1.0  # Dirichlet concentration of the chain weights, and Beta(alpha, alpha) for lam
    beta: float = 0.3  # below this xi the operations are applied sequentially (lam = 1)
    lam: float | None = None  # fixed blend; None draws lam ~ Beta(alpha, alpha) per image, as AugMix
    max_severity: float = 1.0  # each application draws its severity from U(0, max_severity)


class AugFusion:
    """Callable augmenter: `AugFusion(cfg)(x, generator)` with x (B, C, H, W) in [0, 1]."""

    def __init__(self, cfg: AugFusionConfig = AugFusionConfig()):
        unknown = [o for o in cfg.ops if o not in OPERATIONS]
        if unknown:
            raise ValueError(f"unknown operation(s) {unknown}; valid: {', '.join(OPERATIONS)}")
        if cfg.k < 1:
            raise ValueError(f"k must be >= 1, got {cfg.k}")
        self.cfg = cfg
        self.ops = [OPERATIONS[o] for o in cfg.ops]

    def _apply_random_ops(self, x: torch.Tensor, active: torch.Tensor, g: WindowDraws) -> torch.Tensor:
        """One randomly chosen operation, at a random severity, on each window where `active`
        (B,); x holds B * g.frames rows."""
        B = len(active)
        choice = torch.randint(0, len(self.ops), (B,), generator=g.generator)
        severity = _u(B * g.frames, g, "cpu") * self.cfg.max_severity
        active = active.cpu()
        if not bool(active.any()):
            return x
        out = x.clone()
        for j in torch.unique(choice[active]).tolist():
            rows = torch.nonzero(g.per_row((choice == j) & active)).flatten()
            idx = rows.to(x.device)
            out.index_copy_(0, idx, self.ops[j](x.index_select(0, idx), severity[rows].to(x.device), g))
        return out

    def sample_parameters(self, B: int, g: torch.Generator) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        xi = torch.rand(B, generator=g)
        # torch.distributions takes no generator, so Dirichlet and Beta are drawn through Gamma
        gam = torch._standard_gamma(torch.full((B, cfg.k), float(cfg.alpha)), generator=g)
        w = gam / gam.sum(1, keepdim=True)
        if cfg.lam is None:
            a = torch._standard_gamma(torch.full((B, 2), float(cfg.alpha)), generator=g)
            lam = a[:, 0] / a.sum(1)
        else:
            lam = torch.full((B,), float(cfg.lam))
        lam = torch.where(xi < cfg.beta, torch.ones_like(lam), lam)
        lengths = torch.randint(1, cfg.k + 1, (B, cfg.k), generator=g)
        return {"xi": xi, "w": w, "lam": lam, "lengths": lengths}

    def __call__(self, x: torch.Tensor, generator: torch.Generator, params: dict | None = None) -> torch.Tensor:
        """x: images (B, 3, H, W), or windows of frames (B, F, 3, H, W) that get one draw of
        the augmentation each (all their frames alike); returns x's shape."""
        if x.dim() == 5:
            B, F_ = x.shape[:2]
            return self._augment(x.reshape(B * F_, *x.shape[2:]), WindowDraws(generator, F_), params).view(x.shape)
        return self._augment(x, WindowDraws(generator, 1), params)

    def _augment(self, x: torch.Tensor, g: WindowDraws, params: dict | None) -> torch.Tensor:
        if x.dim() != 4 or x.shape[1] != 3:
            raise ValueError(f"expected (B, 3, H, W) images or (B, F, 3, H, W) windows, got {tuple(x.shape)}")
        cfg = self.cfg
        B = x.shape[0] // g.frames
        p = params or self.sample_parameters(B, g.generator)
        mixing = p["xi"] >= cfg.beta
        dev = x.device
        rows = lambda v: _b(g.per_row(v).to(dev, x.dtype))
        # sequential branch: k operations one after another on the image itself
        seq = x
        for _ in range(cfg.k):
            seq = self._apply_random_ops(seq, ~mixing, g)
        # mixing branch: k chains of L_i operations each, mixed with Dirichlet weights from zero
        mix = torch.zeros_like(x)
        for i in range(cfg.k):
            chain = x
            for step in range(cfg.k):
                chain = self._apply_random_ops(chain, mixing & (p["lengths"][:, i] > step), g)
            mix = mix + rows(p["w"][:, i]) * chain
        x_t = torch.where(rows(mixing) > 0, mix, seq)
        lam = rows(p["lam"])
        return (lam * x_t + (1 - lam) * x).clamp(0, 1)


class NoAugmentation:
    def __call__(self, x: torch.Tensor, generator: torch.Generator, params: dict | None = None) -> torch.Tensor:
        return x


def augmix() -> AugFusion:
    """Plain AugMix: in-distribution operations only, always mixed (beta = 0)."""
    return AugFusion(AugFusionConfig(ops=tuple(IN_DISTRIBUTION), beta=0.0))


def augfusion() -> AugFusion:
    return AugFusion(AugFusionConfig())
