"""`srg pipeline`: the reproduction as a graph of stages, run on a pool sized to the machine.

    srg pipeline table1 --preset cpu --sims mujoco,pybullet [--tasks ...] [--variants ...]
    srg pipeline demos | perception | strips ...
    srg pipeline table1 --dry-run          # what would run, what is done, and about how long

Stages (per simulator and task): demos -> perception models (depth student, grasp detector) ->
their evaluation across the exposures; demos -> train(variant, training seed) -> its sweep on the
test seeds, a sweep also waiting for the perception models its variant reads (one training
and sweep per seed of the preset's `[policy] train_seeds`, or of `train_seeds_of` for the models it names); every sweep of a simulator -> its
report.
Each stage is one `srg` command in its own process, with its output in a log of its own
(`Layout.pipeline_logs()`), and knows whether its outputs are complete (`done`) from the same
evidence the commands use: the demos' manifest, the checkpoint's step, the episodes' cells and
their model hash. Only stages whose outputs are incomplete run, with what they need: a sweep
complete in a committed episodes.csv is skipped without recording demos or training anything
for it. A stage that fails stops the stages that depend on it and nothing else.

Scheduling: a stage asks for a range of cores (a training one thread to all of them, a sweep
one worker to the preset's workers). Ready stages start in priority order (sweeps first, so a
trained model is measured before anything else; then demos and perception, so that every
model's cross-simulator sweep can follow its training at once; trainings in the paper's order,
perception evaluation) and each gets as many cores as the ready stages after it leave
free, so two trainings run side by side on one thread each (`srg bench train`: more steps per
second than one training on both cores) and a lone training gets every core. A sweep starts
as soon as its model is trained, beside the trainings still running. Every command resumes
what it finds (`srg train --resume`, a perception training's resume state, the sweep's
written cells, the recorded demos), so a killed pipeline, run again, continues where it stopped.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Callable, Sequence

from srg.layout import Layout, tasks_key

# What starts first among stages that are ready at the same time (lower first). Demos and
# perception come before training: a model's cross-simulator sweep reads the other simulator's
# perception models, so with them all trained first every model is swept in both simulators as
# soon as it is trained, and no checkpoint waits for anything.
PRIORITY = {"sweep": 0, "crosssim-sweep": 0, "demos": 1, "perception": 1, "train": 2, "perception-eval": 3,
            "bounds": 5, "pixels": 5, "strip": 5, "report": 6}


@dataclass
class Stage:
    name: str  # "train mujoco/pickbig/dp": kind, then what it is for
    kind: str  # a key of PRIORITY
    command: Callable[[int], list[str]]  # argv, given the cores granted; built when the stage starts
    deps: tuple[str, ...] = ()
    done: Callable[[], bool] = lambda: False  # its outputs are complete; never done: it always runs
    cores: tuple[int, int] = (1, 1)  # the fewest and the most it can use
    progress: Callable[[], tuple[int, int]] | None = None  # (units done, units in all), for the ETA
    # (units a new start keeps, units in all), where that is not what it ran before: a training
    # keeps its checkpointed steps, which a checkpoint left on another machine are not
    kept: Callable[[], tuple[int, int]] | None = None
    order: int = 0  # among stages of one kind (the paper's variant order)

    @property
    def slug(self) -> str:
        return self.name.replace(" ", "_").replace("/", "-")


class PipelineError(RuntimeError):
    pass


class PipelineStopped(BaseException):
    """The pipeline was told to stop (SIGTERM, SIGHUP: a batch system's time limit, a closed
    terminal): its stages were stopped and logged, and a run started again continues them."""

    def __init__(self, signum: int):
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum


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


@dataclass
class _Running:
    stage: Stage
    process: subprocess.Popen
    cores: int
    started: float
    log: object
    start_units: int | None = None  # the stage's progress when it started, which its ETA's rate counts from
    counted_from: float | None = None  # when start_units was read, if not at `started`


@dataclass
class RunResult:
    ran: list[str] = field(default_factory=list)
    skipped_done: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    not_run: list[str] = field(default_factory=list)  # dependants of a failed stage
    seconds: dict[str, float] = field(default_factory=dict)
    wall_seconds: float = 0.0

    def to_dict(self) -> dict:
        return {"ran": self.ran, "skipped_done": self.skipped_done, "failed": self.failed,
                "not_run": self.not_run, "seconds": {k: round(v, 1) for k, v in self.seconds.items()},
                "wall_seconds": round(self.wall_seconds, 1)}


# ----------------------------------------------------------------------------- scheduling


def plan(stages: Sequence[Stage], targets: Sequence[str]) -> tuple[list[Stage], list[str]]:
    """(the stages that must run for `targets`, in dependency order; the names of those found
    done). A stage that is done is not run and its inputs are not visited."""
    by_name = {s.name: s for s in stages}
    for s in stages:
        unknown = [d for d in s.deps if d not in by_name]
        if unknown:
            raise PipelineError(f"stage {s.name!r} depends on unknown stage(s) {unknown}")
    needed: dict[str, Stage] = {}
    done: list[str] = []
    seen: set[str] = set()
    visiting: list[str] = []

    def visit(name: str) -> None:
        if name in visiting:
            raise PipelineError(f"stages depend on each other in a cycle: {' -> '.join(visiting + [name])}")
        if name in seen:
            return
        seen.add(name)
        stage = by_name[name]
        if stage.done():
            done.append(name)
            return
        visiting.append(name)
        for d in stage.deps:
            visit(d)
        visiting.pop()
        needed[name] = stage

    for t in targets:
        if t not in by_name:
            raise PipelineError(f"unknown target stage {t!r}")
        visit(t)
    return list(needed.values()), done


def grant_cores(ready: Sequence[Stage], free: int, idle: bool) -> list[tuple[Stage, int]]:
    """Which of the ready stages (in priority order) start now, on how many cores each: each
    gets what the stages after it leave free, within its range. When nothing runs (`idle`) the
    first one starts even on fewer cores than it asks for."""
    out = []
    for i, s in enumerate(ready):
        lo, hi = s.cores
        after = sum(r.cores[0] for r in ready[i + 1:])
        n = min(hi, max(lo, free - after))
        if n > free:
            if idle and not out and free >= 1:
                n = free
            else:
                continue
        if n < 1:
            break
        out.append((s, n))
        free -= n
    return out


def _fmt_seconds(s: float | None) -> str:
    if s is None:
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


# How often the event log says the run is still going: a run killed with its machine (a session's
# end) writes no "end", and its last "alive" bounds its wall time to within this.
ALIVE_SECONDS = 300.0


STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _stop_on_signals() -> dict:
    """Make SIGTERM and SIGHUP stop a run as Ctrl-C does (its stages terminated and logged);
    returns the handlers to put back. Signals reach only the main thread's handlers."""
    if threading.current_thread() is not threading.main_thread():
        return {}

    def stop(signum, frame):
        raise PipelineStopped(signum)

    return {signum: signal.signal(signum, stop) for signum in STOP_SIGNALS}


