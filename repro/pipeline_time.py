"""How long each stage of `make table1` took, from the logs the stages already write.

    python repro/pipeline_time.py --preset cpu --sim mujoco [--task pickbig] [--json]
    python repro/pipeline_time.py --preset cpu --events [--stages] [--root R | --log FILE] [--json]

`--events` reads the pipeline's own event log (`runs/<preset>/pipeline/pipeline.log`, parsed by
`srg.pipeline.events.read_event_log`) instead:
the measured wall time of every `srg pipeline` invocation (from its "plan" to its last event;
an invocation killed with its machine ends at its last "alive", written every few minutes, so
the sum may be short by up to that interval for each: the line says how much at most; one
whose log was carried to a new machine by `repro/carry_run.py` before its own was lost ran on
unlogged until the loss, which the per-invocation table bounds by the next invocation's plan)
and their sum, the commits they ran at, and per stage kind the seconds its stages ran (start to
done; stages run side by side, so these add up to more than the wall time).

A `make table1 PRESET=cpu` run on a 2-core machine can span several sessions (every stage
resumes), so one wall clock does not time it. This adds up what each stage logged of itself:

- demos: the manifest's per-episode wall_seconds;
- perception: the last `seconds` of each model's train log;
- policy training: batch / samples_per_s summed over the steps kept in train_log.csv (a resumed
  run drops the rows of redone steps, so their time is not counted twice, nor at all); a step
  that took over `srg.train.PAUSED` times the run's median was stopped, not computing (SIGSTOP while a
  sweep had the cores, a suspended machine: 53 min in one step of PyBullet +GraspPrompt) and
  counts as a median step;
- sweep: the episodes' wall_seconds in episodes.csv, divided by the preset's workers, since
  that many episodes run at once.

The total counts the two perception models side by side (the longer one counts) and every
other stage one after another. make table1 trains TRAIN_JOBS variants side by side (one per
core by default), and stages run by hand may overlap too: their elapsed time is less than the
sum, and a stage slowed by a neighbour logs the slower time. The total is what the logs add up
to, an upper bound on a run's elapsed time, not a benchmark; a single make invocation is timed
by its own clock. Not counted: the perception evaluation, the report and
the venv (minutes together).
"""

from __future__ import annotations

import argparse
import csv
import json
from datetime import datetime, timedelta
from pathlib import Path

from srg.layout import Layout
from srg.pipeline.events import read_event_log
from srg.presets import PRESETS
from srg.train import logged_training
from srg.variants import VARIANTS


def _rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def stage_seconds(preset: str, sim: str, task: str, root: Path | None = None) -> dict[str, float | None]:
    """Seconds per stage; None where the stage has left no log (not run, or its files are gone)."""
    layout = Layout(preset, root) if root is not None else Layout(preset)
    p = PRESETS.get(preset)
    out: dict[str, float | None] = {}
    manifest = layout.demos(sim, task) / "manifest.csv"
    out["demos"] = sum(float(r["wall_seconds"]) for r in _rows(manifest)) if manifest.exists() else None
    for model in ("depth_student", "grasp_detector"):
        log = layout.perception(sim, p.perception_tasks(task)) / f"{model}_train_log.csv"
        out[f"perception/{model}"] = float(_rows(log)[-1]["seconds"]) if log.exists() else None
    for name in VARIANTS.names():
        logged = logged_training(layout.policy_run(sim, p.training_tasks(task), name))
        out[f"train/{name}"] = logged["seconds"] if logged else None
    episodes = layout.episodes(sim)
    workers = p.eval.workers
    rows = [r for r in _rows(episodes) if r["task"] == task] if episodes.exists() else []
    for name in VARIANTS.names():
        mine = [float(r["wall_seconds"]) for r in rows if r["variant"] == name and r["train_sim"] == sim]
        out[f"sweep/{name}"] = sum(mine) / workers if mine else None
    return out


def scheduled_total(stages: dict[str, float | None]) -> float:
    """Seconds with the perception models in parallel and the rest in sequence."""
    logged = {k: v for k, v in stages.items() if v is not None}
    perception = [v for k, v in logged.items() if k.startswith("perception/")]
    return max(perception, default=0.0) + sum(v for k, v in logged.items() if not k.startswith("perception/"))


