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
the policy does (`srg.rollout.PolicyRunner`, the one rollout loop for every variant).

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
cells in their canonical form (`srg.exposures.canonical_exposure`): repeated or near-equal values
are one cell.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import time
from pathlib import Path

from srg.context import MAX_TRIALS, EvalError, RunContext
from srg.exposures import EXPOSURES_MS, canonical_exposures, exposure_text
from srg.recording import cell_recorder
from srg.rollout import MAX_CELL_FAILURES, MAX_POOL_RESTARTS, ModelSpec, build_worker, check_model, run_cell
from srg.sim import SIMULATORS
from srg.store import (StoreError, append_row, cells_left, drop_model_rows, model_hash, model_key, model_lock,
                       model_rows, prepare_for_append, read_rows)

_WORKER: dict = {}  # a local worker process's model and world


def _worker_init(spec: ModelSpec, devices) -> None:
    """A local worker's model, on the device it takes from the pool's queue."""
    import torch

    torch.set_num_threads(1)  # one core per worker; and a row must not depend on the thread count
    _WORKER.update(build_worker(spec, devices.get()))


def _worker_run(cell: tuple[float, int]) -> tuple[float, int, dict]:
    return run_cell(_WORKER, cell, cell_recorder(_WORKER["spec"], *cell))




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
        except BaseException:  # an error or a signal (srg.signals): the running episodes are not waited for
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()
            broken = broken or "stopped"  # the pool's queues are not drained: shut down without waiting
            raise
        finally:
            pool.shutdown(wait=broken is None, cancel_futures=True)
        if broken is not None:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                raise EvalError(f"sweep workers died {restarts} times (killed from outside, or out of memory: "
                                f"{broken}); {len(cells) - len(left)} of {len(cells)} episodes are written, "
                                "a rerun continues from there")


def check_workers(workers, backend: str = "local") -> int:
    """The sweep's workers: at least 1, and here at most this machine's cores, each worker being
    a ~1 GB spawn process with its own simulator (a Ray cluster's actors are bounded by it)."""
    from srg.device import usable_cores

    workers, cores = int(workers), usable_cores()
    if workers < 1 or (backend == "local" and workers > cores):
        raise EvalError(f"--workers must be between 1 and {cores} (this machine's cores), got {workers}")
    return workers


def missing_cells(task: str, sim: str, variant: str, ctx: RunContext, exposures: list[float] | None = None,
                  trials: int | None = None, train_sim: str | None = None, out: Path | None = None,
                  train_seed: int = 0) -> list:
    """The (exposure, trial) cells of one model and the context's split that its episodes.csv
    does not hold yet."""
    preset, layout = ctx.preset, ctx.layout
    exposures = canonical_exposures(exposures or EXPOSURES_MS)
    trials = int(trials if trials is not None else preset.eval.trials)
    model = model_key(task, sim, variant, preset.name, train_sim, train_seed)
    return cells_left(model_rows(read_rows(Path(out or layout.episodes(sim))), model), exposures, trials, ctx.split)


def stale_rows(task: str, sim: str, variant: str, ctx: RunContext, train_sim: str | None = None,
               out: Path | None = None, train_seed: int = 0) -> int:
    """How many of the model's rows of the context's split were not made by the model on disk,
    fully trained (0 when it is not on disk: committed rows stand as they are). Rows of a partial sweep count.
    Each split is checked apart: a split's rows come from one model, which need not be the
    one that made another split's (first-protocol validation rows predate today's models)."""
    from srg.variants import VARIANTS

    preset, layout = ctx.preset, ctx.layout
    train_sim = train_sim or sim
    checkpoint = layout.checkpoint(train_sim, preset.training_tasks(task), variant, seed=train_seed)
    mine = [r for r in model_rows(read_rows(Path(out or layout.episodes(sim))),
                                  model_key(task, sim, variant, preset.name, train_sim, train_seed))
            if r["split"] == ctx.split]
    if not checkpoint.exists() or not mine:
        return 0
    try:
        current = model_hash(checkpoint, VARIANTS.get(variant),
                             layout.perception(train_sim, preset.perception_tasks(task)))
    except StoreError:  # a perception model it reads is not on disk
        return 0
    return sum(r["checkpoint"] != current for r in mine)


