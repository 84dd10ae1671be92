"""The training kit every loop here shares (the policy's and the perception models'): EMA
weights, the warm-up + cosine schedule, one guarded optimiser step, a clock for the phases of a
step, and checkpoints written atomically and loaded with the config saved beside them."""

from __future__ import annotations

import copy
import io
import math
import time
from collections import defaultdict
from contextlib import contextmanager, nullcontext
from pathlib import Path

import torch

import numpy as np

from srg.device import rng_state, set_rng_state, synchronize
from srg.files import atomic_open


class EMA:
    """Exponential moving average of the weights, with the usual warm-up of the decay
    ((1 + n) / (10 + n)) so that short runs are not dominated by the initial weights."""

    def __init__(self, model: torch.nn.Module, decay: float):
        self.decay = decay
        self.updates = 0
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        self.updates += 1
        decay = min(self.decay, (1 + self.updates) / (10 + self.updates))
        floats, copies = ([], []), ([], [])
        for e, p in zip(self.model.state_dict().values(), model.state_dict().values()):
            pair = floats if e.dtype.is_floating_point else copies
            pair[0].append(e)
            pair[1].append(p.detach())
        # e + (1 - decay) * (p - e) = e * decay + p * (1 - decay) per element, in one
        # multi-tensor kernel: one pass over the weights, where a multiply and an add read the
        # EMA's weights twice
        torch._foreach_lerp_(floats[0], floats[1], 1 - decay)
        for e, p in zip(*copies):
            e.copy_(p)


def untimed(phase: str):
    """The clock a training step runs under unless it is being profiled: nothing."""
    return nullcontext()


class PhaseClock:
    """Wall seconds of each named phase of a training step (data, augmentation, forward,
    backward, optimiser, ema), summed over the steps run under it; each phase is also a
    `record_function` range, so torch's profiler groups operators by phase. On a GPU each phase
    ends when the device has done its work (a GPU runs behind the Python that queues it)."""

    def __init__(self, device: torch.device | str = "cpu"):
        self.seconds: dict[str, float] = defaultdict(float)
        self.device = torch.device(device)

    @contextmanager
    def __call__(self, phase: str):
        t0 = time.perf_counter()
        with torch.profiler.record_function(phase):
            yield
        synchronize(self.device)
        self.seconds[phase] += time.perf_counter() - t0


def warmup_cosine(opt, warmup_steps: int, steps: int):
    """Linear warm-up, then cosine decay to zero at `steps`: the schedule of every loop here."""
    warmup = max(1, warmup_steps)
    return torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / warmup) * 0.5 * (1 + math.cos(math.pi * min(1.0, s / steps))))


def optimizer_step(loss: torch.Tensor, model: torch.nn.Module, opt, sched, ema: EMA, what: str, step: int,
                   clock=untimed) -> float:
    """One update, shared by every training loop: stop on a non-finite loss (naming the step),
    clip the gradient norm to 1, step the optimiser and the schedule, update the EMA."""
    if not torch.isfinite(loss):
        raise FloatingPointError(f"{what}: loss is {loss.item()} at step {step}")
    with clock("backward"):
        opt.zero_grad(set_to_none=True)
        loss.backward()
    with clock("optimiser"):
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
    with clock("ema"):
        ema.update(model)
    return loss.item()


def loop_state(model: torch.nn.Module, ema: EMA, opt, sched, rng: np.random.Generator, gen: torch.Generator,
               device: torch.device) -> dict:
    """What a training loop needs to continue exactly where it stopped: the weights, the EMA,
    the optimiser and schedule, and every random stream it draws from (the batches' `rng`, the
    augmentations' `gen`, torch's own on the CPU and the GPU)."""
    return {"model": model.state_dict(), "ema": ema.model.state_dict(), "ema_updates": ema.updates,
            "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
            "rng": {"numpy": rng.bit_generator.state, **rng_state(device), "augment": gen.get_state()}}


def restore_loop_state(state: dict, model: torch.nn.Module, ema: EMA, opt, sched, rng: np.random.Generator,
                       gen: torch.Generator, device: torch.device) -> None:
    """Put back what `loop_state` saved."""
    model.load_state_dict(state["model"])
    ema.model.load_state_dict(state["ema"])
    ema.updates = state["ema_updates"]
    opt.load_state_dict(state["optimizer"])
    sched.load_state_dict(state["scheduler"])
    rng.bit_generator.state = state["rng"]["numpy"]
    set_rng_state(device, state["rng"])
    gen.set_state(state["rng"]["augment"])


def deterministic(seed: int) -> dict:
    """Seed torch and make it refuse kernels without a deterministic implementation, so that a
    model trained again from the same commit, data and seed, on the same number of threads, is
    the same model; returns what a run's config records of it (the thread count included: a
    different count sums in another order)."""
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    # Deterministic mode also fills every new tensor with NaN, to expose reads of memory never
    # written; nothing here reads one (the tests train twice and compare), and on the CPU the
    # fills are a large share of a step (`srg bench train --profile`: aten::fill_)
    torch.utils.deterministic.fill_uninitialized_memory = False
    return {"deterministic_algorithms": True, "torch_threads": torch.get_num_threads()}


class CheckpointError(ValueError):
    """A checkpoint (or the config saved beside it) that cannot be read; the message names it."""


def read_state(path: Path, device: str = "cpu", mmap: bool = False) -> dict:
    """The state dicts in a checkpoint file; CheckpointError, naming the file, if it cannot be
    read (cut short by a kill, another format, not a checkpoint)."""
    path = Path(path)
    try:
        return torch.load(path, map_location=device, weights_only=True, mmap=mmap)
    except FileNotFoundError:
        raise
    except Exception as e:  # torch raises RuntimeError, EOFError, UnpicklingError, ... for a damaged file
        # torch's own message runs to several lines of advice about weights_only: its first line says what failed
        first = next((line.strip() for line in str(e).splitlines() if line.strip()), "no message")[:200]
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(e).__name__}: {first}); "
                              "train it again") from e


def read_config(path: Path) -> dict:
    """A JSON config saved beside a checkpoint; CheckpointError naming it if missing or damaged."""
    import json

    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"{path}: missing (a checkpoint's config is saved beside it); train it again") from None
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{path}: not readable JSON ({e}); train it again") from e


def load_checkpoint(path: Path, command: str, device: str = "cpu") -> tuple[dict, dict]:
    """A trained perception model's state dicts and the JSON config saved beside them; a
    missing checkpoint is an error that says which command trains it."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no {path.stem.replace('_', ' ')} at {path}; train it with `srg perception {command}`")
    return read_state(path, device), read_config(path.parent / f"{path.stem}.json")


def save_checkpoint(path: Path, state: dict) -> None:
    """Write `state` atomically. torch.save names the archive inside the file after the path it
    writes to, which here is a unique temporary: saved through a buffer, the same weights make
    the same bytes, so a model trained again from the same inputs has the same hash."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    with atomic_open(path, "wb") as f:
        f.write(buffer.getvalue())
