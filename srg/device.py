"""Where the networks run: one device choice for every command that runs one (`--device
auto|cpu|cuda[:N]`), and everything that differs between a CPU and a GPU run, so that the
training loop, the sweep and the perception models run the same code on both.

- `resolve_device("auto")`: the CUDA device when there is one (under torchrun, the process's
  `LOCAL_RANK`), else the CPU; a CUDA device asked for where none is is an error.
  `worker_devices`: what a sweep's workers spread over.
- `to_device(batch, device)`: a batch of host tensors onto the device (pinned, non-blocking to a
  GPU).
- `resolve_precision(precision, device)`: "auto" made "bf16" where the device runs bfloat16
  natively (a CUDA device with it, a CPU with AMX or AVX512-BF16) and "fp32" elsewhere, once per
  run; `inference_precision(trained, device)`: what a rollout's convolutions run in.
- `forward_precision(precision, device)`: autocast for the device's type;
  `precision_warning(precision, device)`: what to tell whoever trains in bfloat16 on a CPU that
  has no bfloat16 hardware.
- `distributed_backend(device)`, `ddp_device_ids(device)`, `make_current(device)`: NCCL on GPUs,
  gloo on CPUs.
- `rng_state(device)` / `set_rng_state(device, state)`: the device's random streams, for a
  checkpoint that resumes exactly.
"""

from __future__ import annotations

import os
from contextlib import contextmanager, nullcontext

import torch

class DeviceError(ValueError):
    """A device that does not exist here, or a name that is not one."""


def resolve_device(name: str | torch.device = "auto") -> torch.device:
    if isinstance(name, torch.device):
        name = str(name)
    name = (name or "auto").strip().lower()
    if name == "auto":
        if not torch.cuda.is_available():
            return torch.device("cpu")
        name = f"cuda:{int(os.environ.get('LOCAL_RANK', '0')) % torch.cuda.device_count()}"
    try:
        device = torch.device(name)
    except RuntimeError:
        raise DeviceError(f"--device takes auto, cpu, cuda or cuda:N, got {name!r}") from None
    if device.type == "cpu":
        return torch.device("cpu")
    if device.type != "cuda":
        raise DeviceError(f"--device takes auto, cpu, cuda or cuda:N, got {name!r}")
    if not torch.cuda.is_available():
        raise DeviceError(f"--device {name}: this machine has no CUDA device (torch {torch.__version__}, "
                          f"CUDA build {torch.version.cuda or 'none'}); use --device cpu or auto")
    index = device.index if device.index is not None else int(os.environ.get("LOCAL_RANK", "0"))
    if index >= torch.cuda.device_count():
        raise DeviceError(f"--device {name}: there are {torch.cuda.device_count()} CUDA device(s), 0.."
                          f"{torch.cuda.device_count() - 1}")
    return torch.device("cuda", index)


def worker_devices(name: str = "auto") -> list[torch.device]:
    """The devices a pool of sweep workers spreads over: every visible GPU for auto and cuda, the
    one named for cuda:N, the CPU for cpu (or auto without a GPU)."""
    name = (name or "auto").strip().lower()
    if name in ("auto", "cuda") and torch.cuda.is_available():
        return [torch.device("cuda", i) for i in range(torch.cuda.device_count())]
    return [resolve_device(name)]


def describe(device: torch.device) -> dict:
    """What a run's config and provenance record of its device."""
    out = {"device": str(device)}
    if device.type == "cuda":
        props = torch.cuda.get_device_properties(device)
        out.update(device_name=props.name, device_memory_gib=round(props.total_memory / 2 ** 30, 1),
                   cuda=torch.version.cuda)
    return out


def to_device(batch: dict, device: torch.device) -> dict:
    """The batch's tensors on `device`; host tensors go to a GPU through pinned memory without
    blocking (the copy overlaps the work queued before it). On the CPU, the tensors themselves."""
    if device.type == "cpu":
        return batch
    move = lambda v: v if v.device == device else v.pin_memory().to(device, non_blocking=True)
    return {k: move(v) if torch.is_tensor(v) else v for k, v in batch.items()}


def native_bf16() -> bool:
    """Whether this CPU computes bfloat16 in hardware (AMX or AVX512-BF16), as the cpu preset's
    bfloat16 training assumes."""
    caps = torch.cpu.get_capabilities()
    return bool(caps.get("amx_bf16") or caps.get("avx512_bf16"))


PRECISIONS = ("auto", "fp32", "bf16")  # what a preset or --precision may ask for
RESOLVED_PRECISIONS = ("fp32", "bf16")  # what a run trains and runs in


