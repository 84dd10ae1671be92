"""`srg eval`: the exposure sweep of one trained model, one CSV row per episode.

    srg eval --task pickbig --sim mujoco --variant full --preset cpu [--split test|val]
             [--train-seed 0] [--exposures 10,100] [--trials 20] [--workers 2]
             [--train-sim pybullet] [--fresh] [--out FILE] [--check] [--repair] [--allow-partial]
             [--backend local|ray] [--address ADDRESS]

Every (exposure, trial) cell of a split is one episode. Trial i starts from the same scene (seed
`trial_seed(i, split)`: placement and jitter) and the same sensor-noise stream for every variant,
training seed and exposure, so variants are compared on paired episodes. The `test` split
(the default) is for the tables alone; `val` is for whatever chooses (presets, defaults,
probes, benches). The camera sensor model applies the
exposure; the variant's evaluation depth provider and grasp detector see the exposed image, as
the policy does (`PolicyRunner`, the one rollout loop for every variant).

Rows go to results/<preset>/<sim>/episodes.csv (`Layout.episodes`; columns
`srg.store.EPISODE_FIELDS`), appended and flushed by the parent process the moment a worker
reports an episode, so a sweep killed at any point
keeps every written row and a rerun skips them. Rows of a different model are never mixed in
silently: a row's `checkpoint` is the hash of the policy checkpoint and of the perception weights
the variant reads (`model_hash`), and when it changes the command stops and asks for `--fresh`
(drop that model's old rows) or another `--out`. Workers are spawn processes (OpenGL contexts
do not survive a fork), each with its own simulator, renderer and models on one torch thread,
so a cell's row does not depend on how many workers ran the sweep. `--backend ray` runs the
same workers as Ray actors, on a cluster (`srg.cluster`), with the same rows.

What can go wrong stops with a named error, never a wait without end: the model (policy and the
perception weights it reads) is loaded once in the parent before any worker starts; a worker
that dies (killed from outside, out of memory) is replaced and its episodes run again, a bounded
number of times (`run_cells`); a checkpoint short of its preset's steps is swept only with
`--allow-partial`, its rows' `checkpoint` then reading `<hash>+partial<step>`; a file with rows
that do not parse is appended to only after `--repair` (which keeps a backup). Exposures are
cells in their canonical form (`srg.store.canonical_exposure`): repeated or near-equal values
are one cell.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srg.camera import EXPOSURES_MS, check_exposure
from srg.layout import Layout
from srg.sim import SIMULATORS
from srg.policy.observations import rgb_tensor
from srg.store import (StoreError, append_row, canonical_exposure, cells_left, drop_model_rows, format_exposure,
                       model_hash, model_key, model_lock, model_rows, prepare_for_append, read_rows)
from srg.variants import perception_used

# Trial i of a split starts from seed base + i. Both ranges are far from the demo seeds (0, 1,
# ...), so no trial replays a training episode, and from each other. `val` is the range every
# evaluation used before the split existed (presets, defaults and probes were chosen on it);
# `test` is a range no evaluation had used, for the tables alone (tests/test_splits.py).
SPLIT_SEED_BASE = {"val": 1_000_000, "test": 2_000_000}
MAX_TRIALS = 1_000_000  # per split, so the ranges cannot meet


class EvalError(StoreError):
    pass


def check_split(split: str) -> str:
    if split not in SPLIT_SEED_BASE:
        raise EvalError(f"--split must be one of {', '.join(SPLIT_SEED_BASE)}, got {split!r}")
    return split


def trial_seed(trial: int, split: str) -> int:
    if not 0 <= int(trial) < MAX_TRIALS:
        raise EvalError(f"trial {trial} is outside 0..{MAX_TRIALS - 1}")
    return SPLIT_SEED_BASE[check_split(split)] + int(trial)


def parse_exposures(text: str | None) -> list[float]:
    if not text:
        return list(EXPOSURES_MS)
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise EvalError(f"--exposures takes comma-separated milliseconds (e.g. 10,100,170), got {text!r}") from None
    return canonical_exposures(values)


def canonical_exposures(values) -> list[float]:
    """Each exposure checked and in its canonical form (`srg.store.canonical_exposure`), each
    once, in the order given: repeated or near-equal values are one cell."""
    return list(dict.fromkeys(canonical_exposure(check_exposure(v)) for v in values))


# ------------------------------------------------------------------------------ the rollout


def depth_cameras_for(policy, grasp_prompt: bool) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(the cameras the policy's depth stream reads, as its checkpoint says; the cameras whose
    depth must be estimated: those, and the front camera whenever a grasp prompt needs it)."""
    enc = policy.cfg.encoder
    stream = tuple(enc.depth_cameras) if enc.use_depth else ()
    return stream, tuple(dict.fromkeys(stream + (("front",) if grasp_prompt else ())))


