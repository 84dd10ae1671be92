"""Does a result survive a change of simulator?

    srg eval --sim pybullet --train-sim mujoco ...   # a model swept in the other simulator
    srg bounds --task pickcup --sim pybullet --source-sim mujoco --preset cpu
    srg pixels --task pickcup --preset cpu
    srg report --crosssim --preset cpu               # results/<preset>/crosssim.{md,csv} and crosssim/

The evidence, each from its own file, read by the report:

- Table 1's claims (`srg.claims.CLAIMS`) checked on each simulator's own table, side by side:
  whether each verdict is the same in both simulators.

- The cross-simulator sweeps: every model trained in one simulator evaluated in the other, on
  the same test trials (the same scenes: a trial's seed fixes the placement in both), its rows
  in the evaluating simulator's episodes.csv with `train_sim` set. The drop of a model from its
  own simulator to the other is paired over those trials and over its training seeds (the same
  checkpoints: `srg.stats.paired_difference(..., same_models=True)`), and
  the paper's argument (spatial inputs generalise) predicts the full model drops least: a
  claim checked with the difference of drops (`srg.stats.paired_contrast`). Beside each drop,
  how the model's episodes ended in both simulators (end reasons, grasp attempts and closes on
  air per episode): a drop to the time limit and one to the object thrown off the table are
  different failures.
- Whether the two simulators rank the variants alike (each variant trained and evaluated in
  one simulator against the same in the other), with the real-to-sim literature's metrics
  (SimplerEnv): Pearson r of the variants' AVG TSR, and MMRV, the mean over variants of the
  largest TSR gap (in the reference simulator, the first by name) to a variant whose order the
  other simulator flips; per task and over all cells, with percentile bootstrap intervals over
  scenes (scipy.stats.bootstrap, the trials of each task resampled). And whether each
  variant's exposure curve keeps its shape: the Pearson r of its ten TSR rates in one simulator
  with the same in the other, paired over the trials, and where each curve peaks (with the share
  of the trials' bootstrap resamples that peak there too, srg.stats.peak_support). Every r is
  corrected for the trials' noise, which pulls an observed r toward 0 (srg.stats).
- Floor and ceiling per task and simulator pair (`srg bounds`, results/<preset>/<sim>/bounds.csv),
  as RoboVerse's benchmark places its policies: the expert's demonstration of each test seed,
  recorded in the source simulator, replayed open loop in the evaluating one (`replay`, the
  ceiling: what the actions alone achieve there) and a policy that holds the demonstration's
  first action (`hold_first`, the floor).
- The simulators' images of the same scenes (`srg pixels`): the mean absolute difference of
  MuJoCo's and PyBullet's frames of each test seed, noise-free at the nominal exposure and
  after the camera sensor model at 100 ms (the same noise stream in both), per camera.
"""

from __future__ import annotations

import csv
import io

import numpy as np

from srg.context import RunContext, trial_seed
from srg.files import read_csv

BOUNDS_FIELDS = ["task", "sim", "source_sim", "policy", "preset", "split", "trial", "seed", "tsr", "grasp_attempts",
                 "grasp_successes", "steps", "end_reason", "git_commit"]
BOUND_POLICIES = ("replay", "hold_first")
BOUNDS_IMAGE_SIZE = (48, 64)  # the bounds' policies never look: the smallest render keeps them cheap
PIXEL_FIELDS = ["task", "sim_a", "sim_b", "split", "trial", "seed", "camera", "nominal_mad", "exposed_mad",
                "exposure_ms"]
PIXEL_EXPOSURE_MS = 100.0


class CrossSimError(ValueError):
    pass


def expert_actions(env, seed: int) -> tuple[list[np.ndarray], dict]:
    """The expert's episode of `seed` in `env` (its actions and outcome), with the expert's
    random stream of `srg expert` and the demonstrations."""
    env.reset(seed=seed)
    expert = env.task.expert(np.random.default_rng(np.random.SeedSequence([seed, 31])))
    expert.reset(env.backend, env.initial_state.target)
    actions = []
    while True:
        action = np.asarray(expert.act(env.backend), np.float64)
        actions.append(action)
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return actions, info


def play_open_loop(env, seed: int, actions: list[np.ndarray]) -> dict:
    """`actions` in order from the scene of `seed`, the last one held once they run out, until
    the episode ends."""
    env.reset(seed=seed)
    step = 0
    while True:
        _, _, terminated, truncated, info = env.step(actions[min(step, len(actions) - 1)])
        step += 1
        if terminated or truncated:
            return info


