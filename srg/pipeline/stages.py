"""srg's goals as stage graphs: demos, perception models and their evaluation, trainings,
sweeps, cross-simulator sweeps, bounds, pixels, strips and reports, each stage one `srg`
command whose `done()` asks the module that writes its outputs; `run_pipeline` plans and runs
one goal (`srg pipeline table1|crosssim|demos|perception|strips`).
"""

from __future__ import annotations

import itertools
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from srg.context import RunContext
from srg.layout import Layout, tasks_key
from srg.pipeline.events import estimate_seconds, read_event_log
from srg.pipeline.scheduler import PipelineError, Scheduler, Stage, plan


@dataclass(frozen=True)
class SweepBackend:
    """Where the sweep stages run their episodes: spawn workers on the cores the scheduler
    grants (`local`), or Ray actors on a cluster (`ray`: the stage holds one local core, for
    its driver, and runs `workers` actors, by default the preset's `[eval] workers`)."""

    name: str = "local"
    address: str | None = None
    workers: int | None = None

    def args(self, granted: int) -> list[str]:
        if self.name == "local":
            return ["--workers", str(granted)]
        return ["--backend", "ray", *(["--address", self.address] if self.address else []),
                "--workers", str(self.workers or granted)]

    def cores(self, preset) -> tuple[int, int]:
        return (1, max(1, preset.eval.workers)) if self.name == "local" else (1, 1)


def _srg(*args: str) -> list[str]:
    return [sys.executable, "-m", "srg", *args]


def _demos_done(layout: Layout, sim: str, task: str, episodes: int) -> Callable[[], bool]:
    def done() -> bool:
        from srg.data.demos import read_manifest

        folder = layout.demos(sim, task)
        rows = read_manifest(folder)
        return len({int(r["episode"]) for r in rows}) >= episodes and all((folder / r["file"]).exists() for r in rows)
    return done


def _perception_eval_done(layout: Layout, sim: str, task: str, kind: str, models: Path) -> Callable[[], bool]:
    """The results file exists and describes the weights on disk: the hash it recorded matches
    them, or (a file written before it recorded one) it is newer than them. Without the weights
    the committed results are taken as they are."""
    def done() -> bool:
        from srg.perception import weights_files
        from srg.perception.evaluate import weights_hash

        csv_path = layout.perception_results(sim, task, kind)
        if not csv_path.exists():
            return False
        weights = weights_files("student", "learned" if kind == "grasp" else None, models)
        if not all(w.exists() for w in weights):
            return True
        meta_path = csv_path.with_suffix(".json")
        try:
            meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        except ValueError as e:
            raise PipelineError(f"{meta_path}: not readable JSON ({e}); run `srg perception eval` again") from None
        if "weights_hash" in meta:
            return meta["weights_hash"] == weights_hash(kind, models)
        return all(csv_path.stat().st_mtime > w.stat().st_mtime for w in weights)
    return done


def _train_progress(layout: Layout, sim: str, task: str | Sequence[str], variant: str, steps: int, seed: int):
    def progress() -> tuple[int, int]:
        from srg.train import logged_steps

        return logged_steps(layout.policy_run(sim, task, variant, seed)), steps
    return progress


def _sweep_state(ctx: RunContext, sim: str, task: str, variant: str, seed: int, train_sim: str | None = None):
    """(done, progress) of one model's test sweep in `sim` (the model trained in `train_sim`,
    by default `sim` itself): done when every cell is written and, where the model is on disk,
    by it (`srg eval --check`'s test)."""
    from srg.exposures import EXPOSURES_MS

    test = ctx.with_split("test")
    preset, layout = ctx.preset, ctx.layout
    cells = len(EXPOSURES_MS) * preset.eval.trials

    def done() -> bool:
        from srg.eval import missing_cells, stale_rows

        return not (missing_cells(task, sim, variant, test, train_seed=seed, train_sim=train_sim)
                    or stale_rows(task, sim, variant, test, train_seed=seed, train_sim=train_sim))

    def progress() -> tuple[int, int]:
        from srg.store import model_key, model_rows, read_rows

        rows = model_rows(read_rows(layout.episodes(sim)),
                          model_key(task, sim, variant, preset.name, train_sim=train_sim, train_seed=seed))
        return min(sum(r["split"] == "test" for r in rows), cells), cells

    return done, progress