class PolicyRunner:
    """A trained variant as it runs on the robot: each step's exposed frames go through the
    variant's evaluation depth provider and grasp detector (6-DoF conversion, optional Kalman
    smoothing) into the policy's observation; `act` returns the next action."""

    def __init__(self, variant, policy, task, perception_dir: Path, precision: str | None = None,
                 device: str = "cpu"):
        import torch

        from srg.device import resolve_device
        from srg.perception import build_depth, build_detector
        from srg.perception.grasp import GraspPromptSmoother

        self.torch = torch
        self.device = resolve_device(device)
        # the frozen graphs, in the precision the policy trained in unless `precision` says
        # otherwise (DiffusionPolicy.freeze_for_inference)
        self.variant, self.task = variant, task
        self.policy = policy.to(self.device).freeze_for_inference(precision or policy.trained_precision)
        self.adapter = policy.adapter()
        uses = variant.inputs
        depth, detector = perception_used(variant)
        self.depth = build_depth(depth, perception_dir, device=str(self.device)) if depth else None
        self.depth_cameras, self.estimated_cameras = depth_cameras_for(self.policy, uses.grasp_prompt)
        self.detector = build_detector(detector, perception_dir, device=str(self.device)) if detector else None
        self.smoother = GraspPromptSmoother() if uses.grasp_prompt and variant.grasp.smooth else None
        self.needs_segmentation = uses.grasp_prompt and variant.grasp.eval == "oracle"
        self.timings = {"perception": 0.0, "policy": 0.0}  # wall seconds, for `srg bench eval`
        self.tracing = False  # set while an episode is recorded: `trace` then holds each step's outputs
        self.trace: dict = {}

    def reset(self, seed: int) -> None:
        self.policy.reset()
        self.generator = self.torch.Generator().manual_seed(int(seed))
        self.last_prompt = None
        self.trace = {}
        if self.smoother is not None:
            self.smoother.reset()

    def _prompt(self, env, rgb, depth_front, task_prompt: str) -> np.ndarray:
        """The 6-DoF grasp prompt of this frame, of what the task prompt asks for; the last one
        is held while the detector sees nothing (as the training prompts are held over frames
        where the target is hidden)."""
        from srg.geometry import wrap_half_turn
        from srg.perception.grasp import grasp_pose_from_box, grasp_quaternion, prompted_ids

        labels = None
        if self.needs_segmentation:
            from srg.data.labels import grasp_labels

            boxes, classes, _ = grasp_labels(self.task, env.backend, env.frames["front"].seg, env.initial_state.present)
            labels = np.concatenate([boxes, classes[:, None].astype(np.float32)], 1)[None]
        asked = prompted_ids(getattr(self.detector, "class_names", ()), self.task, task_prompt)
        det = self.detector.detect(rgb, depth_front, asked, labels=labels)
        if self.tracing:
            self.trace["box"] = det.boxes[0] if det.detected[0] else None
        K, world_T_cam = env.backend.camera_intrinsics("front"), env.backend.camera_pose("front")
        measurement = None
        if det.detected[0]:
            try:
                prompt = grasp_pose_from_box(det.boxes[0], depth_front[0, 0].cpu().numpy(), K, world_T_cam)
                measurement = np.array([*prompt[:3], wrap_half_turn(det.boxes[0][4]), prompt[7]])
            except ValueError:  # no valid depth under the box
                measurement = None
        if self.smoother is not None:
            measurement = self.smoother.update(measurement)
        if measurement is not None:
            quat = grasp_quaternion(measurement[3], world_T_cam)
            self.last_prompt = np.concatenate([measurement[:3], quat, measurement[4:5]]).astype(np.float32)
        return self.last_prompt if self.last_prompt is not None else np.zeros(8, np.float32)

    def act(self, obs: dict, env) -> np.ndarray:
        from srg.device import to_device

        torch = self.torch
        rgb = to_device({c: rgb_tensor(obs[f"{c}_rgb"])[None] for c in ("front", "wrist")}, self.device)
        depth, grasp_prompt = {}, None
        t0 = time.perf_counter()
        if self.depth is not None:
            oracle = to_device({c: torch.from_numpy(obs[f"{c}_depth"])[None, None] for c in self.estimated_cameras},
                               self.device)
            est = {c: self.depth.estimate(rgb[c], [c], oracle=oracle[c]) for c in self.estimated_cameras}
            depth = {c: est[c] for c in self.depth_cameras}
            if self.tracing:
                self.trace["depth"] = {c: d[0, 0].float().cpu().numpy() for c, d in est.items()}
            if self.detector is not None:
                grasp_prompt = self._prompt(env, rgb["front"], est["front"], obs["task_prompt"])[None]
        t1 = time.perf_counter()
        o = self.adapter(rgb=rgb, ee_pose=obs["ee_pose"][None], gripper=obs["gripper"][None],
                         prompt=obs["task_prompt"], depth=depth, grasp_prompt=grasp_prompt)
        action = self.policy.select_action(to_device(o, self.device), self.generator).cpu().numpy()
        self.timings["perception"] += t1 - t0
        self.timings["policy"] += time.perf_counter() - t1
        if self.tracing:
            self.trace["prompt"] = None if grasp_prompt is None else grasp_prompt[0]
            if self.trace.get("chunk_index") != self.policy.chunks_predicted:  # a new chunk this step
                self.trace.update(chunk_index=self.policy.chunks_predicted,
                                  chunk=self.policy.last_chunk.float().cpu().numpy())
        return action


