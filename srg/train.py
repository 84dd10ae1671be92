"""`srg train`: one training loop for every variant.

    srg train --task pickbig --sim mujoco --variant full --preset cpu [--resume]

writes the run folder (`Layout.policy_run`, runs/<preset>/<sim>/<task>/<variant>/; for a preset
that trains one policy over several tasks, `[policy] train_tasks`, the policy of all of them,
trained on all their demos, under runs/<preset>/<sim>/<task>+<task>+.../<variant>/):
`checkpoint.pt` (state dicts: model with its normalisers, EMA, optimiser, scheduler,
random-number states, step; and the policy's config and prompt vocabulary, so `load_policy`
needs nothing else), `progress.json` (the checkpointed step), `config.json` (the resolved
variant and preset, and provenance) and `train_log.csv` (step, loss, lr, samples/s).
Checkpoints are written to a temporary file and renamed. A folder that holds a run is continued
with `--resume` or started again with `--fresh`, never trained over silently, and one training
writes a folder at a time (a lock). `--resume` restores everything,
random states included, so a resumed single-process run ends where an uninterrupted one with
the same seed does. Under `torchrun --nproc_per_node=N -m srg train ...` each process takes
1/N of the batch, gradients are averaged by DistributedDataParallel (NCCL on GPUs, gloo on
CPUs) and the first process writes the log and checkpoints. A NaN loss stops the run with an
error naming the step. Variants that use AugFusion (or AugMix) get it on the RGB of a share
(`[augmentation] prob`) of each batch's windows, one draw per window (`augment_windows`).
"""

from __future__ import annotations

import csv
import dataclasses
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from srg.context import RunContext
from srg.data.demos import recording_digest
from srg.recordings import check_recording
from srg.files import atomic_open, naming, write_json_atomic
from srg.layout import tasks_key
from srg.perception import build_augmentation
from srg.policy.data import DemoWindows
from srg.policy.policy import DiffusionPolicy, config_for_variant
from srg.provenance import provenance
from srg.device import (ddp_device_ids, describe, distributed_backend, forward_precision, make_current,
                        precision_warning, resolve_device, resolve_precision, to_device)
from srg.training_kit import (EMA, CheckpointError, deterministic, loop_state, optimizer_step, read_config, read_state,
                          restore_loop_state, save_checkpoint, untimed, warmup_cosine)

LOG_FIELDS = ["step", "loss", "lr", "samples_per_s"]
PROGRESS_FILE = "progress.json"  # the step of the last checkpoint, readable without loading it


def build_policy(variant, preset, n_prompts: int) -> DiffusionPolicy:
    p = preset.policy
    cfg = config_for_variant(
        variant,
        encoder={"image_size": (p.image_height, p.image_width), "backbone": p.backbone,
                 "backbone_width": p.backbone_width, "fpn_channels": p.fpn_channels, "d_model": p.d_model,
                 "transformer_layers": p.encoder_layers, "n_heads": p.n_heads, "n_prompts": n_prompts},
        head={"layers": p.head_layers, "n_heads": p.n_heads})
    return DiffusionPolicy(cfg)


@dataclass
class PolicyTraining:
    """What one training run steps: the demo windows, the policy (wrapped in DDP under
    torchrun), its optimiser, schedule and EMA, all on `device`, and the random streams of
    sampling and augmentation. `srg train` and `srg bench` step it the same way (`step`): each
    batch goes to the device, AugFusion runs there (its draws come from the CPU generator `gen`,
    so a run draws the same augmentations on any device)."""

    variant: object
    preset: object
    data: DemoWindows
    policy: DiffusionPolicy
    model: torch.nn.Module
    augment: object
    opt: torch.optim.Optimizer
    sched: object
    ema: EMA
    rng: np.random.Generator
    gen: torch.Generator
    batch_size: int
    world: int
    determinism: dict  # what `srg.training_kit.deterministic` set: a run's config records it
    device: torch.device
    precision: str  # "fp32" or "bf16": the preset's, "auto" resolved for the device once

    def step(self, step: int, clock=untimed) -> float:
        """One optimiser step on a fresh batch; returns its loss. `clock` times its phases
        (`srg bench train --profile`)."""
        with clock("data"):
            batch = to_device(self.data.batch(self.rng.integers(0, len(self.data), self.batch_size),
                                              self.policy.adapter()), self.device)
        aug = self.variant.augmentation
        with clock("augmentation"):
            if aug.name != "none":
                for cam in ("front_rgb", "wrist_rgb"):
                    if cam in batch:
                        batch[cam] = augment_windows(self.augment, batch[cam], aug.prob, self.gen)
        self.model.train()
        with clock("forward"), forward_precision(self.precision, self.device):
            loss, _ = self.model(batch)
        return optimizer_step(loss, self.policy, self.opt, self.sched, self.ema, self.variant.name, step, clock)

    def state(self, at_step: int) -> dict:
        """The checkpoint: every state dict and random state, and what inference needs (the
        policy's config and its prompt vocabulary) so that `load_policy` needs nothing else."""
        return {**loop_state(self.policy, self.ema, self.opt, self.sched, self.rng, self.gen, self.device),
                "step": at_step,
                "policy_config": self.policy.cfg.to_dict(), "prompts": list(self.policy.prompts),
                "precision": self.policy.trained_precision}

    def restore(self, state: dict) -> int:
        restore_loop_state(state, self.policy, self.ema, self.opt, self.sched, self.rng, self.gen, self.device)
        return int(state["step"])


