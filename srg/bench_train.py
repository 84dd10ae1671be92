"""Training speed (`srg bench train`, `srg bench train --profile`): one training on every core
against two side by side, and each variant's step by phase beside the trunk reference, as JSON
under results/bench/. Medians over rounds, with the CPU steal of each."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from srg.bench import _steal_share, cpu_steal
from srg.context import RunContext
from srg.provenance import provenance


def _with_precision(preset, precision: str | None, section: str = "policy"):
    """The preset, its `section` ("policy" or "perception") in `precision` instead of its own
    where one is given."""
    import dataclasses

    if precision is None:
        return preset
    return dataclasses.replace(preset, **{section: dataclasses.replace(getattr(preset, section), precision=precision)})


def _train_worker(preset_name: str, precision: str | None, sim: str, task: str, variant: str, steps: int,
                  threads: int, out: str, demos: str, start, results) -> None:
    """One spawn process: `srg train`'s loop for `steps` steps on `threads` torch threads, from
    the moment every process of the group has its data loaded; its median step seconds."""
    import csv

    import torch

    from srg.context import RunContext
    from srg.train import train_policy
    from srg.variants import VARIANTS

    torch.set_num_threads(threads)
    ctx = RunContext.of(preset_name, device="cpu")  # the modes share out this machine's cores
    ctx = ctx.with_preset(_with_precision(ctx.preset, precision))
    # a warm-up run loads the demos into the page cache and the allocator, then the group starts
    # together so that the timed steps of side-by-side trainings overlap
    train_policy(task, sim, VARIANTS.get(variant), ctx, out=Path(out) / "warmup", demo_dir=Path(demos),
                 progress=False, stop_after=2)
    start.wait()
    train_policy(task, sim, VARIANTS.get(variant), ctx, out=Path(out) / "timed", demo_dir=Path(demos),
                 progress=False, stop_after=steps)
    with open(Path(out) / "timed" / "train_log.csv", newline="") as f:
        rows = list(csv.DictReader(f))[2:]  # the first steps of a run are slower (allocations)
    seconds = [ctx.preset.policy.batch / float(r["samples_per_s"]) for r in rows]
    results.put(float(np.median(seconds)))


def bench_train(ctx: RunContext, sim: str = "mujoco", task: str = "pickbig", variant: str = "full", steps: int = 12,
                rounds: int = 2, precision: str | None = None) -> dict:
    """Training throughput of the two ways `make table1` can use the machine's cores: one
    training on all of them (torch threads = cores, TRAIN_JOBS=1) or one training per core side
    by side on one thread each (the default, TRAIN_JOBS = cores). Each mode runs `srg train`'s
    loop in spawn processes for `steps` steps on the preset's demos; a mode's figure is the sum of
    its trainings' steps per second, the median over `rounds` (the modes alternate, so a drift in
    the machine's speed reaches both), with the host's CPU steal during it. `precision` trains in
    fp32, bf16 or auto instead of the preset's: bfloat16 is fast only on a CPU with bfloat16
    hardware, which the result names."""
    import multiprocessing as mp
    import tempfile

    import torch

    from srg.device import PRECISIONS, cpu_kind, native_bf16, resolve_precision, usable_cores
    from srg.variants import VARIANTS

    VARIANTS.get(variant)
    if precision is not None and precision not in PRECISIONS:
        raise ValueError(f"bench train: precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    preset_name, preset = ctx.preset.name, _with_precision(ctx.preset, precision)
    demos = ctx.layout.demos(sim, task)
    if not (demos / "manifest.csv").exists():
        raise FileNotFoundError(f"bench train needs the demos at {demos}; run `srg demos --task {task} --sim {sim} "
                                f"--preset {preset.name}` first")
    cores = usable_cores()
    modes = {"one_on_all_cores": (1, cores), "one_per_core": (cores, 1)}
    ctx = mp.get_context("spawn")  # a forked torch (or GL context) is not safe to use
    runs: dict[str, list[dict]] = {m: [] for m in modes}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            for mode, (jobs, threads) in modes.items():
                start, results = ctx.Barrier(jobs + 1), ctx.Queue()
                procs = [ctx.Process(target=_train_worker, args=(preset_name, precision, sim, task, variant, steps,
                                                                 threads, f"{tmp}/{mode}{r}_{j}", str(demos), start,
                                                                 results))
                         for j in range(jobs)]
                for p in procs:
                    p.start()
                start.wait()
                before = cpu_steal()
                step_seconds = [results.get() for _ in procs]
                after = cpu_steal()
                for p in procs:
                    p.join()
                    if p.exitcode != 0:
                        raise RuntimeError(f"bench train: a {mode} training exited with {p.exitcode}")
                runs[mode].append({"steps_per_s": round(sum(1 / s for s in step_seconds), 3),
                                   "step_seconds": [round(s, 3) for s in step_seconds],
                                   "cpu_steal": _steal_share(before, after)})
    median = {m: float(np.median([x["steps_per_s"] for x in v])) for m, v in runs.items()}
    return {"bench": "train", "preset": preset.name, "sim": sim, "task": task, "variant": variant,
            "cores": cores, "steps": steps, "rounds": rounds, "batch": preset.policy.batch,
            "precision": resolve_precision(preset.policy.precision), "precision_asked": preset.policy.precision,
            "cpu_name": torch.cpu.get_capabilities().get("cpu_name"), "cpu": cpu_kind(),
            "native_bf16": native_bf16(), "steps_per_s": {m: round(v, 3) for m, v in median.items()},
            "one_per_core_over_one_on_all_cores": round(median["one_per_core"] / median["one_on_all_cores"], 3),
            "runs": runs, "provenance": provenance(preset=preset.name, sim=sim, task=task)}


TRAIN_STEP_TARGETS = {"full": 1.25, "dp": 1.15}  # a variant's step over the trunk reference


def trunk_reference(preset, threads: int, device="cpu"):
    """What the convolutions alone cost: a GroupNorm ResNet trunk (the policy's backbone,
    stem to stage 4) forward and backward over as many images as a training step encodes
    (2 cameras x To x batch at the policy's input size), at the backbone's width, in the layout
    the policy's streams train in and the precision its step runs in (the preset's, "auto"
    resolved for `device`). A function that runs it once (and waits for the device)."""
    import torch

    from srg.device import forward_precision, resolve_device, resolve_precision, synchronize
    from srg.policy.encoder import ConvStream, resnet_backbone

    p = preset.policy
    device = resolve_device(device)
    precision = resolve_precision(p.precision, device)
    torch.set_num_threads(threads)
    net = resnet_backbone(p.backbone, width=p.backbone_width)
    # the layout the policy's streams train in (ConvStream.memory_format), so that the reference
    # is the same convolutions as the step's, a floor under it on any CPU kind
    layout = ConvStream.memory_format
    trunk = torch.nn.Sequential(net.conv1, net.bn1, net.relu, net.maxpool, net.layer1, net.layer2, net.layer3,
                                net.layer4).train().to(device, memory_format=layout)
    images = torch.rand(2 * 2 * p.batch, 3, p.image_height, p.image_width, device=device).to(memory_format=layout)

    def run():
        trunk.zero_grad(set_to_none=True)
        with forward_precision(precision, device):
            out = trunk(images)
        out.float().mean().backward()
        synchronize(device)

    return run


def bench_train_profile(ctx: RunContext, sim: str = "mujoco", task: str = "pickbig", variants: list[str] | None = None,
                        steps: int = 6, rounds: int = 3, threads: int | None = None) -> dict:
    """Where a training step's seconds go, per variant: `srg train`'s own step (PolicyTraining.step)
    timed by phase (data, augmentation, forward, backward, optimiser, ema), beside the trunk
    reference (`trunk_reference`) measured in the same rounds, on `threads` torch threads (all
    cores by default) in this one process. Each round runs, per variant, the reference `steps`
    times and then the variant's `steps` steps (after one untimed step); a variant's ratio to
    the reference is the median over rounds of its step over the reference timed just before
    it, the other figures medians over rounds, with the host's CPU steal per round. Then one
    torch.profiler pass of two steps per variant: the operators with the most self time (a
    ranking: in a full step the profiler inflates memory-bound operators' self times). On a GPU
    (`device`) the phases are timed to the device's completion."""
    import torch

    from srg.device import cpu_kind, describe, resolve_device, resolve_precision, usable_cores
    from srg.train import setup_training
    from srg.training_kit import PhaseClock
    from srg.variants import VARIANTS, in_paper_order

    preset, device = ctx.preset, resolve_device(ctx.device)
    cores = usable_cores()
    threads = threads or cores
    names = list(variants or in_paper_order(VARIANTS.names()))
    demos = ctx.layout.demos(sim, task)
    if not (demos / "manifest.csv").exists():
        raise FileNotFoundError(f"bench train needs the demos at {demos}; run `srg demos --task {task} --sim {sim} "
                                f"--preset {preset.name}` first")
    torch.set_num_threads(threads)
    runs = {v: setup_training(VARIANTS.get(v), preset, demos, device=device) for v in names}
    torch.set_num_threads(threads)  # setup_training seeds and records the thread count; keep ours
    reference = trunk_reference(preset, threads, device)
    reference()
    per_round, step_index = [], 0
    for _ in range(rounds):
        before = cpu_steal()
        record = {"variants": {}, "reference_s": {}}
        for v, run in runs.items():
            # the reference right before each variant's steps: the host's speed drifts within
            # a round, and a ratio of two timings taken minutes apart carries that drift
            t0 = time.perf_counter()
            for _ in range(steps):
                reference()
            record["reference_s"][v] = (time.perf_counter() - t0) / steps
            run.step(step_index)
            clock = PhaseClock(device)
            t0 = time.perf_counter()
            for _ in range(steps):
                step_index += 1
                run.step(step_index, clock)
            record["variants"][v] = {"step_s": (time.perf_counter() - t0) / steps,
                                     **{k: t / steps for k, t in clock.seconds.items()}}
        record["cpu_steal"] = _steal_share(before, cpu_steal())
        per_round.append(record)

    ref = float(np.median([t for r in per_round for t in r["reference_s"].values()]))
    result = {"bench": "train_profile", "preset": preset.name, "sim": sim, "task": task, "threads": threads,
              "cores": cores, "batch": preset.policy.batch, "precision": resolve_precision(preset.policy.precision, device),
              "precision_asked": preset.policy.precision, "backbone": preset.policy.backbone,
              "backbone_width": preset.policy.backbone_width, **describe(device), "cpu": cpu_kind(),
              "image_size": [preset.policy.image_height, preset.policy.image_width], "steps": steps, "rounds": rounds,
              "reference": {"what": f"GroupNorm {preset.policy.backbone} (width {preset.policy.backbone_width:g}) "
                                    f"stem..stage4 forward+backward over {4 * preset.policy.batch} images, "
                                    "channels-last, in the step's precision", "seconds": round(ref, 4)},
              "targets_over_reference": TRAIN_STEP_TARGETS, "variants": {}}
    for v, run in runs.items():
        keys = per_round[0]["variants"][v].keys()
        median = {k: float(np.median([r["variants"][v][k] for r in per_round])) for k in keys}
        phases = {k: round(x, 4) for k, x in median.items() if k != "step_s"}
        phases["other"] = round(max(0.0, median["step_s"] - sum(phases.values())), 4)
        parameters = sum(x.numel() for x in run.policy.parameters())
        ratio = float(np.median([r["variants"][v]["step_s"] / r["reference_s"][v] for r in per_round]))
        result["variants"][v] = {"step_s": round(median["step_s"], 4),
                                 "over_reference": round(ratio, 3), "phases_s": phases,
                                 "parameters_m": round(parameters / 1e6, 2), "top_ops": _top_ops(run, step_index + 1)}
        step_index += 3
    result["rounds_detail"] = [{"cpu_steal": r["cpu_steal"],
                                "reference_s": {v: round(x, 4) for v, x in r["reference_s"].items()},
                                "step_s": {v: round(x["step_s"], 4) for v, x in r["variants"].items()}}
                               for r in per_round]
    result["provenance"] = provenance(preset=preset.name, sim=sim, task=task, threads=threads)
    return result


def _top_ops(run, step_index: int, n: int = 12) -> list[dict]:
    """The `n` operators with the most self CPU time over two profiled steps of `run`, per step."""
    from torch.profiler import ProfilerActivity, profile

    from srg.training_kit import PhaseClock

    run.step(step_index)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for k in range(2):
            run.step(step_index + 1 + k, PhaseClock())
    ops = [e for e in prof.key_averages() if not e.key.startswith("ProfilerStep") and e.key not in PHASES]
    ops.sort(key=lambda e: e.self_cpu_time_total, reverse=True)
    return [{"op": e.key, "self_ms_per_step": round(e.self_cpu_time_total / 2000, 2), "calls_per_step": e.count // 2}
            for e in ops[:n]]


PHASES = ("data", "augmentation", "forward", "backward", "optimiser", "ema")