def run_episode(env, runner: PolicyRunner, seed: int, exposure_ms: float, recorder=None) -> dict:
    """One evaluation episode; returns its outcome fields (the row without the model's keys).
    `recorder` (srg.recording.EpisodeRecorder) logs every step; it is closed by the caller."""
    t0 = time.perf_counter()
    before = {**env.timings, **runner.timings}
    obs, info = env.reset(seed=seed, options={"exposure_ms": exposure_ms})
    runner.reset(seed * 1000 + int(round(exposure_ms)))
    runner.tracing = recorder is not None
    if recorder is not None:
        recorder.log_scene(env)
    done, step = False, 0
    while not done:
        action = runner.act(obs, env)
        seen = obs
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if recorder is not None:
            recorder.log_step(step, seen, runner.trace, action, info)
        step += 1
    runner.tracing = False
    return {"seed": seed, "placement": info["placement"], "target": info["target"], "tsr": info["tsr"],
            "grasp_attempts": info["grasp_attempts"], "grasp_successes": info["grasp_successes"],
            "air_closes": info["air_closes"], "steps": info["steps"], "sim_seconds": round(info["sim_seconds"], 3),
            "wall_seconds": round(time.perf_counter() - t0, 3), "end_reason": info["end_reason"],
            "device": str(runner.device),
            "_timings": {k: v - before.get(k, 0.0) for k, v in {**env.timings, **runner.timings}.items()}}


# ----------------------------------------------------------------------------- the workers


@dataclass(frozen=True)
class ModelSpec:
    """Everything a worker needs to rebuild the model and its world (picklable for spawn)."""

    task: str
    sim: str
    train_sim: str
    variant: str
    preset: str
    split: str
    checkpoint: str
    perception_dir: str
    image_size: tuple[int, int]
    devices: tuple[str, ...] = ("cpu",)  # the workers spread over these, one each in turn
    max_steps: int = 0  # an episode's length (0: the task's own; `[eval] max_steps`)
    train_seed: int = 0
    record_trials: int = 0  # trials below this are recorded (srg.recording), at every exposure
    episodes_out: str = ""  # the episodes.csv the rows go to; recordings/ lies beside it


_WORKER: dict = {}


def build_runner(spec: ModelSpec, device: str = "cpu") -> PolicyRunner:
    """The model of a sweep as a worker runs it: the policy and the perception models it reads,
    on `device`."""
    from srg.tasks import TASKS
    from srg.train import load_policy
    from srg.variants import VARIANTS

    return PolicyRunner(VARIANTS.get(spec.variant), load_policy(Path(spec.checkpoint)), TASKS.get(spec.task),
                        Path(spec.perception_dir), device=device)


def check_model(spec: ModelSpec) -> None:
    """Load the model once in the parent before any worker starts, so that a file that cannot be
    read is one error naming it, not a pool of workers failing to start."""
    import torch

    threads = torch.get_num_threads()
    try:
        build_runner(spec, spec.devices[0])
    except (OSError, ValueError, KeyError, RuntimeError) as e:
        raise EvalError(f"cannot load the model of {spec.variant} ({spec.task}, trained on {spec.train_sim}): {e}") from e
    finally:
        torch.set_num_threads(threads)