INVOCATIONS_TEXT = (
    "Each invocation counts from its plan to its last event. One with no end was stopped: where its "
    "log is its own machine's, within the alive interval of its last event; where its log was "
    "carried to a new machine (`repro/carry_run.py`) and the old one was lost later, it ran on "
    "unlogged until the loss, which came before the next plan: the last column bounds that time.")


def invocation_gaps(invocations: list[dict]) -> list[tuple[dict, datetime, float | None]]:
    """Each invocation with the time of its last event and the seconds from it to the next
    invocation's plan (None for the last): what an invocation that ran on unlogged can have added,
    at most."""
    starts = [datetime.fromisoformat(r["started"]) for r in invocations]
    ends = [start + timedelta(seconds=r["seconds"]) for start, r in zip(starts, invocations)]
    return [(r, ends[i], (starts[i + 1] - ends[i]).total_seconds() if i + 1 < len(invocations) else None)
            for i, r in enumerate(invocations)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--sim", default="mujoco")
    ap.add_argument("--task", default="pickbig")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of a table")
    ap.add_argument("--events", action="store_true", help="time the run from the pipeline's event log")
    ap.add_argument("--stages", action="store_true", help="with --events: every stage's minutes too")
    ap.add_argument("--root", type=Path, default=None, help="the run root (default: the layout's)")
    ap.add_argument("--log", type=Path, default=None,
                    help="an event log itself (a collected run's results/<preset>/pipeline_events.log)")
    args = ap.parse_args()
    if args.events:
        layout = Layout(args.preset, args.root) if args.root else Layout(args.preset)
        times = read_event_log(args.log or layout.pipeline_logs() / "pipeline.log")
        if args.json:
            print(json.dumps({"preset": args.preset, **times}))
            return
        killed = sum(not r["ended"] for r in times["invocations"])
        unlogged = (f" (and up to {times['unlogged_at_most_seconds'] / 3600:.2f} h more: {killed} of them have no "
                    f"end, and ran on after their last event for less than the alive interval, unless their log "
                    f"was carried off a machine that was lost later: see the invocations)") if killed else ""
        print(f"{len(times['invocations'])} invocation(s) at {', '.join(c[:12] for c in times['commits']) or '-'}: "
              f"{times['wall_seconds'] / 3600:.2f} h wall{unlogged}\n\n| stage kind | hours (side by side) |\n|---|---:|")
        for kind, seconds in times["kind_seconds"].items():
            print(f"| {kind} | {seconds / 3600:.2f} |")
        print(f"\n{INVOCATIONS_TEXT}\n\n| invocation | plan | last event | hours | stages done | ended "
              "| minutes to the next plan |\n|---:|---|---|---:|---:|---|---:|")
        for number, (run, last, gap) in enumerate(invocation_gaps(times["invocations"]), 1):
            print(f"| {number} | {run['started']} | {last.isoformat()} | {run['seconds'] / 3600:.2f} | {run['done']} "
                  f"| {'yes' if run['ended'] else 'no'} | {'-' if gap is None else f'{gap / 60:.1f}'} |")
        if args.stages:
            print("\n| stage | minutes | finished |\n|---|---:|---|")
            for name, seconds in times["stage_seconds"].items():
                print(f"| {name} | {seconds / 60:.1f} | {'yes' if name in times['finished'] else 'no'} |")
        return
    stages = stage_seconds(args.preset, args.sim, args.task, root=args.root)
    total = scheduled_total(stages)
    missing = [k for k, s in stages.items() if s is None]
    if args.json:
        print(json.dumps({"preset": args.preset, "sim": args.sim, "task": args.task, "seconds": stages,
                          "total_seconds": round(total, 1), "stages_without_log": missing}))
        return
    print(f"| stage ({args.preset}, {args.sim}, {args.task}) | minutes |\n|---|---:|")
    for k, s in stages.items():
        print(f"| {k} | {'missing' if s is None else f'{s / 60:.1f}'} |")
    print(f"| **total (stages one after another)** | **{total / 3600:.2f} h** |")
    if missing:
        print(f"\nNo log for: {', '.join(missing)}; the total leaves them out.")


if __name__ == "__main__":
    main()