class Scheduler:
    """Runs a plan's stages as processes, at most `cores` cores at a time. Its event log
    (`pipeline.log`, appended; `read_event_log` parses it) is what a run is timed from: "plan"
    opens an invocation (with the commit it runs at and its command line), "start"/"done"/"failed"/"stopped" bound
    each stage, "alive" marks a running invocation every ALIVE_SECONDS, "end" closes it. The
    ETA guesses a stage's time from the stages of its kind that finished, in this invocation
    or in earlier ones of the same log (a resumed stage counts with its earlier segments)."""

    def __init__(self, stages: Sequence[Stage], cores: int, log_dir: Path, poll_seconds: float = 0.2,
                 show_progress: bool = True, status_seconds: float = 2.0, alive_seconds: float = ALIVE_SECONDS):
        self.stages = list(stages)
        self.alive_seconds = alive_seconds
        self.cores = max(1, int(cores))
        self.log_dir = Path(log_dir)
        self.poll = poll_seconds
        self.show_progress = show_progress
        self.status_seconds = status_seconds

    def run(self, targets: Sequence[str], planned: tuple[list[Stage], list[str]] | None = None) -> RunResult:
        """Run what `targets` need; `planned` is `plan(stages, targets)` when the caller has it
        already (a plan hashes every checkpoint on disk)."""
        from tqdm import tqdm

        t0 = time.perf_counter()
        todo, done = planned or plan(self.stages, targets)
        result = RunResult(skipped_done=done)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / "pipeline.log"
        earlier = read_event_log(log_path) if log_path.exists() else None
        self._event_log = open(log_path, "a", buffering=1)
        from srg.provenance import git_commit

        self._event("plan", f"{len(todo)} to run, {len(done)} done: {', '.join(done) or '-'}")
        self._event("commit", git_commit())
        self._event("argv", " ".join(sys.argv[1:]))  # what to run again to continue it
        # seconds a stage ran in earlier invocations, and those of the finished stages by kind
        self._earlier: dict[str, float] = dict(earlier["stage_seconds"]) if earlier else {}
        self._took = finished_seconds_by_kind(earlier, self.stages)
        pending = {s.name: s for s in todo}
        finished: set[str] = set(done)
        running: dict[str, _Running] = {}
        bar = tqdm(total=len(todo), desc="pipeline", unit="stage", disable=not self.show_progress,
                   bar_format="{desc} {n_fmt}/{total_fmt} stages {elapsed}{postfix}", file=sys.stderr)
        last_status, last_alive = 0.0, time.perf_counter()
        handlers = _stop_on_signals()
        try:
            while pending or running:
                for name, r in list(running.items()):
                    code = r.process.poll()
                    if code is None:
                        continue
                    r.log.close()
                    seconds = time.perf_counter() - r.started
                    result.seconds[name] = seconds
                    del running[name]
                    bar.update()
                    if code == 0:
                        self._took.setdefault(r.stage.kind, []).append(self._earlier.get(name, 0.0) + seconds)
                        finished.add(name)
                        result.ran.append(name)
                        self._event("done", f"{name} ({_fmt_seconds(seconds)})")
                    else:
                        result.failed.append(name)
                        self._event("failed", f"{name} exit {code}; log {self._log_path(r.stage)}")
                        tail = self._log_path(r.stage).read_text(errors="replace").strip().splitlines()[-3:]
                        bar.write(f"{name} failed (exit {code}), log {self._log_path(r.stage)}:\n  "
                                  + "\n  ".join(tail), file=sys.stderr)
                        for blocked in self._dependants(name, pending):
                            result.not_run.append(blocked)
                            del pending[blocked]
                            bar.update()
                            self._event("not run", f"{blocked} (needs {name})")
                ready = sorted((s for s in pending.values() if all(d in finished for d in s.deps)),
                               key=lambda s: (PRIORITY.get(s.kind, 99), s.order, s.name))
                free = self.cores - sum(r.cores for r in running.values())
                for stage, n in grant_cores(ready, free, idle=not running):
                    running[stage.name] = self._start(stage, n)
                    del pending[stage.name]
                if pending and not running and not ready:  # cannot happen in a graph plan() accepted
                    raise PipelineError(f"stages wait on each other: {sorted(pending)}")
                if time.perf_counter() - last_alive >= self.alive_seconds:
                    self._event("alive", ", ".join(running) or "-")
                    last_alive = time.perf_counter()
                if time.perf_counter() - last_status >= self.status_seconds:
                    bar.set_postfix_str(self._status(running, pending), refresh=True)
                    last_status = time.perf_counter()
                time.sleep(self.poll)
        except BaseException:
            for r in running.values():
                r.process.terminate()
            for r in running.values():
                try:
                    r.process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    r.process.kill()
                self._event("stopped", r.stage.name)
            raise
        finally:
            for signum, handler in handlers.items():
                signal.signal(signum, handler)
            bar.close()
            result.wall_seconds = time.perf_counter() - t0
            self._event("end", json.dumps(result.to_dict()))
            self._event_log.close()
        return result

    # ----------------------------------------------------------------------------- helpers
    def _log_path(self, stage: Stage) -> Path:
        return self.log_dir / f"{stage.slug}.log"

    def _event(self, what: str, text: str) -> None:
        one_line = text.replace("\n", "\\n")  # one event per line, whatever a command's argv holds
        self._event_log.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {what:8s} {one_line}\n")

    def _start(self, stage: Stage, cores: int) -> _Running:
        argv = stage.command(cores)
        log = open(self._log_path(stage), "a", buffering=1)
        log.write(f"\n# {time.strftime('%Y-%m-%dT%H:%M:%S')} {' '.join(argv)}\n")
        self._event("start", f"{stage.name} on {cores} core(s): {' '.join(argv)}")
        process = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        units = stage.progress()[0] if stage.progress else None
        return _Running(stage, process, cores, time.perf_counter(), log, units)

    def _dependants(self, failed: str, pending: dict[str, Stage]) -> list[str]:
        out, frontier = [], {failed}
        while frontier:
            nxt = {n for n, s in pending.items() if n not in out and set(s.deps) & frontier}
            out += sorted(nxt)
            frontier = nxt
        return out

    def _typical(self, kind: str) -> float | None:
        took = self._took.get(kind)
        return sum(took) / len(took) if took else None

    def _status(self, running: dict[str, _Running], pending: dict) -> str:
        """The running stages with their progress and ETA, and the whole run's ETA: the running
        stages' remaining time and the waiting ones' at what finished stages of their kind took,
        shared over the cores ("+" when some stage's time cannot be guessed yet)."""
        parts, core_seconds, unknown = [], 0.0, False
        for name, r in running.items():
            elapsed = time.perf_counter() - r.started
            eta, text = None, f"{name} [{r.cores}c {_fmt_seconds(elapsed)}"
            if r.stage.progress is not None:
                try:
                    now, total = r.stage.progress()
                except (OSError, ValueError, KeyError):
                    now, total = None, None
                if now is not None and total:
                    if r.start_units is not None and now < r.start_units:
                        # It began again below where it stood at its start: a training without a
                        # checkpoint here rewrites the train log carried from another machine.
                        r.start_units, r.counted_from = now, time.perf_counter()
                    gained = now - (r.start_units or 0)
                    if gained > 0:
                        eta = (total - now) * (time.perf_counter() - (r.counted_from or r.started)) / gained
                    text += f" {now}/{total} ETA {_fmt_seconds(eta)}"
            if eta is None and self._typical(r.stage.kind) is not None:
                eta = max(0.0, self._typical(r.stage.kind) - self._earlier.get(name, 0.0) - elapsed)
            unknown |= eta is None
            core_seconds += (eta or 0.0) * r.cores
            parts.append(text + "]")
        for stage in pending.values():
            typical = self._typical(stage.kind)
            unknown |= typical is None
            core_seconds += typical or 0.0
        if pending:
            parts.append(f"{len(pending)} waiting")
        if unknown and not core_seconds:
            parts.append("run ETA unknown until a stage of each kind finishes")
        else:
            parts.append(f"run ETA {_fmt_seconds(core_seconds / self.cores)}{'+' if unknown else ''}")
        return "; ".join(parts)


