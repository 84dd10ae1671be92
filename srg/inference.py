"""Frozen graphs for inference at a batch of one, where PyTorch's per-operator Python dispatch,
not arithmetic, is much of the cost (`srg bench policy`): the policy's denoiser and encoder
streams, the depth student, the grasp detector."""

from __future__ import annotations

import warnings
from typing import Callable

import torch
import torch.nn as nn


class FrozenGraphs(dict):
    """Modules traced into frozen TorchScript graphs, one per name and input signature (shapes,
    dtypes, devices, autocast), traced on first use with the module's weights as they are then:
    drop the cache (`clear`) when the weights change. `prepare` turns the module into the one to
    trace (a copy in another layout or dtype, say); by default the module itself, in eval mode.
    The graphs compute what the module does (tested per user)."""

    def __init__(self, prepare: Callable[[nn.Module], nn.Module] | None = None):
        super().__init__()
        self.prepare = prepare or (lambda module: module.eval())

    def run(self, name: str, module: nn.Module, *inputs: torch.Tensor):
        key = (name, *((tuple(x.shape), x.dtype, x.device) for x in inputs),
               torch.is_autocast_enabled(inputs[0].device.type))
        if key not in self:
            # TorchScript is deprecated in favour of torch.compile, which on CPU needs a C++
            # toolchain and compiles for tens of seconds in every evaluation worker; tracing
            # takes ~0.3 s. Silenced: the tracer's notes on shape-dependent Python code (the
            # shapes are the key) and the deprecation notice.
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                warnings.simplefilter("ignore", FutureWarning)
                self[key] = torch.jit.freeze(torch.jit.trace(self.prepare(module), inputs, check_trace=False))
        return self[key](*inputs)
