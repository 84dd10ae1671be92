"""Speed figures (`srg bench ...`), printed and written as JSON. Figures, not tests: medians
over repeats, and ratios measured in the same run."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from srg.context import RunContext
from srg.provenance import provenance


def _pin_to_one_core() -> list[int]:
    """The targets are per core: pin this process (and the renderer's threads) to one core."""
    try:
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return [core]
    except (AttributeError, OSError):
        return []


def _median_ms(fn, n: int) -> float:
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts) * 1000)


def _expert_episodes(env, episodes: int) -> dict:
    """Scripted-expert episodes (seeds 0..n-1) timed step by step: steps, env steps per second,
    and sub-frames rendered per step per camera."""
    steps, wall = 0, 0.0
    for shutter in env.shutters.values():
        shutter.renders = 0
    for seed in range(episodes):
        env.reset(seed=seed)
        expert = env.task.expert(np.random.default_rng(seed))
        expert.reset(env.backend, env.initial_state.target)
        while True:
            t = time.perf_counter()
            _, _, term, trunc, _ = env.step(expert.act(env.backend))
            wall += time.perf_counter() - t
            steps += 1
            if term or trunc:
                break
    return {"steps": steps, "steps_per_s": steps / wall,
            "subframes_per_step": {c: s.renders / steps for c, s in env.shutters.items()}}


def _measure_profile(sim: str, profile: str, image_size, episodes: int) -> dict:
    from srg.env import make_env

    env = make_env("pickbig", sim, image_size=image_size, exposure_ms=100, render_profile=profile)
    try:
        # environment steps: expert episodes with both cameras and the sensor model, as in a sweep
        env.timings.clear()
        run = _expert_episodes(env, episodes)
        steps = run["steps"]
        breakdown = {k: round(v / steps * 1000, 3) for k, v in env.timings.items()}
        # camera frames (colour + depth) and bare physics, mid-episode
        env.reset(seed=0)
        frame_ms = {c.name: _median_ms(lambda c=c: env.backend.render(c.name, depth=True), 30)
                    for c in env.scene.cameras}
        n_sub = env.scene.physics.substeps
        physics_ms = _median_ms(lambda: env.backend.step(n_sub), 30)
        return {
            "env_steps_per_s": round(run["steps_per_s"], 2),
            "env_step_ms": {k: v for k, v in sorted(breakdown.items())},
            "ms_per_frame": {k: round(v, 3) for k, v in frame_ms.items()},
            "physics_steps_per_s": round(n_sub / (physics_ms / 1000), 1),
            "steps_measured": steps,
        }
    finally:
        env.close()


def _median_dict(runs: list[dict]) -> dict:
    out = {}
    for k, v in runs[0].items():
        if isinstance(v, dict):
            out[k] = _median_dict([r[k] for r in runs])
        else:
            out[k] = float(np.median([r[k] for r in runs]))
    return out


# env steps/s on the one-render path (one render per camera per step, both cameras, one core)
TARGET_ENV_STEPS = {"mujoco": 150.0, "pybullet": 50.0}
TARGET_WINDOW_RATIO = 0.6  # env steps/s with exposure windows, mean of the ten exposures, over one render


def _exposure_windows(sim: str, image_size, episodes: int) -> dict:
    """Env steps/s at each of the ten exposures with the sub-frames of their windows, beside
    the one-render path (no sub-frames) measured in the same run."""
    from srg.env import make_env
    from srg.exposures import EXPOSURES_MS

    env = make_env("pickbig", sim, image_size=image_size)
    try:
        caps = {c: s.max_subframes for c, s in env.shutters.items()}
        for s in env.shutters.values():
            s.max_subframes = 1
        env.exposure_ms = 100.0
        one_render = _expert_episodes(env, episodes)["steps_per_s"]
        for c, s in env.shutters.items():
            s.max_subframes = caps[c]
        per_exposure, subframes = {}, {}
        for t in EXPOSURES_MS:
            env.exposure_ms = float(t)
            run = _expert_episodes(env, episodes)
            per_exposure[str(t)], subframes[str(t)] = run["steps_per_s"], run["subframes_per_step"]
    finally:
        env.close()
    return {"one_render_steps_per_s": one_render, "steps_per_s": per_exposure,
            "mean_over_exposures_ratio": float(np.mean(list(per_exposure.values()))) / one_render,
            "subframes_per_step": subframes}


