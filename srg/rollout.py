"""The rollout: a trained variant run in its world, one episode at a time.

`PolicyRunner` is the one loop every variant runs through (exposed frames, the variant's depth
and grasp providers, the policy); `run_episode` plays one episode; `ModelSpec` names a model and
its world (picklable, for spawn workers and Ray actors); `build_worker` builds what a worker
holds, and `run_cell` plays one (exposure, trial) cell on it. The sweep (`srg.eval`), its Ray
backend (`srg.cluster`) and the recordings (`srg.recording`) all run episodes through here; this
module imports none of them (a recorder is handed in).

Trial i of a split starts from seed `trial_seed(i, split)`, the same scene and sensor-noise
stream for every variant, training seed and exposure.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srg.context import EvalError, trial_seed
from srg.policy.observations import rgb_tensor

# ------------------------------------------------------------------------------ the rollout


def policy_depth_stream(policy, reads) -> tuple[str, ...]:
    """The cameras the policy's depth stream reads, as its checkpoint was built; an error where
    that is not what its variant declares (`Variant.reads`: a checkpoint of another variant)."""
    enc = policy.cfg.encoder
    stream = tuple(enc.depth_cameras) if enc.use_depth else ()
    if stream != reads.depth_stream:
        raise EvalError(f"the checkpoint's depth stream reads {stream or 'no camera'}, its variant declares "
                        f"{reads.depth_stream or 'no camera'}: a checkpoint of another variant?")
    return stream


class PolicyRunner:
    """A trained variant as it runs on the robot: each step's exposed frames go through the
    variant's evaluation depth provider and grasp detector (6-DoF conversion, optional Kalman
    smoothing) into the policy's observation; `act` returns the next action."""

    def __init__(self, variant, policy, task, perception_dir: Path, precision: str | None = None,
                 device: str = "cpu"):
        import torch

        from srg.device import inference_precision, resolve_device
        from srg.perception import build_depth, build_detector
        from srg.perception.grasp import GraspPromptSmoother

        self.torch = torch
        self.device = resolve_device(device)
        # the frozen graphs, in the precision the policy trained in where the device runs it
        # natively, unless `precision` says otherwise (DiffusionPolicy.freeze_for_inference)
        self.variant, self.task = variant, task
        self.precision = precision or inference_precision(policy.trained_precision, self.device)
        self.policy = policy.to(self.device).freeze_for_inference(self.precision)
        self.adapter = policy.adapter()
        reads = variant.reads
        self.depth_cameras, self.estimated_cameras = policy_depth_stream(self.policy, reads), reads.estimated_cameras
        self.depth = build_depth(reads.depth_provider, perception_dir, device=str(self.device)) \
            if reads.depth_provider else None
        self.detector = build_detector(reads.prompt_provider, perception_dir, device=str(self.device)) \
            if reads.prompt_provider else None
        self.smoother = GraspPromptSmoother() if reads.smooth_prompt else None
        self.needs_segmentation = reads.prompt_provider == "oracle"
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
            **{f"grasps_failed_{why}": n for why, n in info["grasp_failures"].items()},
            "air_closes": info["air_closes"], "steps": info["steps"], "sim_seconds": round(info["sim_seconds"], 3),
            "wall_seconds": round(time.perf_counter() - t0, 3), "end_reason": info["end_reason"],
            "device": str(runner.device), "precision": runner.precision,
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
    precision: str = ""  # the policy's graphs in this precision ("": `inference_precision`'s choice)


def build_runner(spec: ModelSpec, device: str = "cpu") -> PolicyRunner:
    """The model of a sweep as a worker runs it: the policy and the perception models it reads,
    on `device`."""
    from srg.tasks import TASKS
    from srg.train import load_policy
    from srg.variants import VARIANTS

    return PolicyRunner(VARIANTS.get(spec.variant), load_policy(Path(spec.checkpoint)), TASKS.get(spec.task),
                        Path(spec.perception_dir), precision=spec.precision or None, device=device)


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


def run_cell(worker: dict, cell: tuple[float, int], recorder=None) -> tuple[float, int, dict]:
    """One cell's episode on a worker of `build_worker`; `recorder` (an
    `srg.recording.EpisodeRecorder`, or None) logs it and is closed here, with the outcome."""
    exposure_ms, trial = cell
    spec = worker["spec"]
    outcome = None
    try:
        outcome = run_episode(worker["env"], worker["runner"], trial_seed(trial, spec.split), exposure_ms, recorder)
    finally:
        if recorder is not None:
            recorder.close(outcome)
    return exposure_ms, trial, outcome


MAX_POOL_RESTARTS = 3  # a worker killed from outside (the OOM killer): its episodes run again
MAX_CELL_FAILURES = 2  # an episode that raises in its worker is tried this often, then the sweep stops