def table1_stages(ctx: RunContext, sims: Sequence[str], tasks: Sequence[str], variants: Sequence[str], cores: int,
                  backend: SweepBackend = SweepBackend(),
                  allow_other_recording: bool = False) -> tuple[list[Stage], dict[str, list[str]]]:
    """Every stage of Table 1 for these simulators, tasks and variants, and the targets of each
    make goal (`table1`, `demos`, `perception`); the stages that run networks run them on the
    context's device (`srg ... --device`); `allow_other_recording` lets a training learn from
    another demo recording than its peers (`srg train --allow-other-recording`)."""
    from srg.perception import DEPTH_WEIGHTS, DETECTOR_WEIGHTS
    from srg.variants import VARIANTS, in_paper_order

    preset, layout = ctx.preset, ctx.layout
    dev = ["--device", ctx.device]
    stages: list[Stage] = []
    targets: dict[str, list[str]] = {"table1": [], "demos": [], "perception": []}
    # a policy or perception models trained over several tasks (`train_tasks`) need all their
    # demos, even those of tasks not asked for here
    with_demos = list(dict.fromkeys([*tasks, *(t for task in tasks for t in (*preset.training_tasks(task),
                                                                             *preset.perception_tasks(task)))]))
    for sim in sims:
        sweeps = []
        for task in with_demos:
            demos = f"demos {sim}/{task}"
            stages.append(Stage(demos, "demos", lambda n, at=["--task", task, "--sim", sim, *ctx.cli_args()]:
                                _srg("demos", *at), done=_demos_done(layout, sim, task, preset.data.demos_per_task)))
            targets["demos"].append(demos)
        for task in tasks:
            at = ["--task", task, "--sim", sim, *ctx.cli_args()]
            where = f"{sim}/{task}"
            demos = tuple(f"demos {sim}/{t}" for t in preset.training_tasks(task))
            # the perception models this task reads: its own, or those trained over several tasks
            # (`[perception] train_tasks`), one training for all of them
            seen_by = preset.perception_tasks(task)
            models = layout.perception(sim, seen_by)
            perception = {}
            for kind, weights, action in (("depth", DEPTH_WEIGHTS["student"], "train-depth"),
                                          ("grasp", DETECTOR_WEIGHTS["learned"], "train-grasp")):
                name = f"perception {sim}/{tasks_key(seen_by)}/{kind}"
                path = models / weights
                if name not in {s.name for s in stages}:
                    stages.append(Stage(name, "perception",
                                        lambda n, at=at, action=action: _srg("perception", action, *at, *dev,
                                                                             "--threads", str(n)),
                                        deps=tuple(f"demos {sim}/{t}" for t in seen_by),
                                        done=lambda path=path: path.exists(), cores=(1, cores)))
                perception[kind] = name
            for kind, deps in (("depth", (perception["depth"],)), ("grasp", (perception["depth"], perception["grasp"]))):
                name = f"perception-eval {where}/{kind}"
                stages.append(Stage(name, "perception-eval",
                                    lambda n, at=at, kind=kind: _srg("perception", "eval", "--kind", kind, *at,
                                                                     *dev, "--threads", str(n)),
                                    deps=(f"demos {where}", *deps),
                                    done=_perception_eval_done(layout, sim, task, kind, models), cores=(1, cores)))
                targets["perception"].append(name)
                targets["table1"].append(name)
            for order, v in enumerate(in_paper_order(variants)):
                reads = tuple(perception[kind] for kind in VARIANTS.get(v).reads.trained_perception)
                for seed in range(preset.swept_seeds(task, v)):
                    sweeps.append(_model_stages(stages, ctx, [*at, *dev], sim, task, v, seed, order,
                                                cores, demos, reads, backend, allow_other_recording))
        report = f"report {sim}"
        stages.append(Stage(report, "report", lambda n, sim=sim: _srg("report", *ctx.cli_args(), "--sim", sim),
                            deps=tuple(sweeps)))
        targets["table1"].append(report)
    return stages, targets