def setup_training(variant, preset, demo_dir: Path | list[Path], seed: int = 0, rank: int = 0, world: int = 1,
                   device: torch.device | str = "cpu", precision: str | None = None) -> PolicyTraining:
    """The training of `variant`, in `precision` ("fp32"/"bf16"; default: the preset's, "auto"
    resolved for the device)."""
    p = preset.policy
    device = resolve_device(device)
    precision = resolve_precision(precision or p.precision, device)
    # every process draws its own samples and noise; the gradients are averaged by DDP
    determinism = deterministic(seed + 1000 * rank)
    rng = np.random.default_rng([seed, rank])
    gen = torch.Generator().manual_seed(seed + 1 + 1000 * rank)
    data = DemoWindows(demo_dir, n_obs_steps=2, horizon=16, use_depth=bool(variant.reads.depth_stream),
                       use_prompt=variant.reads.grasp_prompt, image_size=(p.image_height, p.image_width))
    policy = build_policy(variant, preset, n_prompts=len(data.prompts) + 1)
    policy.prompts = tuple(data.prompts)
    policy.trained_precision = precision
    policy.action_norm.fit(data.all_actions())
    policy.state_norm.fit(data.all_states())
    policy.to(device)
    augment = build_augmentation(variant.augmentation.name)
    model = policy
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel

        model = DistributedDataParallel(policy, device_ids=ddp_device_ids(device))
    # fused: one kernel over all the tensors, several times faster on CPU than the per-tensor
    # loop (and on GPUs)
    opt = torch.optim.AdamW(policy.parameters(), lr=p.lr, weight_decay=1e-6, fused=True)
    sched = warmup_cosine(opt, p.warmup_steps, p.steps)
    ema = EMA(policy, p.ema_decay)
    return PolicyTraining(variant, preset, data, policy, model, augment, opt, sched, ema, rng, gen,
                          batch_size=max(1, p.batch // world), world=world, determinism=determinism, device=device,
                          precision=precision)


RUN_FILES = ("checkpoint.pt", PROGRESS_FILE, "config.json", "train_log.csv")


def lock_run(out: Path):
    """Hold the run folder for this process (released when the returned file is closed or the
    process ends); a second training into the same folder is an error."""
    import fcntl

    out.mkdir(parents=True, exist_ok=True)
    lock = open(out / ".training.lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise ValueError(f"another training is writing {out}; wait for it, or train into another --out") from None
    return lock


def train_policy(task: str, sim: str, variant, ctx: RunContext, seed: int = 0, out: Path | None = None,
                 resume: bool = False, demo_dir: Path | list[Path] | None = None, progress: bool = True,
                 stop_after: int | None = None, fresh: bool = False, allow_other_recording: bool = False) -> dict:
    """Train the model of `variant` that `task` is evaluated with, at the context's preset and on
    its device: on the task's demos, or on the demos of every task the preset trains one policy
    over (`Preset.training_tasks`).
    `stop_after` ends the run early at that step (after writing a checkpoint), which is how the
    resume test interrupts it. A folder that holds a run is continued with `resume` or started
    again with `fresh`, never overwritten silently. The demo recording it learns from
    (`recording_digest`) is recorded, and must be the one its first steps and its peers (the
    other models of its task and simulator) learnt from, unless `allow_other_recording`."""
    from tqdm import tqdm

    preset, layout = ctx.preset, ctx.layout
    p = preset.policy
    tasks = preset.training_tasks(task)
    out = Path(out or layout.policy_run(sim, tasks, variant.name, seed))
    if demo_dir is None:
        demo_dir = [layout.demos(sim, t) for t in tasks]
    demo_dirs = [Path(demo_dir)] if isinstance(demo_dir, (str, Path)) else [Path(d) for d in demo_dir]
    task = tasks_key(tasks)  # what the run is of: the task, or the tasks it serves
    device = resolve_device(ctx.device)
    make_current(device)
    rank, world = _distributed(device)
    ckpt = out / "checkpoint.pt"
    if resume and fresh:
        raise ValueError("--resume continues a run and --fresh starts it again: pass one")
    lock = lock_run(out) if rank == 0 else None  # held until the run returns
    if ckpt.exists() and not (resume or fresh):
        raise ValueError(f"{out} holds a run trained {trained_steps(out)} of {p.steps} steps; --resume continues it, "
                         "--fresh starts it again (its checkpoint and log are replaced)")
    if fresh and rank == 0:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
    # resolved once per run: a resumed run keeps the precision it started in, on any machine
    precision = _started_precision(out) if resume else None
    here = resolve_precision(p.precision, device)
    if precision and precision != here:
        warnings.warn(f"{out} trained its first steps in {precision}; it goes on in {precision}, though "
                      f"[policy] precision {p.precision!r} is {here} on this machine", RuntimeWarning, stacklevel=2)
    precision = precision or here
    if slow := precision_warning(precision, device):
        warnings.warn(slow, RuntimeWarning, stacklevel=2)
    recording = "+".join(recording_digest(d) for d in demo_dirs)
    peers = layout.task_runs(sim, task)
    check_recording(out, demo_dirs, recording, resume, peers if peers in out.parents else None, allow_other_recording)
    run = setup_training(variant, preset, demo_dirs, seed, rank, world, device, precision)
    step = 0
    demos = str(demo_dirs[0]) if len(demo_dirs) == 1 else [str(d) for d in demo_dirs]
    config = {"task": task, "sim": sim, "variant": dataclasses.asdict(variant), "preset": dataclasses.asdict(preset),
              "policy": run.policy.cfg.to_dict(), "prompts": run.data.prompts, "demos": demos, "seed": seed,
              "world_size": world, "precision": precision, "recording": recording, **run.determinism,
              **describe(device)}
    if resume:
        if not ckpt.exists():
            raise FileNotFoundError(f"--resume: no checkpoint at {ckpt}")
        _check_same_run(out, config)
        step = run.restore(read_state(ckpt))  # on the CPU: load_state_dict copies to the device
    main = rank == 0  # only the first process writes
    out.mkdir(parents=True, exist_ok=True)
    if resume and step >= p.steps:  # already complete: `make table1` reruns are no-ops
        if main:  # a kill between the last checkpoint and its progress file left the latter behind
            write_json_atomic(out / PROGRESS_FILE, {"step": step, "steps": p.steps})
        if lock:
            lock.close()
        return {"task": task, "sim": sim, "variant": variant.name, "steps": step, "out": str(out),
                    "world_size": world, "final_loss": None, "checkpoint": str(ckpt), "up_to_date": True}
    if main:
        segments = _segments(out, step, precision, resume)
        write_json_atomic(out / "config.json", {**config, "segments": segments, "provenance": provenance(**config)})

    def save(at_step: int) -> None:
        if main:
            save_checkpoint(ckpt, run.state(at_step))
            write_json_atomic(out / PROGRESS_FILE, {"step": at_step, "steps": p.steps})

    log_path = out / "train_log.csv" if main else Path(os.devnull)
    mode = "a" if resume and log_path.exists() and main else "w"
    if mode == "a":
        _drop_log_rows_from(log_path, step)  # a run killed between checkpoints logged steps it redoes now
    last = p.steps if stop_after is None else min(p.steps, stop_after)
    losses = []
    with naming(log_path), open(log_path, mode, newline="") as f:
        log = csv.writer(f)
        if mode == "w":
            log.writerow(LOG_FIELDS)
        bar = tqdm(range(step, last), desc=f"train {variant.name}", disable=not (progress and main), unit="step",
                   initial=step, total=p.steps)
        for step in bar:
            t0 = time.perf_counter()
            losses.append(run.step(step))
            log.writerow([step, f"{losses[-1]:.5f}", f"{run.sched.get_last_lr()[0]:.3g}",
                          f"{run.batch_size * world / (time.perf_counter() - t0):.2f}"])
            f.flush()
            bar.set_postfix(loss=f"{np.mean(losses[-20:]):.4f}")
            if (step + 1) % p.checkpoint_every == 0 or step + 1 == last:
                save(step + 1)
    if world > 1:
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()
    if lock:
        lock.close()
    return {"task": task, "sim": sim, "variant": variant.name, "steps": last, "out": str(out), "world_size": world,
            "final_loss": float(np.mean(losses[-20:])) if losses else None, "checkpoint": str(ckpt)}


def logged_steps(run_dir: Path) -> int:
    """How many steps the run in `run_dir` has logged in its train_log.csv so far (0 without
    one): finer than `trained_steps`, for a running training's progress."""
    import csv

    log = Path(run_dir) / "train_log.csv"
    if not log.exists():
        return 0
    with open(log, newline="") as f:
        rows = list(csv.reader(f))
    return int(rows[-1][0]) + 1 if len(rows) > 1 and rows[-1] and rows[-1][0].isdigit() else 0


def trained_steps(run_dir: Path) -> int:
    """How many steps the run in `run_dir` has checkpointed (0 without a checkpoint)."""
    import json

    run_dir = Path(run_dir)
    if not (run_dir / "checkpoint.pt").exists():
        return 0
    progress = run_dir / PROGRESS_FILE
    if progress.exists():
        return int(json.loads(progress.read_text())["step"])
    return int(read_state(run_dir / "checkpoint.pt", mmap=True)["step"])


def _segments(out: Path, step: int, precision: str, resume: bool) -> list[dict]:
    """The machines a run has trained on: one entry per start or resume (its first step, the CPU
    kind, the machine, the precision, the commit). A resume on another CPU kind is warned of, so
    that no step time is read as the first machine's without saying so."""
    import json

    from srg.device import cpu_kind
    from srg.provenance import git_commit, machine

    before = []
    if resume and (out / "config.json").exists():
        before = [s for s in json.loads((out / "config.json").read_text()).get("segments", []) if s["from_step"] < step]
    now = {"from_step": step, "cpu": cpu_kind(), "machine": machine(), "precision": precision,
           "git_commit": git_commit()}
    if before and before[-1]["cpu"] != now["cpu"]:
        warnings.warn(f"{out}: resumed at step {step} on another CPU kind ({now['cpu']}) than its steps "
                      f"{before[-1]['from_step']}.. ran on ({before[-1]['cpu']}); its config.json records both",
                      RuntimeWarning, stacklevel=3)
    return before + [now]


def _started_precision(run_dir: Path) -> str | None:
    """The precision the run in `run_dir` trains in (its config's; None for a run of none yet)."""
    import json

    config = Path(run_dir) / "config.json"
    if not (Path(run_dir) / "checkpoint.pt").exists() or not config.exists():
        return None
    saved = json.loads(config.read_text())
    return saved.get("precision") or saved["preset"]["policy"]["precision"]


# A run's steps differ by ~3x at most (a neighbour, host steal); a step logged over this many
# times the median was stopped, not computing (SIGSTOP while a sweep had the cores, a suspended
# machine: pauses of 180-1800x were seen).
PAUSED = 20


def training_seconds(step_seconds: list[float]) -> float:
    """The steps' time with each paused step (over PAUSED times the median) counted as a median one."""
    import statistics

    median = statistics.median(step_seconds)
    return sum(median if s > PAUSED * median else s for s in step_seconds)


def logged_training(run_dir: Path) -> dict | None:
    """What a run's training cost, from its train_log.csv: the steps logged and their seconds
    (batch / samples per second each, a resumed run's redone steps dropped by the log itself,
    paused steps as median ones); None without a log."""
    import json

    log, config = Path(run_dir) / "train_log.csv", Path(run_dir) / "config.json"
    if not log.exists() or not config.exists():
        return None
    batch = json.loads(config.read_text())["preset"]["policy"]["batch"]  # the batch it trained with
    with open(log, newline="") as f:
        steps = [batch / float(r["samples_per_s"]) for r in csv.DictReader(f)]
    return {"steps": len(steps), "seconds": training_seconds(steps) if steps else 0.0}


def augment_windows(augment, frames: torch.Tensor, prob: float, gen: torch.Generator) -> torch.Tensor:
    """(B, To, 3, H, W) -> the same shape: each window is augmented with probability `prob`,
    all its To frames with one draw of the augmentation (AugFusion on windows). In a rollout
    the exposure and the lighting do not change between two consecutive frames, and the policy
    reads the arm's motion from their difference; drawing per frame would teach it that
    consecutive frames differ at random."""
    chosen = torch.rand(frames.shape[0], generator=gen) < prob
    if not bool(chosen.any()):
        return frames
    out = frames.clone()
    out[chosen] = augment(frames[chosen], gen)
    return out


def _drop_log_rows_from(log_path: Path, step: int) -> None:
    """Keep the header and the rows of steps before `step` (atomically)."""
    with open(log_path, newline="") as f:
        rows = list(csv.reader(f))
    kept = [rows[0]] + [r for r in rows[1:] if len(r) == len(LOG_FIELDS) and r[0].isdigit() and int(r[0]) < step]
    if len(kept) == len(rows):
        return
    with atomic_open(log_path, newline="") as f:
        csv.writer(f).writerows(kept)


RUN_IDENTITY = ("task", "sim", "variant", "policy", "seed")  # what makes two runs the same model


def _check_same_run(out: Path, config: dict) -> None:
    """--resume continues only the run it was started as: same task, sim, variant, policy
    config, seed, and preset policy section."""
    path = out / "config.json"
    if not path.exists():
        return
    import json

    saved = json.loads(path.read_text())
    norm = lambda c: _run_identity(json.loads(json.dumps({k: c.get(k) for k in RUN_IDENTITY}
                                                         | {"schedule": c["preset"]["policy"]})))
    if norm(saved) != norm(config):
        diff = sorted(k for k, v in norm(config).items() if norm(saved).get(k) != v)
        raise ValueError(f"--resume: {out} holds a run with different {', '.join(diff)}; delete the folder to "
                         "retrain, or train into another --out")


def _run_identity(c: dict) -> dict:
    """A run's identity with the fields that change nothing left out, so that a run saved
    before a field existed still resumes: a run written before `augmentation.prob` augmented
    every window (1.0), one written before `depth_cameras` read both cameras' depth; and an
    augmentation probability without an augmentation, or depth cameras without a depth stream,
    do not make two runs differ. How many trainings a preset makes of each model
    (`train_seeds`, `train_seeds_of`) is not part of one training; a run written before the
    backbone had a width is of width 1.0."""
    variant, encoder = c["variant"], c["policy"]["encoder"]
    # a resumed run keeps the precision it started in (`_started_precision`), whatever "auto" is here
    for key in ("train_seeds", "train_seeds_of", "precision"):
        c["schedule"].pop(key, None)
    c["schedule"].setdefault("backbone_width", 1.0)
    encoder.setdefault("backbone_width", 1.0)
    variant["augmentation"].setdefault("prob", 1.0)
    variant["inputs"].setdefault("wrist_depth", True)
    encoder.setdefault("depth_cameras", ["front", "wrist"])
    if variant["augmentation"]["name"] == "none":
        variant["augmentation"].pop("prob")
    if not variant["inputs"]["depth"]:
        variant["inputs"].pop("wrist_depth")
        encoder.pop("depth_cameras")
    return c


def _distributed(device: torch.device) -> tuple[int, int]:
    """(rank, world size): one process, or the torchrun group (NCCL on GPUs, gloo on CPUs)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group(distributed_backend(device))
    return dist.get_rank(), dist.get_world_size()


def load_policy(checkpoint: Path, use_ema: bool = True, device: torch.device | str = "cpu") -> DiffusionPolicy:
    """A trained policy, ready for `freeze_for_inference`, from its checkpoint alone: the
    weights (EMA by default) with their normalisers, the policy's config and its prompt
    vocabulary (`policy.prompts`, `policy.adapter()`) and the precision it trained in
    (`policy.trained_precision`). Checkpoints written before they carried the last three read
    them from the config.json beside them."""
    from srg.policy.diffusion import HeadConfig
    from srg.policy.encoder import EncoderConfig
    from srg.policy.policy import PolicyConfig

    checkpoint = Path(checkpoint)
    device = resolve_device(device)
    state = read_state(checkpoint)  # on the CPU, wherever it was saved
    if not {"policy_config", "prompts", "precision"} <= state.keys():
        saved = read_config(checkpoint.parent / "config.json")
        state = {"policy_config": saved["policy"], "prompts": saved["prompts"],
                 "precision": saved["preset"]["policy"]["precision"], **state}
    cfg, prompts, precision = state["policy_config"], state["prompts"], state["precision"]
    try:
        enc = {**cfg["encoder"], "image_size": tuple(cfg["encoder"]["image_size"])}
        if "depth_cameras" in enc:
            enc["depth_cameras"] = tuple(enc["depth_cameras"])
        policy = DiffusionPolicy(PolicyConfig(EncoderConfig(**enc), HeadConfig(**cfg["head"])))
        policy.load_state_dict(state["ema"] if use_ema else state["model"])
    except (KeyError, TypeError, RuntimeError) as e:
        raise CheckpointError(f"{checkpoint}: its weights do not fit the policy its config describes "
                              f"({type(e).__name__}: {str(e)[:300]}); train it again") from e
    policy.prompts = tuple(prompts)
    policy.trained_precision = precision
    return policy.to(device).eval()