def runs_bf16_natively(device: torch.device | str = "cpu") -> bool:
    """Whether `device` computes bfloat16 in hardware: a CUDA device that supports it, or a CPU
    with AMX or AVX512-BF16. Elsewhere bfloat16 is emulated, many times slower than float32."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported(including_emulation=False)
    return native_bf16()


def usable_cores() -> int:
    """The cores this process may run on (its affinity where the OS says, else the machine's)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def cpu_kind() -> dict:
    """What a timing or a training depends on of this CPU: its name, the vector unit torch
    dispatches to, and whether it computes bfloat16 natively."""
    caps = torch.cpu.get_capabilities()
    return {"cpu_name": caps.get("cpu_name") or "unknown", "capability": torch.backends.cpu.get_cpu_capability(),
            "native_bf16": native_bf16(), "cores": usable_cores()}


def check_precision(precision: str, where: str = "precision") -> str:
    if precision not in PRECISIONS:
        raise ValueError(f"{where} must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    return precision


def resolve_precision(precision: str, device: torch.device | str = "cpu") -> str:
    """The precision a run on `device` trains in: "auto" is bfloat16 where the device runs it
    natively and float32 elsewhere (on a CPU without bfloat16 hardware, emulated bfloat16 is
    slower than float32: `srg bench train --precision` measures both); "fp32" and "bf16" are
    taken as asked."""
    check_precision(precision)
    if precision != "auto":
        return precision
    return "bf16" if runs_bf16_natively(device) else "fp32"


def inference_precision(trained: str, device: torch.device | str = "cpu") -> str:
    """What a rollout runs a policy's convolutions in: the precision it trained in where the device
    runs that natively, float32 where it would be emulated (a bfloat16-trained policy on a CPU
    without bfloat16 hardware: its rows stay within the intervals of the bfloat16 ones,
    results/checks/inference_precision/)."""
    return trained if trained == "fp32" or runs_bf16_natively(device) else "fp32"


def precision_warning(precision: str, device: torch.device | str = "cpu") -> str | None:
    """None, or why training in `precision` on `device` will be far slower than the preset
    expects: without bfloat16 hardware, oneDNN emulates bfloat16 autocast, many times slower
    than float32 (how much depends on the vector unit: `srg bench train --precision` measures
    it on the machine at hand)."""
    if precision != "bf16" or torch.device(device).type != "cpu" or native_bf16():
        return None  # "auto" never picks emulated bfloat16
    caps = torch.cpu.get_capabilities()
    name = caps.get("cpu_name") or "this CPU"
    return (f"bfloat16 training on {name}, which has no AMX or AVX512-BF16: its bfloat16 is emulated, many times "
            "slower than float32; train on a CPU with AMX or AVX512-BF16 or a GPU (--device cuda), or with a preset "
            "whose [policy] precision is \"auto\" or \"fp32\" (`srg bench train --precision fp32` and `--precision bf16` time "
            "both here)")


@contextmanager
def forward_precision(precision: str, device: torch.device | str = "cpu"):
    """A training forward pass's precision: bfloat16 autocast for "bf16" on the device's type,
    float32 otherwise. On the CPU under bfloat16, attention takes the math kernel: the CPU
    flash-attention kernel in bfloat16 is several times slower at the policy's sequence lengths
    (16 tokens), where its backward led the non-convolution operators of `srg bench train
    --profile`. On a GPU the default kernels stay."""
    if precision != "bf16":
        yield
        return
    from torch.nn.attention import SDPBackend, sdpa_kernel

    device_type = torch.device(device).type
    attention = sdpa_kernel(SDPBackend.MATH) if device_type == "cpu" else nullcontext()
    with torch.autocast(device_type=device_type, dtype=torch.bfloat16), attention:
        yield


def make_current(device: torch.device) -> None:
    """Make `device` this process's current GPU (NCCL's collectives, a barrier included, run on the
    current one); nothing on the CPU."""
    if device.type == "cuda":
        torch.cuda.set_device(device)


def distributed_backend(device: torch.device) -> str:
    return "nccl" if device.type == "cuda" else "gloo"


def ddp_device_ids(device: torch.device) -> list[int] | None:
    return [device.index] if device.type == "cuda" else None


def rng_state(device: torch.device) -> dict:
    """The random streams a training step draws from: the CPU's, and the GPU's when it runs there."""
    state = {"torch": torch.get_rng_state()}
    if device.type == "cuda":
        state["cuda"] = torch.cuda.get_rng_state(device)
    return state


def set_rng_state(device: torch.device, state: dict) -> None:
    torch.set_rng_state(state["torch"])
    if device.type == "cuda" and "cuda" in state:  # a checkpoint saved on the CPU resumes on a GPU too
        torch.cuda.set_rng_state(state["cuda"], device)


def peak_memory_gib(device: torch.device) -> float | None:
    """The most memory the device's tensors have held (None on the CPU, which has no such count)."""
    if device.type != "cuda":
        return None
    return round(torch.cuda.max_memory_allocated(device) / 2 ** 30, 2)


def synchronize(device: torch.device) -> None:
    """Wait for the device's queued work (a GPU runs asynchronously): before reading a clock."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
