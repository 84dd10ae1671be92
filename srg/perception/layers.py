"""Building blocks shared by the perception networks (the depth student, the grasp detector)."""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


def conv_block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    """Two 3x3 convolutions with GroupNorm (batch-size independent, EMA-friendly) and ReLU."""
    groups = max(1, cout // 8)
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.GroupNorm(groups, cout), nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, 1, 1, bias=False), nn.GroupNorm(groups, cout), nn.ReLU(inplace=True),
    )


def unet_features(encoders: nn.ModuleList, decoders: nn.ModuleList, x: torch.Tensor) -> torch.Tensor:
    """Run the encoder stages, then each decoder stage on the upsampled features concatenated
    with the matching encoder stage's (a U-Net); returns the last decoder stage's features.
    In channels-last layout (`channels_last`)."""
    x = x.contiguous(memory_format=torch.channels_last)
    skips = []
    for enc in encoders:
        x = enc(x)
        skips.append(x)
    x = skips.pop()
    for dec in decoders:
        skip = skips.pop()
        x = dec(torch.cat([F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False), skip], 1))
    return x


def channels_last(net: nn.Module) -> nn.Module:
    """The network's convolution weights in channels-last layout, the one oneDNN's CPU kernels
    run fastest here (`srg bench perception`: the depth student's training step 352 ms against
    386 in the default layout), with the same arithmetic. Weights loaded later keep the layout."""
    return net.to(memory_format=torch.channels_last)