def bench_sim(sims: list[str], preset, repeats: int = 3, episodes: int = 2) -> dict:
    cores = _pin_to_one_core()
    result = {"bench": "sim", "preset": preset.name, "image_size": list(preset.image_size), "cores": cores,
              "repeats": repeats, "sims": {}}
    for sim in sims:
        per_profile = {}
        for profile in ("harness", "plain"):
            runs = [_measure_profile(sim, profile, preset.image_size, episodes) for _ in range(repeats)]
            per_profile[profile] = _median_dict(runs)
        ours, plain = per_profile["harness"], per_profile["plain"]
        windows = _median_dict([_exposure_windows(sim, preset.image_size, episodes) for _ in range(repeats)])
        windows["target_ratio"] = TARGET_WINDOW_RATIO
        windows["meets_target"] = windows["mean_over_exposures_ratio"] >= TARGET_WINDOW_RATIO
        result["sims"][sim] = {
            "exposure_windows": windows,
            **ours,
            "plain_per_camera_path": plain,
            "env_steps_speedup_vs_plain": round(ours["env_steps_per_s"] / plain["env_steps_per_s"], 2),
            "frame_speedup_vs_plain": {c: round(plain["ms_per_frame"][c] / ours["ms_per_frame"][c], 2)
                                       for c in ours["ms_per_frame"]},
            "target_env_steps_per_s": TARGET_ENV_STEPS.get(sim),
            "meets_target": windows["one_render_steps_per_s"] >= TARGET_ENV_STEPS.get(sim, 0.0),
        }
    result["provenance"] = provenance(preset=preset.name)
    return result


