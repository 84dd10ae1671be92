"""Evaluation episodes as rerun recordings (`.rrd`): what the policy saw and did, step by step.

    srg eval ... --record 2                      # the first 2 trials of every exposure, beside episodes.csv
    srg viz --episode pickcup,mujoco,full,100,3  # one episode re-run from its seed
    rerun results/cpu/mujoco/recordings/pickcup/full/val-100ms-trial003.rrd

On the `step` timeline (one per 10 Hz control step) a recording holds:
  cameras/front/rgb, cameras/wrist/rgb   the images after the camera sensor model, as the policy gets them
  cameras/front/depth (and wrist)       the variant's estimated depth, where it estimates one (at most
                                         DEPTH_MAX_WIDTH pixels wide)
  cameras/front/rgb/grasp_box            the detector's oriented box of the prompted object
  world/objects                          the objects on the table at the start (the target green)
  world/tcp                              the TCP trajectory so far, in the robot base frame (metres)
  world/grasp_prompt                     the 6-DoF grasp prompt: its position and closing axis
  world/action_chunk                     the positions of the action chunk the policy last predicted
  gripper/opening, gripper/command       finger opening (m) and the commanded close (0/1)
  events                                 grasp attempts, grasps, the end of the episode (success or why not)
and, static, `episode`: the model, seed, exposure and outcome as text.

A recording is written to a temporary file and renamed once the episode ends, so a file under
its name is always a whole episode.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from srg.context import RunContext

APPLICATION_ID = "srg"
DEPTH_UNITS_PER_METRE = 1000  # depth logged as uint16 millimetres: half of float32's bytes
# Depth is logged at most this wide (area-averaged): at the cpu preset's 160 px, two cameras'
# full depth would make a 10 s episode ~7 MiB, at 80 px ~2 MiB with the images
DEPTH_MAX_WIDTH = 80
JPEG_QUALITY = 85


def recording_path(episodes_csv: Path, model: dict, split: str, exposure_ms: float, trial: int) -> Path:
    """Where an episode's recording lives: under recordings/ beside the episodes.csv its row is in,
    by task and model (`<variant>`, `_trained-<sim>` for a cross-simulator model, `_seed-N` for
    training seed N > 0)."""
    from srg.exposures import exposure_text

    run = model["variant"]
    if model.get("train_sim") and model["train_sim"] != model["sim"]:
        run += f"_trained-{model['train_sim']}"
    if int(model.get("train_seed") or 0):
        run += f"_seed-{int(model['train_seed'])}"
    name = f"{split}-{exposure_text(exposure_ms)}ms-trial{int(trial):03d}.rrd"
    return Path(episodes_csv).parent / "recordings" / model["task"] / run / name


def viewer_layout():
    """How the viewer lays a recording out when it opens: the cameras on the left (the front
    image with the detector's box, its estimated depth, the wrist image), the 3D scene, the
    gripper and the events on the right."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial2DView(origin="cameras/front/rgb", name="front (sensor model) + grasp box"),
                         rrb.Spatial2DView(origin="cameras/front/depth", name="front: estimated depth"),
                         rrb.Spatial2DView(origin="cameras/wrist/rgb", name="wrist (sensor model)")),
            rrb.Vertical(rrb.Spatial3DView(origin="world", name="TCP, grasp prompt, action chunk"),
                         rrb.TimeSeriesView(origin="gripper", name="gripper"),
                         rrb.TextLogView(origin="events", name="events"),
                         row_shares=[3, 1, 1]),
            column_shares=[2, 3]),
        collapse_panels=True)


