"""`srg train`: one training loop for every variant.

    srg train --task pickbig --sim mujoco --variant full --preset cpu [--resume]

writes runs/<preset>/<sim>/<task>/<variant>/: `checkpoint.pt` (state dicts: model with its
normalisers, EMA, optimiser, scheduler, random-number states, step), `config.json` (the
resolved variant and preset, and provenance) and `train_log.csv` (step, loss, lr, samples/s).
Checkpoints are written to a temporary file and renamed. `--resume` restores everything,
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
from pathlib import Path

import numpy as np
import torch

from srg.perception import build_augmentation
from srg.perception.train import EMA, optimizer_step, save_checkpoint, warmup_cosine
from srg.policy.data import DemoWindows
from srg.policy.policy import DiffusionPolicy, config_for_variant
from srg.provenance import provenance, write_json_atomic

LOG_FIELDS = ["step", "loss", "lr", "samples_per_s"]


def run_dir(preset: str, sim: str, task: str, variant: str) -> Path:
    return Path("runs") / preset / sim / task / variant


def build_policy(variant, preset, n_prompts: int) -> DiffusionPolicy:
    p = preset.policy
    cfg = config_for_variant(
        variant,
        encoder={"image_size": (p.image_height, p.image_width), "backbone": p.backbone, "fpn_channels": p.fpn_channels, "d_model": p.d_model,
                 "transformer_layers": p.encoder_layers, "n_heads": p.n_heads, "n_prompts": n_prompts},
        head={"layers": p.head_layers, "n_heads": p.n_heads})
    return DiffusionPolicy(cfg)


def _rng_states(rng: np.random.Generator, gen: torch.Generator) -> dict:
    return {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state(), "augment": gen.get_state()}


def train_policy(task: str, sim: str, variant, preset, seed: int = 0, out: Path | None = None, resume: bool = False,
                 demo_dir: Path | None = None, progress: bool = True, stop_after: int | None = None) -> dict:
    """Train `variant` on the task's demos; `stop_after` ends the run early at that step (after
    writing a checkpoint), which is how the resume test interrupts it."""
    from tqdm import tqdm

    p = preset.policy
    out = Path(out or run_dir(preset.name, sim, task, variant.name))
    demo_dir = Path(demo_dir or Path("data") / preset.name / sim / task / "demos")
    rank, world = _distributed()
    # every process draws its own samples and noise; the gradients are averaged by DDP
    torch.manual_seed(seed + 1000 * rank)
    rng = np.random.default_rng([seed, rank])
    gen = torch.Generator().manual_seed(seed + 1 + 1000 * rank)
    data = DemoWindows(demo_dir, n_obs_steps=2, horizon=16, use_depth=variant.inputs.depth,
                       use_prompt=variant.inputs.grasp_prompt, image_size=(p.image_height, p.image_width))
    if variant.depth.train != "oracle" and variant.inputs.depth:
        raise NotImplementedError(f"depth.train = {variant.depth.train!r}: only the oracle teacher is wired in")
    policy = build_policy(variant, preset, n_prompts=len(data.prompts) + 1)
    policy.action_norm.fit(data.all_actions())
    policy.state_norm.fit(data.all_states())
    augment = build_augmentation(variant.augmentation.name)
    model = policy
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel

        model = DistributedDataParallel(policy)
    batch_size = max(1, p.batch // world)
    opt = torch.optim.AdamW(policy.parameters(), lr=p.lr, weight_decay=1e-6)
    sched = warmup_cosine(opt, p.warmup_steps, p.steps)
    ema = EMA(policy, p.ema_decay)
    step = 0
    ckpt = out / "checkpoint.pt"
    config = {"task": task, "sim": sim, "variant": dataclasses.asdict(variant), "preset": dataclasses.asdict(preset),
              "policy": policy.cfg.to_dict(), "prompts": data.prompts, "demos": str(demo_dir), "seed": seed,
              "world_size": world}
    if resume:
        if not ckpt.exists():
            raise FileNotFoundError(f"--resume: no checkpoint at {ckpt}")
        _check_same_run(out, config)
        state = torch.load(ckpt, map_location="cpu", weights_only=True)
        policy.load_state_dict(state["model"])
        ema.model.load_state_dict(state["ema"])
        ema.updates = state["ema_updates"]
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        rng.bit_generator.state = state["rng"]["numpy"]
        torch.set_rng_state(state["rng"]["torch"])
        gen.set_state(state["rng"]["augment"])
        step = state["step"]
    main = rank == 0  # only the first process writes
    out.mkdir(parents=True, exist_ok=True)
    if resume and step >= p.steps:  # already complete: `make table1` reruns are no-ops
        return {"task": task, "sim": sim, "variant": variant.name, "steps": step, "out": str(out),
                    "world_size": world, "final_loss": None, "checkpoint": str(ckpt), "up_to_date": True}
    if main:
        write_json_atomic(out / "config.json", {**config, "provenance": provenance(**config)})

    def save(at_step: int) -> None:
        if not main:
            return
        save_checkpoint(ckpt, {"model": policy.state_dict(), "ema": ema.model.state_dict(), "ema_updates": ema.updates,
                               "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                               "rng": _rng_states(rng, gen), "step": at_step})

    log_path = out / "train_log.csv" if main else Path(os.devnull)
    mode = "a" if resume and log_path.exists() and main else "w"
    if mode == "a":
        _drop_log_rows_from(log_path, step)  # a run killed between checkpoints logged steps it redoes now
    last = p.steps if stop_after is None else min(p.steps, stop_after)
    losses = []
    with open(log_path, mode, newline="") as f:
        log = csv.writer(f)
        if mode == "w":
            log.writerow(LOG_FIELDS)
        bar = tqdm(range(step, last), desc=f"train {variant.name}", disable=not (progress and main), unit="step",
                   initial=step, total=p.steps)
        for step in bar:
            t0 = time.perf_counter()
            rows = rng.integers(0, len(data), batch_size)
            batch = data.batch(rows)
            if variant.augmentation.name != "none":
                for cam in ("front_rgb", "wrist_rgb"):
                    batch[cam] = augment_windows(augment, batch[cam], variant.augmentation.prob, gen)
            model.train()
            with torch.autocast(device_type="cpu", dtype=torch.bfloat16, enabled=p.precision == "bf16"):
                loss, _ = model(batch)
            losses.append(optimizer_step(loss, policy, opt, sched, ema, variant.name, step))
            log.writerow([step, f"{losses[-1]:.5f}", f"{sched.get_last_lr()[0]:.3g}",
                          f"{batch_size * world / (time.perf_counter() - t0):.2f}"])
            f.flush()
            bar.set_postfix(loss=f"{np.mean(losses[-20:]):.4f}")
            if (step + 1) % p.checkpoint_every == 0 or step + 1 == last:
                save(step + 1)
    if world > 1:
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()
    return {"task": task, "sim": sim, "variant": variant.name, "steps": last, "out": str(out), "world_size": world,
            "final_loss": float(np.mean(losses[-20:])) if losses else None, "checkpoint": str(ckpt)}


def augment_windows(augment, frames: torch.Tensor, prob: float, gen: torch.Generator) -> torch.Tensor:
    """(B, To, 3, H, W) -> the same shape: each window is augmented with probability `prob`,
    all its To frames with one draw of the augmentation (the generator is rewound for each
    frame). In a rollout the exposure and the lighting do not change between two consecutive
    frames, and the policy reads the arm's motion from their difference; drawing per frame
    would teach it that consecutive frames differ at random."""
    B, To = frames.shape[:2]
    chosen = torch.rand(B, generator=gen) < prob
    if not bool(chosen.any()):
        return frames
    picked = frames[chosen]
    start = gen.get_state()
    augmented = []
    for k in range(To):
        gen.set_state(start)
        augmented.append(augment(picked[:, k], gen))
    out = frames.clone()
    out[chosen] = torch.stack(augmented, dim=1)
    return out


def _drop_log_rows_from(log_path: Path, step: int) -> None:
    """Keep the header and the rows of steps before `step` (atomically)."""
    with open(log_path, newline="") as f:
        rows = list(csv.reader(f))
    kept = [rows[0]] + [r for r in rows[1:] if len(r) == len(LOG_FIELDS) and r[0].isdigit() and int(r[0]) < step]
    if len(kept) == len(rows):
        return
    tmp = log_path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        csv.writer(f).writerows(kept)
    os.replace(tmp, log_path)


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
    do not make two runs differ."""
    variant, encoder = c["variant"], c["policy"]["encoder"]
    variant["augmentation"].setdefault("prob", 1.0)
    variant["inputs"].setdefault("wrist_depth", True)
    encoder.setdefault("depth_cameras", ["front", "wrist"])
    if variant["augmentation"]["name"] == "none":
        variant["augmentation"].pop("prob")
    if not variant["inputs"]["depth"]:
        variant["inputs"].pop("wrist_depth")
        encoder.pop("depth_cameras")
    return c


def _distributed() -> tuple[int, int]:
    """(rank, world size): one process, or the torchrun group (NCCL on GPUs, gloo on CPUs)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return dist.get_rank(), dist.get_world_size()


def load_policy(checkpoint: Path, use_ema: bool = True) -> DiffusionPolicy:
    """A trained policy from its run folder's checkpoint and config.json (no pickled objects
    beyond the state dicts and random states)."""
    import json

    from srg.policy.diffusion import HeadConfig
    from srg.policy.encoder import EncoderConfig
    from srg.policy.policy import PolicyConfig

    checkpoint = Path(checkpoint)
    cfg = json.loads((checkpoint.parent / "config.json").read_text())["policy"]
    enc = {**cfg["encoder"], "image_size": tuple(cfg["encoder"]["image_size"])}
    if "depth_cameras" in enc:
        enc["depth_cameras"] = tuple(enc["depth_cameras"])
    policy = DiffusionPolicy(PolicyConfig(EncoderConfig(**enc), HeadConfig(**cfg["head"])))
    state = torch.load(checkpoint, map_location="cpu", weights_only=True)
    policy.load_state_dict(state["ema"] if use_ema else state["model"])
    return policy.eval()