def _model_stages(stages: list[Stage], ctx: RunContext, at: list[str], sim: str, task: str, variant: str,
                  seed: int, order: int, cores: int, train_deps: tuple[str, ...], sweep_deps: tuple[str, ...],
                  backend: SweepBackend = SweepBackend(), allow_other_recording: bool = False) -> str:
    """Add the training and the test sweep of one model (variant, training seed) to `stages`;
    returns the sweep's name. A policy trained over several tasks is one training, which the
    sweeps of all of them wait for."""
    preset, layout = ctx.preset, ctx.layout
    trained_on = preset.training_tasks(task)
    run = layout.policy_run(sim, trained_on, variant, seed)
    suffix = f"/{variant}" + (f"/seed-{seed}" if seed else "")
    label = f"{sim}/{task}{suffix}"
    seed_args = ["--train-seed", str(seed)] if seed else []
    train = f"train {sim}/{tasks_key(trained_on)}{suffix}"

    def train_cmd(n):
        resume = ["--resume"] if (run / "checkpoint.pt").exists() else []
        other = ["--allow-other-recording"] if allow_other_recording else []
        return _srg("train", *at, "--variant", variant, *seed_args, "--threads", str(n), *resume, *other)

    def checkpointed() -> tuple[int, int]:
        from srg.train import trained_steps

        return trained_steps(run), preset.policy.steps

    def trained() -> bool:
        steps, of = checkpointed()
        return steps >= of

    if train not in {s.name for s in stages}:
        stages.append(Stage(train, "train", train_cmd, deps=train_deps, done=trained, cores=(1, cores),
                            progress=_train_progress(layout, sim, trained_on, variant, preset.policy.steps, seed),
                            kept=checkpointed, order=order))
    done, progress = _sweep_state(ctx, sim, task, variant, seed)
    sweep = f"sweep {label}"
    stages.append(Stage(sweep, "sweep",
                        lambda n: _srg("eval", *at, "--variant", variant, *seed_args, "--split", "test",
                                       *backend.args(n)),
                        deps=(train, *sweep_deps), done=done, cores=backend.cores(preset),
                        progress=progress, order=order))
    return sweep


def strip_stages(ctx: RunContext, sims: Sequence[str], tasks: Sequence[str]) -> list[Stage]:
    return [Stage(f"strip {sim}/{task}", "strip",
                  lambda n, sim=sim, task=task: _srg("exposure-strip", "--task", task, "--sim", sim, *ctx.cli_args(),
                                                     "--out", str(ctx.layout.strip(sim, task))))
            for sim in sims for task in tasks]


def crosssim_stages(stages: list[Stage], ctx: RunContext, sims: Sequence[str], tasks: Sequence[str],
                    variants: Sequence[str], backend: SweepBackend = SweepBackend()) -> list[str]:
    """Add to Table 1's `stages` (which train every model) what the cross-simulator report needs:
    every model swept in each other simulator (a sweep that waits only for its model and the
    perception models it reads, so it runs as soon as the model is trained, beside the model's
    own sweep), the floor and ceiling of every task for each (source, evaluating) simulator
    pair, the simulators' pixel comparison of every task, and the report; returns the targets."""
    from srg.variants import VARIANTS, in_paper_order

    if len(sims) != 2:
        raise PipelineError(f"the cross-simulator goal takes two simulators, got {', '.join(sims) or 'none'} "
                            "(make crosssim SIMS=\"mujoco pybullet\")")
    preset = ctx.preset
    names = {s.name for s in stages}
    deps = [s.name for s in stages if s.kind in ("sweep", "report")]
    for train_sim, sim in itertools.permutations(sims, 2):
        for task in tasks:
            at = ["--task", task, "--sim", sim, "--train-sim", train_sim, *ctx.cli_args(), "--device", ctx.device]
            for order, v in enumerate(in_paper_order(variants)):
                seen_by = tasks_key(preset.perception_tasks(task))
                reads = tuple(f"perception {train_sim}/{seen_by}/{kind}"
                              for kind in VARIANTS.get(v).reads.trained_perception)
                for seed in range(preset.swept_seeds(task, v)):
                    suffix = f"/{v}" + (f"/seed-{seed}" if seed else "")
                    train = f"train {train_sim}/{tasks_key(preset.training_tasks(task))}{suffix}"
                    seed_args = ["--train-seed", str(seed)] if seed else []
                    done, progress = _sweep_state(ctx, sim, task, v, seed, train_sim=train_sim)
                    name = f"crosssim-sweep {sim}/{task}{suffix}/from-{train_sim}"
                    stages.append(Stage(name, "crosssim-sweep",
                                        lambda n, at=at, v=v, seed_args=seed_args: _srg(
                                            "eval", *at, "--variant", v, *seed_args, "--split", "test",
                                            *backend.args(n)),
                                        deps=(train, *(r for r in reads if r in names)), done=done,
                                        cores=backend.cores(preset), progress=progress, order=order))
                    deps.append(name)
    for task in tasks:
        for source, sim in itertools.product(sims, sims):
            name = f"bounds {sim}/{task}/from-{source}"
            stages.append(Stage(name, "bounds", lambda n, task=task, sim=sim, source=source: _srg(
                "bounds", "--task", task, "--sim", sim, "--source-sim", source, *ctx.cli_args()),
                done=_bounds_done(ctx, task, sim, source)))
            deps.append(name)
        name = f"pixels {task}"
        stages.append(Stage(name, "pixels", lambda n, task=task: _srg("pixels", "--task", task, *ctx.cli_args()),
                            done=_pixels_done(ctx, task)))
        deps.append(name)
    report = "report crosssim"
    stages.append(Stage(report, "report", lambda n: _srg("report", "--crosssim", *ctx.cli_args()),
                        deps=tuple(deps)))
    return [report]