def bench_perception(ctx: RunContext, sim: str = "mujoco", task: str = "pickbig", repeats: int = 5,
                     train_steps: int = 8) -> dict:
    """AugFusion throughput on a batch of 64 at the preset's resolution and its share of a
    training step; the depth student's and the grasp detector's milliseconds per frame; and,
    where the demos are, each model's training step by phase (`_perception_training_steps`);
    all on the context's device (each timing waits for it)."""
    import torch
    import torchvision

    from srg.device import describe, resolve_device, synchronize
    from srg.perception import build_depth, build_detector
    from srg.perception.augfusion import augfusion

    preset, device = ctx.preset, resolve_device(ctx.device)
    cores = _pin_to_one_core()
    torch.set_num_threads(1)
    H, W = preset.image_size
    g = torch.Generator().manual_seed(0)
    x = torch.rand(64, 3, H, W, generator=g).to(device)
    aug = augfusion()
    aug(x[:4], g)  # warm-up (lazy imports, allocator)
    timed = lambda fn: (fn(), synchronize(device))
    aug_ms = _median_ms(lambda: timed(lambda: aug(x, g)), repeats)
    # The policy's encoder is a ResNet + FPN per camera (issue 4): a ResNet-18 forward and
    # backward over the two views of the same batch stands in for its training step.
    net = torchvision.models.resnet18(num_classes=10).to(device)
    opt = torch.optim.SGD(net.parameters(), lr=0.01)

    def step():
        opt.zero_grad()
        net(torch.cat([x, x])).sum().backward()
        opt.step()
        synchronize(device)

    step()
    step_ms = _median_ms(step, max(2, repeats // 2))
    result = {
        "bench": "perception", "preset": preset.name, "image_size": [H, W], "cores": cores, "torch_threads": 1,
        **describe(device),
        "augfusion_images_per_s": round(64 / (aug_ms / 1000), 1), "augfusion_ms_per_batch64": round(aug_ms, 2),
        "resnet18_two_view_train_step_ms": round(step_ms, 1),
        "augfusion_share_of_train_step": round(2 * aug_ms / step_ms, 3),  # both views are augmented
        "target_share": 0.20,
    }
    perception_dir = ctx.layout.perception(sim, task)
    frame = torch.rand(1, 3, H, W, generator=g).to(device)
    for name, build in (("depth_student", lambda: build_depth("student", perception_dir, device=str(device))),
                        ("grasp_detector", lambda: build_detector("learned", perception_dir, device=str(device)))):
        try:
            model = build()
        except FileNotFoundError as e:
            result[f"{name}_ms_per_frame"] = None
            result[f"{name}_missing"] = str(e)
            continue
        if name == "depth_student":
            fn = lambda: timed(lambda: model.estimate(frame, ["front"]))
        else:
            depth = torch.full((1, 1, H, W), 0.9, device=device)
            fn = lambda: model.detect(frame, depth, (0,))  # returns host arrays: it has waited
        fn()
        result[f"{name}_ms_per_frame"] = round(_median_ms(fn, 20), 2)
    demos = ctx.layout.demos(sim, task)
    if (demos / "manifest.csv").exists():
        result["training"] = _perception_training_steps(preset, demos, train_steps, device)
    else:
        result["training"] = {"missing": f"no demos at {demos}; run `srg demos --task {task} --sim {sim} "
                                         f"--preset {preset.name}`"}
    result["provenance"] = provenance(preset=preset.name, sim=sim, task=task)
    return result


PERCEPTION_TRAINING_TARGET_MIN = 10.0  # the depth student and the detector of one (sim, task), side by side


def _perception_training_steps(preset, demos: Path, steps: int, device="cpu") -> dict:
    """Each perception model's training step on this one core (as the pipeline trains them,
    one thread each, side by side): `fit`'s own loop for `steps` steps from a fresh model, every
    step counted (the first included), by phase; and what the preset's steps would take."""
    import tempfile

    from srg.device import resolve_precision
    from srg.perception.frames import load_frames
    from srg.perception.train import train_depth, train_grasp
    from srg.training_kit import PhaseClock

    p = preset.perception
    out = {"steps_timed": steps}
    with tempfile.TemporaryDirectory() as tmp:
        for name, train, cameras, kw in (
                ("depth_student", train_depth, ("front", "wrist"), dict(batch=p.depth_batch, width=p.depth_width)),
                ("grasp_detector", train_grasp, ("front",), dict(batch=p.grasp_batch, width=p.grasp_width))):
            frames = load_frames(demos, "train", p.train_fraction, cameras=cameras)  # as `srg perception train-*`
            clock = PhaseClock(device)
            t0 = time.perf_counter()
            train(frames, Path(tmp) / name, steps=steps, lr=p.lr, augment_prob=p.augment_prob,
                  training_images=p.training_images, precision=resolve_precision(p.precision, device),
                  progress=False, clock=clock,
                  device=str(device), **kw)
            step_s = (time.perf_counter() - t0) / steps
            preset_steps = p.depth_steps if name == "depth_student" else p.grasp_steps
            out[name] = {"step_ms": round(1000 * step_s, 1),
                         "phases_ms": {k: round(1000 * t / steps, 1) for k, t in clock.seconds.items()},
                         "minutes_at_preset_steps": round(step_s * preset_steps / 60, 1)}
    side_by_side = max(out[n]["minutes_at_preset_steps"] for n in ("depth_student", "grasp_detector"))
    out["minutes_side_by_side"] = side_by_side
    out["target_minutes"] = PERCEPTION_TRAINING_TARGET_MIN
    return out


def bench_policy(ctx: RunContext, sim: str = "mujoco", task: str = "pickbig", variants: list[str] | None = None,
                 train_steps: int = 5, repeats: int = 15) -> dict:
    """Per variant: training samples per second of `srg train`'s own step (`PolicyTraining.step`:
    batch, augmentation, forward under the preset's precision, backward, clipping, optimiser,
    EMA), and milliseconds per action chunk for the whole inference pipeline at one control
    step (sensor model on both cameras, depth student, grasp detector and 6-DoF conversion
    where the variant uses them, the observation adapter, encoder over the To = 2
    observations, DDIM steps). Perception runs on the current frames only: in a rollout the
    previous step's results are kept in the observation history. Inference runs as `srg eval`
    runs it (frozen graphs, the encoder's convolutions in the precision the policy trained in),
    timed on one core (as an evaluation worker runs it) and on all of the process's cores; the
    float32 figure on one core, from the same run, is the comparison. On a GPU (the context's device) the
    networks run there and each timing waits for the device."""
    import torch

    from srg.camera import expose
    from srg.device import describe, inference_precision, resolve_device, resolve_precision, synchronize, to_device
    from srg.perception import build_depth, build_detector
    from srg.perception.grasp import grasp_pose_from_box
    from srg.policy.observations import rgb_tensor
    from srg.rollout import policy_depth_stream
    from srg.sim.scene import Intrinsics
    from srg.train import setup_training
    from srg.training_kit import PhaseClock, untimed
    from srg.variants import PAPER_ORDER, VARIANTS

    preset, layout, device = ctx.preset, ctx.layout, resolve_device(ctx.device)
    machine = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    cores = _pin_to_one_core()
    torch.set_num_threads(1)
    perception_dir = layout.perception(sim, task)
    result = {"bench": "policy", "preset": preset.name, "sim": sim, "cores": cores, "torch_threads": 1,
              "all_cores": machine,
              "training_precision": resolve_precision(preset.policy.precision, device),
              "inference_precision": inference_precision(resolve_precision(preset.policy.precision, device), device),
              "batch": preset.policy.batch, "control_period_ms": 100.0,
              "full_chunk_target_ms": {"one_core": 65.0, "all_cores": 50.0}, **describe(device), "variants": {}}
    for name in variants or [v for v in PAPER_ORDER if v in VARIANTS]:
        v = VARIANTS.get(name)
        run = setup_training(v, preset, layout.demos(sim, task), device=device)
        run.step(0)
        step_ms = _median_ms(lambda: run.step(0), train_steps)  # .item() of the loss waits for the device
        policy = run.policy.eval()
        adapter = policy.adapter()
        reads = v.reads
        depth = build_depth(reads.depth_provider, perception_dir, device=str(device)) if reads.depth_provider else None
        detector = build_detector(reads.prompt_provider, perception_dir, device=str(device)) \
            if reads.prompt_provider else None
        depth_cameras, estimated_cameras = policy_depth_stream(policy, reads), reads.estimated_cameras
        ep = run.data.episodes[0]
        H, W = ep["front_rgb"].shape[1:3]
        fx, fy, cx, cy = ep["intrinsics"][0]
        K = Intrinsics(fx, fy, cx, cy, W, H)

        def infer(clock=untimed):
            with clock("sensor"):
                sensor_rng = np.random.default_rng(1)
                frames = to_device({c: rgb_tensor(expose(ep[f"{c}_rgb"][0], 100, sensor_rng))[None]
                                    for c in ("front", "wrist")}, device)
            est, prompt = {}, None
            with clock("depth"):
                if depth is not None:  # as PolicyRunner: the depth stream's cameras, and front for a prompt
                    est = {c: depth.estimate(frames[c], [c]) for c in estimated_cameras}
            with clock("detector"):
                if detector is not None:
                    det = detector.detect(frames["front"], est["front"], (0,))
                    box = det.boxes[0] if det.detected[0] else ep["grasp_boxes"][0, 0]
                    prompt = grasp_pose_from_box(box, est["front"][0, 0].cpu().numpy(), K, ep["front_extrinsics"])[None]
            with clock("adapter"):
                obs = adapter(rgb=frames, ee_pose=ep["ee_pose"][:1], gripper=ep["gripper"][:1], prompt=ep["prompt"],
                              depth={c: est[c] for c in depth_cameras}, grasp_prompt=prompt)
                # (1, To, ...): the previous step's observation is cached in a rollout
                history = {k: torch.stack([x, x], dim=1) for k, x in obs.items() if k != "prompt_id"}
                history = to_device({**history, "prompt_id": obs["prompt_id"]}, device)
            chunk = policy.predict_action_chunk(history, clock=clock)
            synchronize(device)
            return chunk

        def chunk_ms(precision: str) -> float:
            policy.freeze_for_inference(precision)
            infer()  # traces the graphs
            return _median_ms(infer, repeats)  # median: this machine is noisy

        fp32_one_core_ms = chunk_ms("fp32")
        one_core_ms = chunk_ms(result["inference_precision"])
        chunk = infer()
        clock = PhaseClock(device)
        for _ in range(repeats):
            infer(clock)
        by_part = {k: round(1000 * t / repeats, 1) for k, t in clock.seconds.items()}
        # an evaluation worker owns one core; a robot running one policy would give it them all
        if len(machine) > 1:
            os.sched_setaffinity(0, machine)
            torch.set_num_threads(len(machine))
            infer()
            all_cores_ms = _median_ms(infer, repeats)
            _pin_to_one_core()
            torch.set_num_threads(1)
        else:
            all_cores_ms = one_core_ms
        result["variants"][name] = {
            "train_samples_per_s": round(preset.policy.batch / (step_ms / 1000), 2),
            "train_step_ms": round(step_ms, 1),
            "inference_ms_per_chunk": round(one_core_ms, 1),
            "inference_ms_per_chunk_all_cores": round(all_cores_ms, 1),
            "inference_ms_per_chunk_fp32": round(fp32_one_core_ms, 1),
            "inference_ms_by_part": by_part,  # one core, means over the repeats
            "chunk_shape": list(chunk.shape),
            "parameters_m": round(sum(p.numel() for p in policy.parameters()) / 1e6, 2),
        }
    result["provenance"] = provenance(preset=preset.name, sim=sim, task=task)
    return result


def cpu_steal() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs since boot, from /proc/stat (None off Linux). Time a
    hypervisor gave to other guests: on a shared host it slows every figure here, so the benches
    that run long record the share of their own run."""
    try:
        fields = [int(x) for x in open("/proc/stat").readline().split()[1:]]
    except (OSError, ValueError):
        return None
    steal = fields[7] if len(fields) > 7 else 0
    return steal, sum(fields[:8])


def _steal_share(before, after) -> float | None:
    if before is None or after is None or after[1] == before[1]:
        return None
    return round((after[0] - before[0]) / (after[1] - before[1]), 3)


def bench_eval(ctx: RunContext, sim: str = "mujoco", task: str = "pickbig", variant: str = "full",
               trials: int | None = None, exposures: list[float] | None = None, backend: str = "local",
               address: str | None = None, precision: str = "auto") -> dict:
    """Sweep throughput with one and with two spawn workers on the same cells: by default a trained
    model's whole validation sweep (every exposure, the preset's trials at each), as `make table1`
    runs it. Episodes per minute on the wall clock of the whole sweep (the parent's model check,
    workers' start-up and first episodes included: the figure the targets are on), and after each
    worker's first episode (steady state); and where an episode's time goes (from the one-worker
    run). With `backend="ray"`, the same cells once more on two Ray actors (a local Ray, or the
    cluster at `address`), beside the two-worker local pool, and whether its rows are the pool's.
    `precision`: the policy's graphs (auto: as a sweep runs them)."""
    import tempfile

    from srg.cluster import check_backend
    from srg.eval import sweep
    from srg.exposures import EXPOSURES_MS
    from srg.store import read_rows

    check_backend(backend)
    preset, device = ctx.preset, ctx.device
    trials = trials or preset.eval.trials
    exposures = list(exposures or EXPOSURES_MS)  # as `srg eval --exposures` parses them
    episodes = trials * len(exposures)
    result = {"bench": "eval", "preset": preset.name, "sim": sim, "task": task, "variant": variant,
              "split": "val", "exposures_ms": exposures, "trials": trials, "episodes": episodes,
              "precision_asked": precision,
              "target_two_over_one": 1.9, "workers": {}}
    runs = [("local", 1), ("local", 2)] + ([("ray", 2)] if backend == "ray" else [])
    with tempfile.TemporaryDirectory() as tmp:
        for run_backend, workers in runs:
            out = Path(tmp) / f"{run_backend}{workers}.csv"
            before = cpu_steal()
            r = sweep(task, sim, variant, ctx.with_split("val"), exposures=exposures, trials=trials, workers=workers,
                      out=out, progress=False, backend=run_backend, address=address, precision=precision)
            steal = _steal_share(before, cpu_steal())
            rows = r.pop("seconds_by_part")
            figures = {"episodes_per_minute": round(r["ran"] / r["wall_seconds"] * 60, 2),
                       "steady_episodes_per_minute": r["episodes_per_minute"],
                       "wall_seconds": r["wall_seconds"], "tsr": r["tsr_of_ran"], "cpu_steal": steal}
            if run_backend == "ray":
                same = lambda path: sorted(tuple(sorted((k, v) for k, v in x.items() if k != "wall_seconds"))
                                           for x in read_rows(path))
                result["ray"] = {**figures, "workers": workers, "address": address or "local",
                                 "rows_equal_local": same(out) == same(Path(tmp) / "local2.csv")}
                continue
            result["workers"][str(workers)] = figures
            if workers == 1:
                episode_seconds = sum(float(x["wall_seconds"]) for x in read_rows(out))
                parts = {k: v / episode_seconds for k, v in rows.items()}
                parts["other"] = max(0.0, 1.0 - sum(parts.values()))
                result["share_of_episode_time"] = {k: round(v, 3) for k, v in parts.items()}
                result["seconds_per_episode"] = round(episode_seconds / episodes, 3)
            result["devices"] = r["devices"]
            result["precision"] = sorted({x["precision"] for x in read_rows(out)})
    one, two = (result["workers"][w]["episodes_per_minute"] for w in ("1", "2"))
    result["two_over_one"] = round(two / one, 2)
    one, two = (result["workers"][w]["steady_episodes_per_minute"] for w in ("1", "2"))
    result["two_over_one_steady"] = round(two / one, 2) if one and two else None
    if "ray" in result:
        result["ray_over_local_two_workers"] = round(result["ray"]["episodes_per_minute"] /
                                                     result["workers"]["2"]["episodes_per_minute"], 2)
    result["provenance"] = provenance(preset=preset.name, sim=sim, task=task, variant=variant, device=device)
    return result