def build_worker(spec: ModelSpec, device: str) -> dict:
    """What a sweep worker holds, local process or Ray actor alike: the model on `device` and
    its simulator (which renders where the simulator renders)."""
    from srg.env import make_env

    runner = build_runner(spec, device)
    env = make_env(spec.task, spec.sim, image_size=spec.image_size, record_segmentation=runner.needs_segmentation,
                   max_steps=spec.max_steps or None)
    return dict(env=env, runner=runner, spec=spec)


def run_cell(worker: dict, cell: tuple[float, int]) -> tuple[float, int, dict]:
    """One cell's episode, recorded when its trial is among the spec's recorded ones."""
    exposure_ms, trial = cell
    spec = worker["spec"]
    recorder = None
    if trial < spec.record_trials:
        from srg.recording import EpisodeRecorder, recording_path

        model = dict(task=spec.task, sim=spec.sim, train_sim=spec.train_sim, variant=spec.variant,
                     train_seed=spec.train_seed)
        recorder = EpisodeRecorder(recording_path(Path(spec.episodes_out), model, spec.split, exposure_ms, trial),
                                   {**model, "preset": spec.preset, "split": spec.split, "exposure_ms": exposure_ms,
                                    "trial": trial, "checkpoint": spec.checkpoint})
    outcome = None
    try:
        outcome = run_episode(worker["env"], worker["runner"], trial_seed(trial, spec.split), exposure_ms, recorder)
    finally:
        if recorder is not None:
            recorder.close(outcome)
    return exposure_ms, trial, outcome


def _worker_init(spec: ModelSpec, devices) -> None:
    """A local worker's model, on the device it takes from the pool's queue."""
    import torch

    torch.set_num_threads(1)  # one core per worker; and a row must not depend on the thread count
    _WORKER.update(build_worker(spec, devices.get()))


def _worker_run(cell: tuple[float, int]) -> tuple[float, int, dict]:
    return run_cell(_WORKER, cell)


MAX_POOL_RESTARTS = 3  # a worker killed from outside (the OOM killer): its episodes run again
MAX_CELL_FAILURES = 2  # an episode that raises in its worker is tried this often, then the sweep stops