def _bounds_done(ctx: RunContext, task: str, sim: str, source: str) -> Callable[[], bool]:
    preset, layout = ctx.preset, ctx.layout

    def done() -> bool:
        from srg.crosssim import BOUND_POLICIES
        from srg.files import read_csv

        have = {(r["policy"], r["trial"]) for r in read_csv(layout.bounds(sim))
                if (r["task"], r["source_sim"], r["preset"], r["split"]) == (task, source, preset.name, "test")}
        return all((pol, str(t)) in have for pol in BOUND_POLICIES for t in range(preset.eval.trials))
    return done


def _pixels_done(ctx: RunContext, task: str) -> Callable[[], bool]:
    preset, layout = ctx.preset, ctx.layout

    def done() -> bool:
        from srg.files import read_csv

        rows = read_csv(layout.pixels(task))
        return {int(r["trial"]) for r in rows if r["split"] == "test"} >= set(range(preset.eval.trials))
    return done


GOALS = ("table1", "demos", "perception", "strips", "crosssim")


PRODUCING = ("demos", "perception", "perception-eval", "train", "sweep", "crosssim-sweep",
             "bounds", "pixels")  # the stages whose outputs a result rests on


def run_pipeline(goal: str, ctx: RunContext, sims: Sequence[str], tasks: Sequence[str], variants: Sequence[str],
                 cores: int | None = None, dry_run: bool = False, progress: bool = True,
                 allow_dirty: bool = False, source_root: Path | None = None,
                 backend: SweepBackend = SweepBackend(), allow_other_recording: bool = False) -> dict:
    """Run `goal`'s stages at the context's preset and root, their networks on its device, the
    sweeps' episodes on `backend`. Stages that make what a result
    rests on (demos, perception, training, sweeps) run only from committed code: with code or
    configs changed since the commit the run stops and names the files, unless `allow_dirty`
    (every row it writes then carries '<commit>+dirty')."""
    from srg.device import precision_warning, resolve_device, resolve_precision, usable_cores
    from srg.layout import SOURCE_ROOT
    from srg.provenance import changed_files

    if goal not in GOALS:
        raise PipelineError(f"unknown goal {goal!r}; goals: {', '.join(GOALS)}")
    preset, layout, device = ctx.preset, ctx.layout, ctx.device
    if not cores:
        cores = usable_cores()
    if goal == "strips":
        stages = strip_stages(ctx, sims, tasks)
        targets = [s.name for s in stages]
    else:
        stages, goals = table1_stages(ctx, sims, tasks, variants, cores, backend, allow_other_recording)
        targets = goals["table1"] + crosssim_stages(stages, ctx, sims, tasks, variants, backend) \
            if goal == "crosssim" else goals[goal]
    todo, done = plan(stages, targets)
    changed = changed_files(source_root or SOURCE_ROOT) or []
    slow = precision_warning(resolve_precision(preset.policy.precision, resolve_device(device)), resolve_device(device)) \
        if any(s.kind == "train" for s in todo) and str(device).lower() in ("auto", "cpu") else None
    if dry_run:
        log = layout.pipeline_logs() / "pipeline.log"
        events = read_event_log(log) if log.exists() else None
        return {"goal": goal, "preset": preset.name, "cores": cores, "would_run": [s.name for s in todo],
                "done": done, "uncommitted_changes": changed,
                "estimate": estimate_seconds(todo, events, stages, cores), "warnings": [slow] if slow else []}
    if slow:  # the trainings' stage logs say it again; the estimate above assumed the preset's speed
        print(f"srg pipeline: warning: {slow}", file=sys.stderr)
    if changed and not allow_dirty and any(s.kind in PRODUCING for s in todo):
        shown = ", ".join(changed[:10]) + (f" and {len(changed) - 10} more" if len(changed) > 10 else "")
        raise PipelineError(f"code or configs differ from the commit ({shown}); a result must come from committed "
                            "code: commit them, or pass --allow-dirty (make ALLOW_DIRTY=1), which marks every row "
                            "it writes '<commit>+dirty'")
    limits = preset.pipeline
    result = Scheduler(stages, cores, layout.pipeline_logs(), show_progress=progress,
                       stall_seconds=60 * limits.stall_minutes,
                       limit_seconds=3600 * limits.stage_hours or None).run(targets, (todo, done))
    return {"goal": goal, "preset": preset.name, "sims": list(sims), "tasks": list(tasks),
            "variants": list(variants), "cores": cores, "logs": str(layout.pipeline_logs()), **result.to_dict()}