def bounds(task: str, sim: str, source_sim: str, ctx: RunContext, trials: int | None = None,
           progress: bool = True) -> dict:
    """The floor and ceiling of `task` in `sim` from the demonstrations of `source_sim` on the
    trials of the context's split: one row per (policy, trial) appended to `Layout.bounds(sim)`,
    skipping the rows already there (a killed run resumes)."""
    from tqdm import tqdm

    from srg.env import make_env
    from srg.provenance import git_commit
    from srg.sim import SIMULATORS
    from srg.store import append_row
    from srg.tasks import TASKS

    TASKS.get(task), SIMULATORS.get(sim), SIMULATORS.get(source_sim)
    preset, layout, split = ctx.preset, ctx.layout, ctx.split
    trials = int(trials if trials is not None else preset.eval.trials)
    out = layout.bounds(sim)
    done = {(r["policy"], int(r["trial"])) for r in read_csv(out)
            if (r["task"], r["source_sim"], r["preset"], r["split"]) == (task, source_sim, preset.name, split)}
    left = [t for t in range(trials) if any((p, t) not in done for p in BOUND_POLICIES)]
    summary = {"task": task, "sim": sim, "source_sim": source_sim, "split": split, "trials": trials,
               "out": str(out), "ran": 0}
    if not left:
        return summary
    make = lambda s: make_env(task, s, image_size=BOUNDS_IMAGE_SIZE, max_steps=preset.eval.max_steps or None)
    source = make(source_sim)
    target = source if source_sim == sim else make(sim)
    commit = git_commit()
    try:
        for trial in tqdm(left, desc=f"bounds {task} {source_sim}->{sim}", unit="trial", disable=not progress):
            seed = trial_seed(trial, split)
            actions, _ = expert_actions(source, seed)
            for policy in BOUND_POLICIES:
                if (policy, trial) in done:
                    continue
                info = play_open_loop(target, seed, actions if policy == "replay" else actions[:1])
                append_row(out, {"task": task, "sim": sim, "source_sim": source_sim, "policy": policy,
                                 "preset": preset.name, "split": split, "trial": trial, "seed": seed,
                                 "tsr": info["tsr"], "grasp_attempts": info["grasp_attempts"],
                                 "grasp_successes": info["grasp_successes"], "steps": info["steps"],
                                 "end_reason": info["end_reason"], "git_commit": commit}, BOUNDS_FIELDS)
                summary["ran"] += 1
    finally:
        source.close()
        if target is not source:
            target.close()
    return summary


def pixel_difference(task: str, ctx: RunContext, trials: int | None = None,
                     sims: tuple[str, str] | None = None) -> dict:
    """The two simulators' first frames of the trials of the context's split, compared pixel by pixel (mean
    absolute difference of the 8-bit images, per camera), noise-free at the nominal exposure
    and after the sensor model at PIXEL_EXPOSURE_MS; written whole to `Layout.pixels(task)`."""
    from srg.env import make_env
    from srg.files import write_text_atomic
    from srg.sim import SIMULATORS

    preset, layout, split = ctx.preset, ctx.layout, ctx.split
    sims = tuple(sims or SIMULATORS.names())
    if len(sims) != 2:
        raise CrossSimError(f"the pixel comparison takes two simulators, got {', '.join(sims)}")
    trials = int(trials if trials is not None else preset.eval.trials)
    envs = {s: make_env(task, s, image_size=preset.image_size) for s in sims}
    rows = []
    try:
        for trial in range(trials):
            seed = trial_seed(trial, split)
            frames = {}
            for exposure in (None, PIXEL_EXPOSURE_MS):
                frames[exposure] = {s: envs[s].reset(seed=seed, options={"exposure_ms": exposure})[0] for s in sims}
            for cam in ("front", "wrist"):
                mad = {e: float(np.abs(f[sims[0]][f"{cam}_rgb"].astype(np.float32)
                                       - f[sims[1]][f"{cam}_rgb"].astype(np.float32)).mean())
                       for e, f in frames.items()}
                rows.append({"task": task, "sim_a": sims[0], "sim_b": sims[1], "split": split, "trial": trial,
                             "seed": seed, "camera": cam, "nominal_mad": round(mad[None], 3),
                             "exposed_mad": round(mad[PIXEL_EXPOSURE_MS], 3), "exposure_ms": PIXEL_EXPOSURE_MS})
    finally:
        for env in envs.values():
            env.close()
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, PIXEL_FIELDS)
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(layout.pixels(task), text.getvalue())
    means = {cam: {k: round(float(np.mean([r[k] for r in rows if r["camera"] == cam])), 2)
                   for k in ("nominal_mad", "exposed_mad")} for cam in ("front", "wrist")}
    return {"task": task, "sims": list(sims), "trials": trials, "out": str(layout.pixels(task)), "mean": means}