def run_cells(spec: ModelSpec, cells: list, workers: int, on_outcome) -> None:
    """Run every cell in spawn workers, calling `on_outcome(exposure_ms, trial, outcome)` in
    this process as each episode ends. A worker that dies takes the pool with it: the cells not
    yet reported are queued again on a new pool, at most MAX_POOL_RESTARTS times; an episode
    that raises is tried MAX_CELL_FAILURES times. Then the sweep stops with an EvalError that
    names what failed; every reported episode has been handed to `on_outcome` by then."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    left = list(cells)
    failures: dict[tuple, int] = {}
    restarts = 0
    ctx = mp.get_context("spawn")
    while left:
        n = min(workers, len(left))
        devices = ctx.Queue()
        for i in range(n):
            devices.put(spec.devices[i % len(spec.devices)])
        pool = ProcessPoolExecutor(n, mp_context=ctx, initializer=_worker_init, initargs=(spec, devices))
        broken = None
        try:
            # one cell per worker in flight: a dying worker loses one episode, and a free worker takes
            # the next cell at once, so at the end no worker waits on cells queued behind another
            queue, running = list(left), {}
            while queue or running:
                while queue and len(running) < workers:
                    cell = queue.pop(0)
                    running[pool.submit(_worker_run, cell)] = cell
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    cell = running.pop(future)
                    try:
                        exposure_ms, trial, outcome = future.result()
                    except BrokenProcessPool as e:
                        broken = e
                        continue
                    except Exception as e:  # the episode raised in its worker
                        failures[cell] = failures.get(cell, 0) + 1
                        if failures[cell] >= MAX_CELL_FAILURES:
                            raise EvalError(f"the episode at {cell[0]:g} ms, trial {cell[1]} failed "
                                            f"{failures[cell]} times: {type(e).__name__}: {e}") from e
                        queue.append(cell)
                        continue
                    left.remove(cell)
                    on_outcome(exposure_ms, trial, outcome)
                if broken is not None:
                    break
        finally:
            pool.shutdown(wait=broken is None, cancel_futures=True)
        if broken is not None:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                raise EvalError(f"sweep workers died {restarts} times (killed from outside, or out of memory: "
                                f"{broken}); {len(cells) - len(left)} of {len(cells)} episodes are written, "
                                "a rerun continues from there")


def missing_cells(task: str, sim: str, variant: str, preset, exposures: list[float] | None = None,
                  trials: int | None = None, train_sim: str | None = None, out: Path | None = None,
                  layout: Layout | None = None, split: str = "test", train_seed: int = 0) -> list:
    """The (exposure, trial) cells of one model and split that its episodes.csv does not hold yet."""
    layout = layout or Layout(preset.name)
    exposures = canonical_exposures(exposures or EXPOSURES_MS)
    trials = int(trials if trials is not None else preset.eval.trials)
    model = model_key(task, sim, variant, preset.name, train_sim, train_seed)
    return cells_left(model_rows(read_rows(Path(out or layout.episodes(sim))), model), exposures, trials,
                      check_split(split))


def stale_rows(task: str, sim: str, variant: str, preset, train_sim: str | None = None, out: Path | None = None,
               layout: Layout | None = None, train_seed: int = 0, split: str = "test") -> int:
    """How many of the model's rows of `split` were not made by the model on disk, fully trained
    (0 when it is not on disk: committed rows stand as they are). Rows of a partial sweep count.
    Each split is checked apart: a split's rows come from one model, which need not be the
    one that made another split's (first-protocol validation rows predate today's models)."""
    from srg.variants import VARIANTS

    layout = layout or Layout(preset.name)
    train_sim = train_sim or sim
    checkpoint = layout.checkpoint(train_sim, preset.training_tasks(task), variant, seed=train_seed)
    mine = [r for r in model_rows(read_rows(Path(out or layout.episodes(sim))),
                                  model_key(task, sim, variant, preset.name, train_sim, train_seed))
            if r["split"] == check_split(split)]
    if not checkpoint.exists() or not mine:
        return 0
    try:
        current = model_hash(checkpoint, VARIANTS.get(variant),
                             layout.perception(train_sim, preset.perception_tasks(task)))
    except StoreError:  # a perception model it reads is not on disk
        return 0
    return sum(r["checkpoint"] != current for r in mine)


def sweep(task: str, sim: str, variant: str, preset, exposures: list[float] | None = None, trials: int | None = None,
          workers: int | None = None, train_sim: str | None = None, out: Path | None = None, fresh: bool = False,
          progress: bool = True, layout: Layout | None = None, repair: bool = False,
          allow_partial: bool = False, split: str = "test", train_seed: int = 0, device: str = "auto",
          backend: str = "local", address: str | None = None, record: int = 0) -> dict:
    """Run every missing (exposure, trial) cell of one model on one split, the workers' networks
    on `device` (auto: spread over the visible GPUs, else the CPU), in spawn processes here
    (`backend="local"`) or in Ray actors (`"ray"`, on the cluster at `address`, else a local
    one: `srg.cluster`); the first `record` trials of every exposure are kept as rerun recordings
    beside the episodes file (`srg.recording`); returns a summary."""
    from srg.cluster import check_backend
    from srg.device import worker_devices
    from srg.variants import VARIANTS

    VARIANTS.get(variant)  # an unknown variant is an error naming the valid ones
    check_split(split)
    check_backend(backend)
    layout = layout or Layout(preset.name)
    train_sim = train_sim or sim
    SIMULATORS.get(train_sim)
    exposures = canonical_exposures(exposures or EXPOSURES_MS)
    trials = int(trials if trials is not None else preset.eval.trials)
    workers = max(1, int(workers if workers is not None else preset.eval.workers))
    if not 1 <= trials <= MAX_TRIALS:
        raise EvalError(f"--trials must be between 1 and {MAX_TRIALS}, got {trials}")
    checkpoint = layout.checkpoint(train_sim, preset.training_tasks(task), variant, seed=train_seed)
    seed_arg = f" --train-seed {train_seed}" if train_seed else ""
    if not checkpoint.exists():
        raise EvalError(f"no trained model at {checkpoint}; train it with `srg train --task {task} --sim {train_sim} "
                        f"--variant {variant} --preset {preset.name}{seed_arg}`")
    from srg.train import trained_steps

    steps = trained_steps(checkpoint.parent)
    partial = steps < preset.policy.steps
    if partial and not allow_partial:
        raise EvalError(f"{checkpoint} is trained {steps} of its preset's {preset.policy.steps} steps; finish it with "
                        f"`srg train --task {task} --sim {train_sim} --variant {variant} --preset {preset.name}"
                        f"{seed_arg} --resume`, or sweep it as it is with --allow-partial (its rows are marked)")
    out = Path(out or layout.episodes(sim))
    model = model_key(task, sim, variant, preset.name, train_sim, train_seed)
    with model_lock(out, model):
        perception_dir = layout.perception(train_sim, preset.perception_tasks(task))
        # on Ray the actors take the cluster's GPUs; the driver, which need not have one, checks
        # the model on its CPU
        devices = ("cpu",) if backend == "ray" else tuple(str(d) for d in worker_devices(device))
        return _sweep_locked(out, model, split, checkpoint, perception_dir, exposures, trials, workers, preset, fresh,
                             progress, repair, f"+partial{steps}" if partial else "", devices,
                             dict(backend=backend, address=address, device=device, record=int(record),
                                  train_seed=int(train_seed)))


def _sweep_locked(out, model, split, checkpoint, perception_dir, exposures, trials, workers, preset, fresh, progress,
                  repair, mark, devices, options) -> dict:
    from tqdm import tqdm

    from srg.provenance import git_commit
    from srg.variants import VARIANTS

    task, sim, train_sim, variant = model["task"], model["sim"], model["train_sim"], model["variant"]
    # a partial checkpoint's rows say so: "<hash>+partial<step>"
    ckpt_hash = model_hash(checkpoint, VARIANTS.get(variant), perception_dir) + mark
    rows = prepare_for_append(out, repair).rows
    mine = [r for r in model_rows(rows, model) if r["split"] == split]
    stale = {r["checkpoint"] for r in mine} - {ckpt_hash}
    if stale and not fresh:
        raise EvalError(f"{out} holds {len(mine)} {split} rows of {variant} ({task}, {sim}, trained on {train_sim}) from "
                        f"model {', '.join(sorted(str(h) for h in stale))}, not the current {ckpt_hash} (the hash of the policy "
                        "checkpoint and the perception weights it reads); rerun with --fresh to replace them, or "
                        "write to another --out")
    if stale:
        rows = drop_model_rows(out, model, split)
        mine = []
    cells = cells_left(mine, exposures, trials, split)
    summary = {**model, "split": split, "out": str(out), "checkpoint": ckpt_hash, "cells": len(exposures) * trials,
               "already_done": len(exposures) * trials - len(cells), "ran": 0, "workers": workers,
               "backend": options["backend"], "devices": list(devices)}
    if not cells:
        return {**summary, "wall_seconds": 0.0}
    spec = ModelSpec(task, sim, train_sim, variant, preset.name, split, str(checkpoint), str(perception_dir),
                     preset.image_size, devices, preset.eval.max_steps, options["train_seed"], options["record"],
                     str(out))
    commit = git_commit()
    t0 = time.perf_counter()
    successes = 0
    check_model(spec)
    bar = tqdm(total=len(cells), desc=f"eval {variant} {sim}", unit="ep", disable=not progress)
    seconds_by_part: dict[str, float] = {}
    arrivals = []
    def record(exposure_ms, trial, outcome):
        nonlocal successes
        arrivals.append(time.perf_counter())
        for k, v in outcome.pop("_timings").items():
            seconds_by_part[k] = seconds_by_part.get(k, 0.0) + v
        append_row(out, {**model, "split": split, "exposure_ms": format_exposure(exposure_ms), "trial": trial, **outcome,
                         "checkpoint": ckpt_hash, "git_commit": commit})
        summary["ran"] += 1
        successes += int(outcome["tsr"])
        bar.update()
        bar.set_postfix(tsr=f"{successes / summary['ran']:.2f}")

    try:
        if options["backend"] == "ray":
            from srg.cluster import run_cells_ray

            run_cells_ray(spec, cells, workers, record, address=options["address"], device=options["device"])
        else:
            run_cells(spec, cells, workers, record)
    finally:
        bar.close()
    # throughput after each worker's first episode, i.e. without spawn start-up and model loading
    steady = (len(arrivals) - workers) / (arrivals[-1] - arrivals[workers - 1]) * 60 if len(arrivals) > workers else None
    return {**summary, "tsr_of_ran": round(successes / summary["ran"], 4),
            "wall_seconds": round(time.perf_counter() - t0, 1),
            "episodes_per_minute": None if steady is None else round(steady, 2),
            "seconds_by_part": {k: round(v, 2) for k, v in sorted(seconds_by_part.items())}}