def finished_seconds_by_kind(events: dict | None, stages: Sequence[Stage]) -> dict[str, list[float]]:
    """Per stage kind, the seconds each of `stages` took that finished in an event log
    (`read_event_log`), over all the invocations it ran in."""
    kinds = {s.name: s.kind for s in stages}
    took: dict[str, list[float]] = {}
    for name in (events or {}).get("finished", ()):
        if name in kinds:
            took.setdefault(kinds[name], []).append(events["stage_seconds"][name])
    return took


def estimate_seconds(todo: Sequence[Stage], events: dict | None, stages: Sequence[Stage], cores: int) -> dict:
    """What `todo` will take on `cores` cores, guessed as the Scheduler's ETA guesses: each stage
    at the mean of the finished stages of its kind in the event log, less what it ran already,
    or, for a stage that says what it keeps (a training: its checkpointed steps), that share of it."""
    took = finished_seconds_by_kind(events, stages)
    earlier = (events or {}).get("stage_seconds", {})
    core_seconds, unknown = 0.0, set()
    for stage in todo:
        if stage.kind not in took:
            unknown.add(stage.kind)
            continue
        typical = sum(took[stage.kind]) / len(took[stage.kind])
        if stage.kept is not None:
            kept, total = stage.kept()
            core_seconds += typical * (1 - min(kept, total) / total) if total else typical
        else:
            core_seconds += max(0.0, typical - earlier.get(stage.name, 0.0))
    return {"seconds": round(core_seconds / max(1, cores), 1), "kinds_without_estimate": sorted(unknown),
            "finished_stages_behind_it": sum(len(v) for v in took.values())}


