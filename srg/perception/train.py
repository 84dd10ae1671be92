"""Training of the perception models (depth student, grasp detector) on recorded demos.

Both train on the demos' nominal frames: every training image goes through the camera sensor
model at the nominal 100 ms (its noise) and, with probability `augment_prob`, through
AugFusion's photometric operations, as the paper fine-tunes its detector on annotated demo
frames and takes its depth model from a foundation model; the exposures the sweep tests are
never seen in training. The preset's `[perception] training_images = "exposure_sweep"` keeps
the first regime for an ablation: the sensor model at a random exposure, log-uniform over
8-190 ms, which is the very range the sweep tests (so a front end trained that way has seen
the test conditions, and DP, which has no front end, has not). Checkpoints are state dicts (model and its
EMA) written to a temporary file and renamed, next to a JSON of the resolved config and its
provenance; `train_log.csv` gets a row every `log_every` steps, flushed. Every RESUME_EVERY
steps the whole training state (weights, EMA, optimiser, schedule, random streams, losses) goes
to `<name>.resume.pt`: a killed training started again with the same config continues from
there and ends with the weights an uninterrupted one ends with; the file goes once the model
is written.
"""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from srg.camera import expose
from srg.device import describe, forward_precision, resolve_device, to_device
from srg.exposures import NOMINAL_EXPOSURE_MS
from srg.files import write_json_atomic
from srg.perception.augfusion import augfusion
from srg.perception.frames import CAMERAS, FrameSet
from srg.provenance import provenance
from srg.training_kit import (EMA, CheckpointError, deterministic, loop_state, optimizer_step, read_state,
                          restore_loop_state, save_checkpoint, untimed, warmup_cosine)

EXPOSURE_RANGE_MS = (8.0, 190.0)  # the "exposure_sweep" regime's
TRAINING_IMAGES = ("nominal", "exposure_sweep")
RESUME_EVERY = 250  # steps between the states a killed training continues from (~1 min on the cpu preset)


