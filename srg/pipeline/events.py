"""The pipeline's event log (one line per start, end and failure of a stage, appended across
invocations) and what is read from it: each stage kind's finished durations, the ETA of a plan,
and each invocation's wall time (`read_event_log`).
"""

from __future__ import annotations

import re
from collections import defaultdict
from datetime import datetime
from pathlib import Path
from typing import Sequence

# How often the event log says the run is still going: a run killed with its machine (a session's
# end) writes no "end", and its last "alive" bounds its wall time to within this.
ALIVE_SECONDS = 300.0


def finished_seconds_by_kind(events: dict | None, stages: Sequence) -> dict[str, list[float]]:
    """Per stage kind, the seconds each of `stages` took that finished in an event log
    (`read_event_log`), over all the invocations it ran in."""
    kinds = {s.name: s.kind for s in stages}
    took: dict[str, list[float]] = {}
    for name in (events or {}).get("finished", ()):
        if name in kinds:
            took.setdefault(kinds[name], []).append(events["stage_seconds"][name])
    return took


def estimate_seconds(todo: Sequence, events: dict | None, stages: Sequence, cores: int) -> dict:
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
        what = next((w for w in ("not run", "ran on") if rest.startswith(w)), rest.split(" ", 1)[0])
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