_START = re.compile(r"^(?P<name>.*) on \d+ core\(s\): ")
_DONE = re.compile(r"^(?P<name>.*) \([0-9hms]+\)$")
_FAILED = re.compile(r"^(?P<name>.*) exit -?\d+; log ")


def log_events(path: Path):
    """An event log's events in order, as (time, what, text): "plan", "start", "done", "alive"
    and the rest, with what follows the event's name."""
    for line in path.read_text(errors="replace").splitlines():
        try:
            at = datetime.fromisoformat(line[:19])
        except ValueError:  # not an event (a line someone added by hand)
            continue
        rest = line[20:]
        what = "not run" if rest.startswith("not run") else rest.split(" ", 1)[0]
        yield at, what, rest[8:].strip() if len(rest) > 8 else ""


def event_stage(what: str, text: str) -> str | None:
    """The stage a "start", "done", "failed" or "stopped" event is about; None for other events
    and for a start line that names no cores."""
    if what == "start":
        m = _START.match(text)
        return m["name"] if m else None
    if what in ("done", "failed"):
        m = (_DONE if what == "done" else _FAILED).match(text)
        return m["name"] if m else text
    return text if what == "stopped" else None


def read_event_log(path: Path) -> dict:
    """A Scheduler's event log, added up: the wall time of every invocation (from its "plan" to
    its last event, so one killed with its machine ends at its last "alive") and in all, the
    commits they ran at, the seconds each stage ran summed over invocations (start to
    done/failed/stopped, or to its invocation's last event) and per stage kind (stages run side
    by side, so these add up to more than the wall time), and the stages that finished. Each
    invocation also counts the stages its plan had to run and those that finished or failed:
    one that ended with every planned stage done (or had none to run) found the goal complete.
    `unlogged_at_most_seconds` bounds what the wall time leaves out: an invocation with no "end"
    (killed, or still running) ran on for less than ALIVE_SECONDS after its last event."""
    invocations, stages, finished = [], defaultdict(float), set()
    open_stages: dict[str, datetime] = {}

    def close_all(at: datetime) -> None:
        for name, since in open_stages.items():
            stages[name] += (at - since).total_seconds()
        open_stages.clear()

    for at, what, text in log_events(path):
        if what == "plan":
            if invocations:
                close_all(invocations[-1]["last"])
            to_run = text.split(" ", 1)[0]
            invocations.append({"first": at, "last": at, "commit": None, "argv": None, "ended": False,
                                "to_run": int(to_run) if to_run.isdigit() else None, "done": 0, "failed": 0})
            continue
        if not invocations:
            continue
        current = invocations[-1]
        current["last"] = at
        if what == "commit":
            current["commit"] = text
        elif what == "argv":
            current["argv"] = text
        elif what == "end":
            current["ended"] = True
        elif what == "start" and (name := event_stage(what, text)):
            open_stages[name] = at
        elif what in ("done", "failed", "stopped"):
            name = event_stage(what, text)
            if name in open_stages:
                stages[name] += (at - open_stages.pop(name)).total_seconds()
            if what == "done":
                finished.add(name)
                current["done"] += 1
            elif what == "failed":
                current["failed"] += 1
    if invocations:
        close_all(invocations[-1]["last"])
    kinds = defaultdict(float)
    for name, seconds in stages.items():
        kinds[name.split(" ", 1)[0]] += seconds
    runs = [{"started": i["first"].isoformat(), "seconds": (i["last"] - i["first"]).total_seconds(),
             "commit": i["commit"], "argv": i["argv"], "ended": i["ended"], "to_run": i["to_run"],
             "done": i["done"], "failed": i["failed"]} for i in invocations]
    return {"invocations": runs, "wall_seconds": sum(r["seconds"] for r in runs),
            "unlogged_at_most_seconds": ALIVE_SECONDS * sum(not r["ended"] for r in runs),
            "commits": sorted({r["commit"] for r in runs if r["commit"]}),
            "stage_seconds": dict(sorted(stages.items())), "kind_seconds": dict(sorted(kinds.items())),
            "finished": sorted(finished)}