def training_exposures(regime: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """The exposure each of `n` training images goes through the sensor model at."""
    if regime == "nominal":
        return np.full(n, NOMINAL_EXPOSURE_MS)
    if regime == "exposure_sweep":
        lo, hi = np.log(EXPOSURE_RANGE_MS)
        return np.exp(rng.uniform(lo, hi, n))
    raise ValueError(f"training_images must be one of {', '.join(TRAINING_IMAGES)}, got {regime!r}")


def exposed_batch(frames: FrameSet, idx: np.ndarray, rng: np.random.Generator, exposures_ms=None,
                  regime: str = "exposure_sweep") -> torch.Tensor:
    """RGB of frames `idx` through the camera model, (B, 3, H, W) float in [0, 1], at the given
    exposures (one per frame, or one for all), else at the training regime's."""
    if exposures_ms is None:
        exposures_ms = training_exposures(regime, len(idx), rng)
    exposures_ms = np.broadcast_to(np.asarray(exposures_ms, dtype=float), (len(idx),))
    out = np.empty((len(idx), *frames.rgb.shape[1:]), np.uint8)
    for j, (i, t) in enumerate(zip(idx, exposures_ms)):
        # the frames hold their nominal window's motion already; a longer or shorter exposure
        # changes the wrist's streak by the difference (the first regime's approximation)
        wrist = frames.camera[i] == CAMERAS.index("wrist") and abs(t - NOMINAL_EXPOSURE_MS) > 1e-6
        motion = tuple(frames.motion_px[i] * (t - NOMINAL_EXPOSURE_MS) / t) if wrist and t > NOMINAL_EXPOSURE_MS else None
        out[j] = expose(frames.rgb[i], float(t), rng, motion_px=motion)
    return torch.from_numpy(out).permute(0, 3, 1, 2).float().div_(255)


def fit(model: torch.nn.Module, loss_fn: Callable[..., torch.Tensor], *,
        steps: int, lr: float, out_dir: Path, name: str, config: dict, seed: int, log_every: int = 25,
        ema_decay: float = 0.995, progress: bool = True, clock=untimed, resume_every: int | None = None) -> dict:
    """The perception models' training loop: AdamW, cosine schedule with warm-up, EMA weights,
    gradient clipping, a NaN guard, a progress bar, a CSV log, an atomic checkpoint, and a
    resume state every `resume_every` (RESUME_EVERY) steps that a killed run with the same config continues
    from. `loss_fn(rng, gen, clock)` draws a batch and returns its loss; `clock` times the
    phases of every step (`srg bench perception`)."""
    from tqdm import tqdm

    config = {**config, **deterministic(seed)}
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    device = next(model.parameters()).device
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # fused: one kernel over all the tensors, several times faster on CPU than the per-tensor loop
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4, fused=True)
    sched = warmup_cosine(opt, steps // 20, steps)
    ema = EMA(model, ema_decay)
    resume_path = out_dir / f"{name}.resume.pt"
    resume_every = resume_every or RESUME_EVERY
    start, seconds_before, losses = 0, 0.0, []
    state = _resume_state(resume_path, config)
    if state is not None:
        restore_loop_state(state, model, ema, opt, sched, rng, gen, device)
        start, seconds_before, losses = int(state["step"]), float(state["seconds"]), list(state["losses"])
    write_json_atomic(out_dir / f"{name}.json", {**config, "provenance": provenance(**config, seed=seed)})
    log_path = out_dir / f"{name}_train_log.csv"
    kept = _log_rows_before(log_path, start) if start else []
    t0 = time.perf_counter() - seconds_before
    with open(log_path, "w", newline="") as f:
        log = csv.writer(f)
        log.writerow(["step", "loss", "lr", "seconds"])
        log.writerows(kept)
        bar = tqdm(range(start, steps), desc=f"train {name}", disable=not progress, unit="step", initial=start,
                   total=steps)
        for step in bar:
            model.train()
            losses.append(optimizer_step(loss_fn(rng, gen, clock), model, opt, sched, ema, name, step, clock))
            if step % log_every == 0 or step == steps - 1:
                recent = float(np.mean(losses[-log_every:]))
                log.writerow([step, f"{recent:.5f}", f"{sched.get_last_lr()[0]:.3g}", f"{time.perf_counter() - t0:.1f}"])
                f.flush()
                bar.set_postfix(loss=f"{recent:.4f}")
            if (step + 1) % resume_every == 0 and step + 1 < steps:
                save_checkpoint(resume_path, {
                    "config": config, "step": step + 1, "seconds": time.perf_counter() - t0, "losses": losses,
                    **loop_state(model, ema, opt, sched, rng, gen, device)})
    save_checkpoint(out_dir / f"{name}.pt", {"model": model.state_dict(), "ema": ema.model.state_dict()})
    resume_path.unlink(missing_ok=True)
    return {"name": name, "steps": steps, "resumed_from_step": start,
            "first_loss": float(np.mean(losses[:log_every])), "final_loss": float(np.mean(losses[-log_every:])),
            "wall_seconds": round(time.perf_counter() - t0, 1), "checkpoint": str(out_dir / f"{name}.pt")}


def _resume_state(path: Path, config: dict) -> dict | None:
    """The state a killed training left, if it was the same training (same config); a damaged
    one, or one of another config, is set aside and the training starts over."""
    if not path.exists():
        return None
    try:
        state = read_state(path)
    except CheckpointError as e:
        print(f"{e}; starting over", file=sys.stderr)
        return None
    if state.get("config") != config:
        diff = sorted(k for k in set(config) | set(state.get("config", {}))
                      if config.get(k) != state.get("config", {}).get(k))
        print(f"{path}: a resume state of another training (differs in {', '.join(diff)}); starting over",
              file=sys.stderr)
        return None
    return state


def _log_rows_before(path: Path, step: int) -> list[list[str]]:
    """The log's rows of the steps before `step` (those a resumed run does not redo)."""
    if not path.exists():
        return []
    with open(path, newline="") as f:
        rows = list(csv.reader(f))[1:]
    return [r for r in rows if r and r[0].isdigit() and int(r[0]) < step]


def augment(x: torch.Tensor, prob: float, rng: np.random.Generator, gen: torch.Generator) -> torch.Tensor:
    """AugFusion on a random `prob` share of the batch (the rest keeps the sensor model alone)."""
    pick = torch.from_numpy(rng.random(len(x)) < prob)
    if pick.any():
        x = x.clone()
        x[pick] = _AUGFUSION(x[pick], gen)
    return x


_AUGFUSION = augfusion()


OBJECT_WEIGHT = 10.0  # the grasp prompt reads depth on the objects: weight their pixels up


def object_weights(frames: FrameSet, idx: np.ndarray) -> torch.Tensor:
    """Per-pixel loss weights: OBJECT_WEIGHT inside each visible object's grasp box (grown to
    twice its size, to cover the object around the grasp), 1 elsewhere. Only the table plane
    would otherwise dominate the loss, and the student would flatten the blocks into it."""
    from srg.data.labels import box_pixel_mask

    H, W = frames.depth.shape[1:]
    w = np.ones((len(idx), 1, H, W), np.float32)
    for j, i in enumerate(idx):
        for o in range(frames.boxes.shape[1]):
            if frames.visible[i, o] > 0 and np.isfinite(frames.boxes[i, o, 0]):
                x, y, bw, bh, th = frames.boxes[i, o]
                w[j, 0][box_pixel_mask((x, y, 2 * bw + 2, 2 * bh + 4, th), H, W)] = OBJECT_WEIGHT
    return torch.from_numpy(w)


def train_depth(frames: FrameSet, out_dir: Path, *, steps: int, batch: int, lr: float, width: int,
                augment_prob: float, seed: int = 0, config: dict | None = None, progress: bool = True,
                training_images: str = "nominal", precision: str = "fp32", clock=untimed,
                device: str = "cpu") -> dict:
    """The depth student on both cameras' frames, on `device`; its target is the renderer's depth."""
    from srg.perception.depth import MAX_DEPTH, DepthStudentNet, depth_loss, input_planes

    device = resolve_device(device)
    deterministic(seed)  # the initial weights too: torch's own seed differs in every process
    model = DepthStudentNet(width=width).to(device)
    depth = torch.from_numpy(frames.depth)

    def loss_fn(rng, gen, clock):
        with clock("data"):
            idx = rng.integers(0, len(frames), batch)
            rgb = exposed_batch(frames, idx, rng, regime=training_images)
            gt = depth[idx].unsqueeze(1)
            cams = [CAMERAS[c] for c in frames.camera[idx]]
            b = to_device({"rgb": rgb, "gt": gt, "weights": object_weights(frames, idx)}, device)
        with clock("augmentation"):
            rgb = augment(b["rgb"], augment_prob, rng, gen)
        with clock("forward"):
            with forward_precision(precision, device):
                predicted = model(input_planes(rgb, cams))
            gt = b["gt"]
            return depth_loss(predicted.float(), gt, (gt > 0) & (gt < MAX_DEPTH), b["weights"])

    cfg = {"kind": "depth_student", "width": width, "steps": steps, "batch": batch, "lr": lr,
           "augment_prob": augment_prob, "training_images": training_images, "precision": precision,
           "object_weight": OBJECT_WEIGHT,
           "train_frames": len(frames), **describe(device),
           **(config or {})}
    return fit(model, loss_fn, steps=steps, lr=lr, out_dir=out_dir, name="depth_student", config=cfg, seed=seed,
               progress=progress, clock=clock)


def train_grasp(frames: FrameSet, out_dir: Path, *, steps: int, batch: int, lr: float, width: int,
                augment_prob: float, seed: int = 0, config: dict | None = None, progress: bool = True,
                training_images: str = "nominal", precision: str = "fp32", clock=untimed,
                device: str = "cpu") -> dict:
    """The learned grasp detector on front-camera frames, on `device`. Its depth input is the
    renderer's (the teacher's, as the policy's training data); at evaluation it gets the student's."""
    from srg.perception.grasp import GraspNet, detector_inputs, detector_loss, grasp_targets

    device = resolve_device(device)
    n_classes = len(frames.class_names)
    deterministic(seed)  # the initial weights too: torch's own seed differs in every process
    model = GraspNet(n_classes, width).to(device)
    H, W = frames.rgb.shape[1:3]
    with torch.no_grad():  # the network's output grid (stride 4, rounded as its convolutions round)
        h, w = model(torch.zeros(1, 6, H, W, device=device))[0].shape[-2:]
    depth = torch.from_numpy(frames.depth).unsqueeze(1)
    # frames where no object is visible teach nothing but the background; keep a few of them
    useful = np.flatnonzero((frames.visible >= 0.3).any(1))

    def loss_fn(rng, gen, clock):
        with clock("data"):
            idx = useful[rng.integers(0, len(useful), batch)]
            rgb = to_device({"rgb": exposed_batch(frames, idx, rng, regime=training_images)}, device)["rgb"]
        with clock("augmentation"):
            rgb = augment(rgb, augment_prob, rng, gen)
        with clock("data"):
            heat_t, reg_t, mask = grasp_targets(frames.boxes[idx], frames.classes[idx], frames.visible[idx], n_classes,
                                                h, w)
            b = to_device({"depth": depth[idx], "heat": heat_t, "reg": reg_t, "mask": mask}, device)
        with clock("forward"):
            with forward_precision(precision, device):
                heat, reg = model(detector_inputs(rgb, b["depth"]))
            return detector_loss(heat.float(), reg.float(), b["heat"], b["reg"], b["mask"])

    cfg = {"kind": "grasp_detector", "n_classes": n_classes, "class_names": list(frames.class_names), "width": width, "steps": steps, "batch": batch,
           "lr": lr, "augment_prob": augment_prob, "training_images": training_images, "precision": precision,
           "train_frames": int(len(useful)), **describe(device), **(config or {})}
    return fit(model, loss_fn, steps=steps, lr=lr, out_dir=out_dir, name="grasp_detector", config=cfg, seed=seed,
               progress=progress, clock=clock)
