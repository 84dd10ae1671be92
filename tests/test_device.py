"""The device choice: names resolve or fail with a clear error; the CPU path is the GPU's code."""

import pytest
import torch

from srg.device import DeviceError, forward_precision, resolve_device, rng_state, set_rng_state, to_device


def test_cpu_and_auto_resolve_here_and_a_missing_or_unknown_device_is_an_error():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == (torch.device("cuda", 0) if torch.cuda.is_available() else torch.device("cpu"))
    for bad in ("tpu", "gpu", "cuda:x"):
        with pytest.raises(DeviceError, match="--device takes"):
            resolve_device(bad)
    if not torch.cuda.is_available():
        with pytest.raises(DeviceError, match="no CUDA device"):
            resolve_device("cuda:0")


def test_batches_rng_and_precision_go_through_the_device_helpers_on_the_cpu():
    cpu = torch.device("cpu")
    batch = {"x": torch.ones(2), "prompt": "pick"}
    assert to_device(batch, cpu)["x"] is batch["x"]  # no copy on the CPU
    state = rng_state(cpu)
    a = torch.rand(3)
    set_rng_state(cpu, state)
    assert torch.equal(torch.rand(3), a)
    with forward_precision("bf16", cpu):
        assert (torch.ones(2, 2) @ torch.ones(2, 2)).dtype == torch.bfloat16
    with forward_precision("fp32", cpu):
        assert (torch.ones(2, 2) @ torch.ones(2, 2)).dtype == torch.float32