# ----------------------------------------------------------------------------- the graph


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
        import csv

        log = layout.policy_run(sim, task, variant, seed) / "train_log.csv"
        if not log.exists():
            return 0, steps
        with open(log, newline="") as f:
            rows = list(csv.reader(f))
        return (int(rows[-1][0]) + 1 if len(rows) > 1 and rows[-1] and rows[-1][0].isdigit() else 0), steps
    return progress


def _sweep_state(layout: Layout, preset, sim: str, task: str, variant: str, seed: int, train_sim: str | None = None):
    """(done, progress) of one model's test sweep in `sim` (the model trained in `train_sim`,
    by default `sim` itself): done when every cell is written and, where the model is on disk,
    by it (`srg eval --check`'s test)."""
    from srg.camera import EXPOSURES_MS

    cells = len(EXPOSURES_MS) * preset.eval.trials

    def done() -> bool:
        from srg.eval import missing_cells, stale_rows

        return not (missing_cells(task, sim, variant, preset, layout=layout, train_seed=seed, train_sim=train_sim)
                    or stale_rows(task, sim, variant, preset, layout=layout, train_seed=seed, train_sim=train_sim))

    def progress() -> tuple[int, int]:
        from srg.store import model_key, model_rows, read_rows

        rows = model_rows(read_rows(layout.episodes(sim)),
                          model_key(task, sim, variant, preset.name, train_sim=train_sim, train_seed=seed))
        return min(sum(r["split"] == "test" for r in rows), cells), cells

    return done, progress