def sweep(task: str, sim: str, variant: str, ctx: RunContext, exposures: list[float] | None = None,
          trials: int | None = None, workers: int | None = None, train_sim: str | None = None, out: Path | None = None,
          fresh: bool = False, progress: bool = True, repair: bool = False, allow_partial: bool = False,
          train_seed: int = 0, backend: str = "local", address: str | None = None, record: int = 0,
          precision: str = "auto") -> dict:
    """Run every missing (exposure, trial) cell of one model on the context's split, the workers'
    networks on its device (auto: spread over the visible GPUs, else the CPU), in spawn processes here
    (`backend="local"`) or in Ray actors (`"ray"`, on the cluster at `address`, else a local
    one: `srg.cluster`); the first `record` trials of every exposure are kept as rerun recordings
    beside the episodes file (`srg.recording`); `precision` sets the policy's graphs ("auto": the
    precision it trained in where the device runs it natively, else float32); returns a summary."""
    from srg.cluster import check_backend
    from srg.device import check_precision, usable_cores, worker_devices
    from srg.variants import VARIANTS

    VARIANTS.get(variant)  # an unknown variant is an error naming the valid ones
    check_backend(backend)
    check_precision(precision, "--precision")
    preset, layout, split, device = ctx.preset, ctx.layout, ctx.split, ctx.device
    train_sim = train_sim or sim
    SIMULATORS.get(train_sim)
    exposures = canonical_exposures(exposures or EXPOSURES_MS)
    trials = int(trials if trials is not None else preset.eval.trials)
    # the preset's workers are a default, fitted to a smaller machine; a number asked for is checked
    workers = min(preset.eval.workers, usable_cores()) if workers is None else check_workers(workers, backend)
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
        spec = ModelSpec(task, sim, train_sim, variant, preset.name, split, str(checkpoint), str(perception_dir),
                         preset.image_size, devices, preset.eval.max_steps, int(train_seed), int(record), str(out),
                         "" if precision == "auto" else precision)
        return _sweep_locked(SweepRun(spec, out, model, exposures, trials, workers,
                                      mark=f"+partial{steps}" if partial else "", fresh=fresh, repair=repair,
                                      progress=progress, backend=backend, address=address, device=device))


@dataclasses.dataclass(frozen=True)
class SweepRun:
    """One sweep's resolved inputs, taken under its model's lock: what the workers rebuild, the
    rows file and the model's key in it, the cells asked for and how they are run."""

    spec: ModelSpec
    out: Path
    model: dict
    exposures: list[float]
    trials: int
    workers: int
    mark: str  # "+partial<step>" for a checkpoint short of its preset's steps, else ""
    fresh: bool
    repair: bool
    progress: bool
    backend: str
    address: str | None
    device: str


def _sweep_locked(run: SweepRun) -> dict:
    from tqdm import tqdm

    from srg.provenance import git_commit
    from srg.recordings import run_recording
    from srg.variants import VARIANTS

    spec, out, model, split, workers = run.spec, run.out, run.model, run.spec.split, run.workers
    task, sim, train_sim, variant = model["task"], model["sim"], model["train_sim"], model["variant"]
    # a partial checkpoint's rows say so: "<hash>+partial<step>"
    ckpt_hash = model_hash(Path(spec.checkpoint), VARIANTS.get(variant), Path(spec.perception_dir)) + run.mark
    rows = prepare_for_append(out, run.repair).rows
    mine = [r for r in model_rows(rows, model) if r["split"] == split]
    stale = {r["checkpoint"] for r in mine} - {ckpt_hash}
    if stale and not run.fresh:
        raise EvalError(f"{out} holds {len(mine)} {split} rows of {variant} ({task}, {sim}, trained on {train_sim}) from "
                        f"model {', '.join(sorted(str(h) for h in stale))}, not the current {ckpt_hash} (the hash of the policy "
                        "checkpoint and the perception weights it reads); rerun with --fresh to replace them, or "
                        "write to another --out")
    if stale:
        rows = drop_model_rows(out, model, split)
        mine = []
    cells = cells_left(mine, run.exposures, run.trials, split)
    summary = {**model, "split": split, "out": str(out), "checkpoint": ckpt_hash, "cells": len(run.exposures) * run.trials,
               "already_done": len(run.exposures) * run.trials - len(cells), "ran": 0, "workers": workers,
               "backend": run.backend, "devices": list(spec.devices)}
    if not cells:
        return {**summary, "wall_seconds": 0.0}
    commit = git_commit()
    recording = run_recording(Path(spec.checkpoint).parent) or ""  # the demos the model learnt from
    t0 = time.perf_counter()
    successes = 0
    check_model(spec)
    bar = tqdm(total=len(cells), desc=f"eval {variant} {sim}", unit="ep", disable=not run.progress)
    seconds_by_part: dict[str, float] = {}
    arrivals = []
    def record(exposure_ms, trial, outcome):
        nonlocal successes
        arrivals.append(time.perf_counter())
        for k, v in outcome.pop("_timings").items():
            seconds_by_part[k] = seconds_by_part.get(k, 0.0) + v
        append_row(out, {**model, "split": split, "exposure_ms": exposure_text(exposure_ms), "trial": trial, **outcome,
                         "checkpoint": ckpt_hash, "git_commit": commit, "recording": recording})
        summary["ran"] += 1
        successes += int(outcome["tsr"])
        bar.update()
        bar.set_postfix(tsr=f"{successes / summary['ran']:.2f}")

    try:
        if run.backend == "ray":
            from srg.cluster import run_cells_ray

            run_cells_ray(spec, cells, workers, record, address=run.address, device=run.device)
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