class EpisodeRecorder:
    """Logs one episode to `path` (through a temporary file, renamed by `close`)."""

    def __init__(self, path: Path, description: dict):
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.path.with_name(self.path.name + f".tmp{os.getpid()}")
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=self.path.stem)
        self.rec.save(str(self.tmp), default_blueprint=viewer_layout())
        self.description = dict(description)
        self.tcp: list[np.ndarray] = []
        self.counts = {"grasp_attempts": 0, "grasp_successes": 0}
        self.chunk_index = None

    def log_scene(self, env) -> None:
        """The objects on the table where the episode starts (the target marked), in 3D."""
        rr = self.rr
        names = list(env.initial_state.present)
        points = np.array([env.backend.body_pose(n)[0] for n in names])
        target = env.initial_state.target
        self.rec.set_time("step", sequence=0)
        self.rec.log("world/objects", rr.Points3D(points, radii=0.012, labels=names,
                                                  colors=[(60, 220, 90) if n == target else (170, 170, 170)
                                                          for n in names]))

    def log_step(self, step: int, obs: dict, trace: dict, action: np.ndarray, info: dict) -> None:
        """The observation the policy acted on at `step`, what its runner made of it (`trace`:
        PolicyRunner.trace), the action it sent, and the events the step ended with."""
        rr, rec = self.rr, self.rec
        rec.set_time("step", sequence=int(step))
        for cam in ("front", "wrist"):
            rec.log(f"cameras/{cam}/rgb", rr.Image(np.ascontiguousarray(obs[f"{cam}_rgb"])).compress(JPEG_QUALITY))
        for cam, depth in trace.get("depth", {}).items():
            depth = np.asarray(depth, np.float32)
            factor = -(-depth.shape[1] // DEPTH_MAX_WIDTH)
            if factor > 1:
                import cv2

                size = (depth.shape[1] // factor, depth.shape[0] // factor)
                depth = cv2.resize(depth, size, interpolation=cv2.INTER_AREA)
            mm = np.clip(depth * DEPTH_UNITS_PER_METRE, 0, 65535).astype(np.uint16)
            rec.log(f"cameras/{cam}/depth", rr.DepthImage(mm, meter=DEPTH_UNITS_PER_METRE))
        box = trace.get("box")
        if box is not None:
            from srg.perception.grasp import box_corners

            corners = box_corners(box)
            rec.log("cameras/front/rgb/grasp_box", rr.LineStrips2D([np.vstack([corners, corners[:1]])],
                                                                   colors=[(255, 60, 200)]))
        else:
            rec.log("cameras/front/rgb/grasp_box", rr.Clear(recursive=False))
        self.tcp.append(np.asarray(obs["ee_pose"][:3], np.float32))
        rec.log("world/tcp", rr.LineStrips3D([np.stack(self.tcp)], colors=[(80, 160, 255)]))
        prompt = trace.get("prompt")
        if prompt is not None and np.any(prompt):
            from srg.geometry import quat_to_matrix

            p = np.asarray(prompt, np.float64)
            axis = quat_to_matrix(p[3:7])[:, 0] * max(float(p[7]), 0.01) / 2  # the closing axis, half the width
            rec.log("world/grasp_prompt", rr.Arrows3D(origins=[p[:3] - axis], vectors=[2 * axis],
                                                      colors=[(255, 60, 200)]))
        chunk = trace.get("chunk")
        if chunk is not None and trace.get("chunk_index") != self.chunk_index:  # logged once per chunk
            self.chunk_index = trace.get("chunk_index")
            rec.log("world/action_chunk", rr.Points3D(np.asarray(chunk)[:, :3], colors=[(255, 170, 0)], radii=0.004))
        rec.log("gripper/opening", rr.Scalars([float(obs["gripper"][0])]))
        rec.log("gripper/command", rr.Scalars([float(action[7] >= 0.5)]))
        for key, event in (("grasp_attempts", "grasp attempt"), ("grasp_successes", "grasp")):
            if int(info.get(key, 0)) > self.counts[key]:
                self.counts[key] = int(info[key])
                rec.log("events", rr.TextLog(event, level=rr.TextLogLevel.INFO))

    def close(self, outcome: dict | None) -> Path | None:
        """End the recording with the episode's outcome and put it under its name (None: the
        episode did not finish, and nothing is kept)."""
        rr, rec = self.rr, self.rec
        if outcome is not None:
            ok = bool(outcome.get("tsr"))
            rec.log("events", rr.TextLog(f"{'success' if ok else 'failure'}: {outcome.get('end_reason')}",
                                         level=rr.TextLogLevel.INFO if ok else rr.TextLogLevel.WARN))
            text = json.dumps({**self.description, **{k: v for k, v in outcome.items() if not k.startswith("_")}},
                              indent=1, default=str)
            rec.log("episode", rr.TextDocument(text, media_type=rr.MediaType.TEXT), static=True)
        rec.flush()
        rec.disconnect()
        if outcome is None:
            self.tmp.unlink(missing_ok=True)
            return None
        os.replace(self.tmp, self.path)
        return self.path


def read_recording(path: Path) -> dict:
    """A recording read back with rerun's own loader: {entity path: number of rows logged}."""
    from rerun.chunk import RrdReader

    counts: dict[str, int] = {}
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + chunk.num_rows
    return counts


def parse_episode(text: str) -> tuple[str, str, str, float, int]:
    """`task,sim,variant,exposure,trial` (as `srg viz --episode` takes it), each part checked."""
    from srg.exposures import canonical_exposure
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS
    from srg.variants import VARIANTS

    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 5:
        raise ValueError(f"--episode takes task,sim,variant,exposure_ms,trial (e.g. pickcup,mujoco,full,100,3), "
                         f"got {text!r}")
    task, sim, variant, exposure, trial = parts
    TASKS.get(task), SIMULATORS.get(sim), VARIANTS.get(variant)
    try:
        exposure_ms, trial_index = canonical_exposure(exposure), int(trial)
    except ValueError as e:
        raise ValueError(f"--episode {text!r}: {e}") from None
    if trial_index < 0:
        raise ValueError(f"--episode {text!r}: a trial is a whole number >= 0")
    return task, sim, variant, exposure_ms, trial_index


def cell_recorder(spec, exposure_ms: float, trial: int) -> "EpisodeRecorder | None":
    """The recorder of a sweep's cell (`srg.rollout.ModelSpec` `spec`), beside its episodes.csv,
    when its trial is among the spec's recorded ones (`srg eval --record N`); else None."""
    if trial >= spec.record_trials:
        return None
    model = dict(task=spec.task, sim=spec.sim, train_sim=spec.train_sim, variant=spec.variant,
                 train_seed=spec.train_seed)
    return EpisodeRecorder(recording_path(Path(spec.episodes_out), model, spec.split, exposure_ms, trial),
                           {**model, "preset": spec.preset, "split": spec.split, "exposure_ms": exposure_ms,
                            "trial": trial, "checkpoint": spec.checkpoint})


def record_episode(episode: str, ctx: RunContext, train_sim: str | None = None, train_seed: int = 0,
                   out: Path | None = None) -> dict:
    """Re-run one evaluation episode of the context's split from its seed, on its device (one
    torch thread, as a sweep's worker runs it), and write its recording; says whether the outcome agrees with the episode's logged row."""
    import torch

    from srg.context import trial_seed
    from srg.exposures import exposure_text
    from srg.rollout import ModelSpec, build_worker, run_episode
    from srg.store import model_key, model_rows, read_rows

    task, sim, variant, exposure_ms, trial = parse_episode(episode)
    preset, layout, split, device = ctx.preset, ctx.layout, ctx.split, ctx.device
    train_sim = train_sim or sim
    checkpoint = layout.checkpoint(train_sim, preset.training_tasks(task), variant, seed=train_seed)
    if not checkpoint.exists():
        raise FileNotFoundError(f"no trained model at {checkpoint}; train it with `srg train --task {task} --sim "
                                f"{train_sim} --variant {variant} --preset {preset.name}`")
    episodes = layout.episodes(sim)
    spec = ModelSpec(task, sim, train_sim, variant, preset.name, split, str(checkpoint),
                     str(layout.perception(train_sim, preset.perception_tasks(task))), preset.image_size, (device,),
                     preset.eval.max_steps, train_seed)
    model = dict(task=task, sim=sim, train_sim=train_sim, variant=variant, train_seed=train_seed)
    path = Path(out) if out else recording_path(episodes, model, split, exposure_ms, trial)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a sweep worker's thread count: the same episode as its row's
    try:
        worker = build_worker(spec, device)
        recorder = EpisodeRecorder(path, {**model, "preset": preset.name, "split": split, "exposure_ms": exposure_ms,
                                          "trial": trial, "checkpoint": str(checkpoint)})
        outcome = None
        try:
            outcome = run_episode(worker["env"], worker["runner"], trial_seed(trial, split), exposure_ms, recorder)
        finally:
            recorder.close(outcome)
    finally:
        torch.set_num_threads(threads)
    outcome.pop("_timings", None)
    logged = [r for r in model_rows(read_rows(episodes), model_key(task, sim, variant, preset.name, train_sim, train_seed))
              if r["split"] == split and r["exposure_ms"] == exposure_text(exposure_ms) and int(r["trial"]) == trial]
    agrees = None
    if logged:
        keys = ("tsr", "steps", "end_reason", "grasp_attempts", "grasp_successes")
        agrees = all(str(logged[-1][k]) == str(outcome[k]) for k in keys)
    return {"recording": str(path), "bytes": path.stat().st_size, "outcome": outcome,
            "logged_row_agrees": agrees}