def table1_stages(preset, sims: Sequence[str], tasks: Sequence[str], variants: Sequence[str], layout: Layout,
                  cores: int, device: str = "auto",
                  backend: SweepBackend = SweepBackend()) -> tuple[list[Stage], dict[str, list[str]]]:
    """Every stage of Table 1 for these simulators, tasks and variants, and the targets of each
    make goal (`table1`, `demos`, `perception`); the stages that run networks run them on
    `device` (`srg ... --device`)."""
    from srg.perception import DEPTH_WEIGHTS, DETECTOR_WEIGHTS
    from srg.variants import VARIANTS, in_paper_order, perception_used

    p = preset.name
    root = ["--root", str(layout.root)]
    dev = ["--device", device]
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
            stages.append(Stage(demos, "demos", lambda n, at=["--task", task, "--sim", sim, "--preset", p, *root]:
                                _srg("demos", *at), done=_demos_done(layout, sim, task, preset.data.demos_per_task)))
            targets["demos"].append(demos)
        for task in tasks:
            at = ["--task", task, "--sim", sim, "--preset", p, *root]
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
                depth, detector = perception_used(VARIANTS.get(v))
                reads = tuple(perception[k] for k, used in (("depth", depth == "student"),
                                                            ("grasp", detector == "learned")) if used)
                for seed in range(preset.swept_seeds(task, v)):
                    sweeps.append(_model_stages(stages, layout, preset, [*at, *dev], sim, task, v, seed, order,
                                                cores, demos, reads, backend))
        report = f"report {sim}"
        stages.append(Stage(report, "report", lambda n, sim=sim: _srg("report", "--preset", p, "--sim", sim, *root),
                            deps=tuple(sweeps)))
        targets["table1"].append(report)
    return stages, targets


