"""The pipeline's scheduler, generic over its stages: a `Stage` names its command, what it needs
(`after`), how many cores it can use and whether its outputs are complete (`done`); `plan`
orders what must run, `grant_cores` shares the machine's cores, and `Scheduler` runs the stages
as processes, each with its own log, stopping the dependants of a stage that fails and every
child on a signal. It knows nothing of srg's commands (`srg.pipeline.stages` builds the graph).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from srg.pipeline.events import ALIVE_SECONDS, finished_seconds_by_kind, read_event_log

STOP_GRACE_SECONDS = 30.0  # a stage past its time limit gets this long to stop on SIGTERM, then SIGKILL
from srg.signals import raise_stopped_on_signals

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


@dataclass
class _Running:
    stage: Stage
    process: subprocess.Popen
    cores: int
    started: float
    log: object
    start_units: int | None = None  # the stage's progress when it started, which its ETA's rate counts from
    counted_from: float | None = None  # when start_units was read, if not at `started`
    activity: tuple | None = None  # (log size, progress units) when last seen to change
    active_at: float = 0.0
    stalled: bool = False  # reported as writing nothing for the stall time
    timed_out: bool = False  # ended for running past the stage time limit
    stop_sent_at: float | None = None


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




class Scheduler:
    """Runs a plan's stages as processes, at most `cores` cores at a time. Its event log
    (`pipeline.log`, appended; `read_event_log` parses it) is what a run is timed from: "plan"
    opens an invocation (with the commit it runs at and its command line), "start"/"done"/"failed"/"stopped" bound
    each stage, "alive" marks a running invocation every ALIVE_SECONDS, "end" closes it. The
    ETA guesses a stage's time from the stages of its kind that finished, in this invocation
    or in earlier ones of the same log (a resumed stage counts with its earlier segments)."""

    def __init__(self, stages: Sequence[Stage], cores: int, log_dir: Path, poll_seconds: float = 0.2,
                 show_progress: bool = True, status_seconds: float = 2.0, alive_seconds: float = ALIVE_SECONDS,
                 stall_seconds: float | None = None, limit_seconds: float | None = None, executor=None):
        """`stall_seconds`: a running stage whose log and progress have not changed for this long
        is reported ("stalled" in the event log, on the progress line) until they change again;
        `limit_seconds`: a stage running longer is stopped and counted as failed. None: neither.
        `executor`: where the stages run (`srg.pipeline.executors`; default: processes here)."""
        from srg.pipeline.executors import LocalExecutor

        self.executor = executor or LocalExecutor()
        self.stall_seconds, self.limit_seconds = stall_seconds, limit_seconds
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
        restore_handlers = raise_stopped_on_signals()  # SIGTERM, SIGHUP, Ctrl-C: its stages are stopped, logged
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
                    self._event("ran on", f"{name} {self.executor.where(r.process)}")
                    bar.update()
                    if code == 0:
                        self._took.setdefault(r.stage.kind, []).append(self._earlier.get(name, 0.0) + seconds)
                        finished.add(name)
                        result.ran.append(name)
                        self._event("done", f"{name} ({_fmt_seconds(seconds)})")
                    else:
                        result.failed.append(name)
                        if r.timed_out:
                            code = f"{code}, stopped at the stage time limit of {_fmt_seconds(self.limit_seconds)}"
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
                    self._watch(running, bar)
                    bar.set_postfix_str(self._status(running, pending), refresh=True)
                    last_status = time.perf_counter()
                time.sleep(self.poll)
        except BaseException:
            for r in running.values():
                r.process.terminate()
            for r in running.values():
                try:
                    r.process.wait(timeout=STOP_GRACE_SECONDS)
                except subprocess.TimeoutExpired:
                    r.process.kill()
                self._event("stopped", r.stage.name)
            raise
        finally:
            restore_handlers()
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
        process = self.executor.start(argv, log, cores)
        units = stage.progress()[0] if stage.progress else None
        return _Running(stage, process, cores, time.perf_counter(), log, units)

    def _watch(self, running: dict[str, _Running], bar) -> None:
        """Report a stage that has written nothing and made no progress for `stall_seconds`, and
        stop one that has run past `limit_seconds` (its exit then counts as a failure)."""
        now = time.perf_counter()
        for name, r in running.items():
            try:
                units = r.stage.progress()[0] if r.stage.progress else None
            except (OSError, ValueError, KeyError):
                units = None
            activity = (self._log_path(r.stage).stat().st_size, units)
            if activity != r.activity:
                if r.stalled:
                    self._event("resumed", f"{name} after {_fmt_seconds(now - r.active_at)} without output")
                r.activity, r.active_at, r.stalled = activity, now, False
            elif self.stall_seconds and not r.stalled and now - r.active_at >= self.stall_seconds:
                r.stalled = True
                self._event("stalled", f"{name}: no output or progress for {_fmt_seconds(now - r.active_at)}")
                bar.write(f"srg pipeline: warning: {name} has written nothing for {_fmt_seconds(now - r.active_at)} "
                          f"(stopped, or hung?); its log: {self._log_path(r.stage)}", file=sys.stderr)
            if self.limit_seconds and not r.timed_out and now - r.started >= self.limit_seconds:
                r.timed_out, r.stop_sent_at = True, now
                self._event("timeout", f"{name} ran {_fmt_seconds(now - r.started)}, past the stage time limit")
                r.process.terminate()  # its own signal handler stops its workers; counted as failed on exit
                r.process.send_signal(signal.SIGCONT)  # a stopped process takes the signal only once it runs
            elif r.timed_out and now - r.stop_sent_at >= STOP_GRACE_SECONDS:
                r.process.kill()  # it did not stop on the signal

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
            if r.stalled:
                text += f" STALLED {_fmt_seconds(time.perf_counter() - r.active_at)}"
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