def _model_stages(stages: list[Stage], layout: Layout, preset, at: list[str], sim: str, task: str, variant: str,
                  seed: int, order: int, cores: int, train_deps: tuple[str, ...], sweep_deps: tuple[str, ...],
                  backend: SweepBackend = SweepBackend()) -> str:
    """Add the training and the test sweep of one model (variant, training seed) to `stages`;
    returns the sweep's name. A policy trained over several tasks is one training, which the
    sweeps of all of them wait for."""
    trained_on = preset.training_tasks(task)
    run = layout.policy_run(sim, trained_on, variant, seed)
    suffix = f"/{variant}" + (f"/seed-{seed}" if seed else "")
    label = f"{sim}/{task}{suffix}"
    seed_args = ["--train-seed", str(seed)] if seed else []
    train = f"train {sim}/{tasks_key(trained_on)}{suffix}"

    def train_cmd(n):
        resume = ["--resume"] if (run / "checkpoint.pt").exists() else []
        return _srg("train", *at, "--variant", variant, *seed_args, "--threads", str(n), *resume)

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
    done, progress = _sweep_state(layout, preset, sim, task, variant, seed)
    sweep = f"sweep {label}"
    stages.append(Stage(sweep, "sweep",
                        lambda n: _srg("eval", *at, "--variant", variant, *seed_args, "--split", "test",
                                       *backend.args(n)),
                        deps=(train, *sweep_deps), done=done, cores=backend.cores(preset),
                        progress=progress, order=order))
    return sweep


def strip_stages(preset, sims: Sequence[str], tasks: Sequence[str], layout: Layout) -> list[Stage]:
    return [Stage(f"strip {sim}/{task}", "strip",
                  lambda n, sim=sim, task=task: _srg("exposure-strip", "--task", task, "--sim", sim, "--preset",
                                                     preset.name, "--root", str(layout.root),
                                                     "--out", str(layout.strip(sim, task))))
            for sim in sims for task in tasks]


def crosssim_stages(stages: list[Stage], preset, sims: Sequence[str], tasks: Sequence[str], variants: Sequence[str],
                    layout: Layout, device: str = "auto", backend: SweepBackend = SweepBackend()) -> list[str]:
    """Add to Table 1's `stages` (which train every model) what the cross-simulator report needs:
    every model swept in each other simulator (a sweep that waits only for its model and the
    perception models it reads, so it runs as soon as the model is trained, beside the model's
    own sweep), the floor and ceiling of every task for each (source, evaluating) simulator
    pair, the simulators' pixel comparison of every task, and the report; returns the targets."""
    from srg.variants import VARIANTS, in_paper_order, perception_used

    if len(sims) != 2:
        raise PipelineError(f"the cross-simulator goal takes two simulators, got {', '.join(sims) or 'none'} "
                            "(make crosssim SIMS=\"mujoco pybullet\")")
    p, root, dev = preset.name, ["--root", str(layout.root)], ["--device", device]
    names = {s.name for s in stages}
    deps = [s.name for s in stages if s.kind in ("sweep", "report")]
    for train_sim, sim in itertools.permutations(sims, 2):
        for task in tasks:
            at = ["--task", task, "--sim", sim, "--train-sim", train_sim, "--preset", p, *root, *dev]
            for order, v in enumerate(in_paper_order(variants)):
                depth, detector = perception_used(VARIANTS.get(v))
                seen_by = tasks_key(preset.perception_tasks(task))
                reads = tuple(f"perception {train_sim}/{seen_by}/{k}" for k, used in
                              (("depth", depth == "student"), ("grasp", detector == "learned")) if used)
                for seed in range(preset.swept_seeds(task, v)):
                    suffix = f"/{v}" + (f"/seed-{seed}" if seed else "")
                    train = f"train {train_sim}/{tasks_key(preset.training_tasks(task))}{suffix}"
                    seed_args = ["--train-seed", str(seed)] if seed else []
                    done, progress = _sweep_state(layout, preset, sim, task, v, seed, train_sim=train_sim)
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
                "bounds", "--task", task, "--sim", sim, "--source-sim", source, "--preset", p, *root),
                done=_bounds_done(layout, preset, task, sim, source)))
            deps.append(name)
        name = f"pixels {task}"
        stages.append(Stage(name, "pixels", lambda n, task=task: _srg("pixels", "--task", task, "--preset", p, *root),
                            done=_pixels_done(layout, preset, task)))
        deps.append(name)
    report = "report crosssim"
    stages.append(Stage(report, "report", lambda n: _srg("report", "--crosssim", "--preset", p, *root),
                        deps=tuple(deps)))
    return [report]


def _bounds_done(layout: Layout, preset, task: str, sim: str, source: str) -> Callable[[], bool]:
    def done() -> bool:
        from srg.crosssim import BOUND_POLICIES
        from srg.files import read_csv

        have = {(r["policy"], r["trial"]) for r in read_csv(layout.bounds(sim))
                if (r["task"], r["source_sim"], r["preset"], r["split"]) == (task, source, preset.name, "test")}
        return all((pol, str(t)) in have for pol in BOUND_POLICIES for t in range(preset.eval.trials))
    return done


def _pixels_done(layout: Layout, preset, task: str) -> Callable[[], bool]:
    def done() -> bool:
        from srg.files import read_csv

        rows = read_csv(layout.pixels(task))
        return {int(r["trial"]) for r in rows if r["split"] == "test"} >= set(range(preset.eval.trials))
    return done


GOALS = ("table1", "demos", "perception", "strips", "crosssim")
PRODUCING = ("demos", "perception", "perception-eval", "train", "sweep", "crosssim-sweep",
             "bounds", "pixels")  # the stages whose outputs a result rests on


def run_pipeline(goal: str, preset, sims: Sequence[str], tasks: Sequence[str], variants: Sequence[str],
                 layout: Layout, cores: int | None = None, dry_run: bool = False, progress: bool = True,
                 allow_dirty: bool = False, source_root: Path | None = None, device: str = "auto",
                 backend: SweepBackend = SweepBackend()) -> dict:
    """Run `goal`'s stages, the sweeps' episodes on `backend`. Stages that make what a result
    rests on (demos, perception, training, sweeps) run only from committed code: with code or
    configs changed since the commit the run stops and names the files, unless `allow_dirty`
    (every row it writes then carries '<commit>+dirty')."""
    from srg.device import precision_warning, resolve_device
    from srg.layout import SOURCE_ROOT
    from srg.provenance import changed_files

    if goal not in GOALS:
        raise PipelineError(f"unknown goal {goal!r}; goals: {', '.join(GOALS)}")
    if not cores:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if goal == "strips":
        stages = strip_stages(preset, sims, tasks, layout)
        targets = [s.name for s in stages]
    else:
        stages, goals = table1_stages(preset, sims, tasks, variants, layout, cores, device, backend)
        targets = goals["table1"] + crosssim_stages(stages, preset, sims, tasks, variants, layout, device, backend) \
            if goal == "crosssim" else goals[goal]
    todo, done = plan(stages, targets)
    changed = changed_files(source_root or SOURCE_ROOT) or []
    slow = precision_warning(preset.policy.precision, resolve_device(device)) \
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
    result = Scheduler(stages, cores, layout.pipeline_logs(), show_progress=progress).run(targets, (todo, done))
    return {"goal": goal, "preset": preset.name, "sims": list(sims), "tasks": list(tasks),
            "variants": list(variants), "cores": cores, "logs": str(layout.pipeline_logs()), **result.to_dict()}
