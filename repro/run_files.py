"""Where a reproduction run from another root keeps its records in a checkout. The repro/ tools
that carry and collect runs (carry_run.py, collect_run.py) write these; srg's own commands never
do, so `srg.layout.Layout` does not name them."""

from __future__ import annotations

from pathlib import Path


def run_record(layout) -> Path:
    """A reproduction brought in from another root (collect_run.py): its commit and re-runs.
    Beside it: `run_events` and `run_times`."""
    return layout.preset_results() / "run.json"


def run_events(layout) -> Path:
    """That reproduction's pipeline event log, as its run root had it."""
    return layout.preset_results() / "pipeline_events.log"


def run_times(layout) -> Path:
    """Its wall time per invocation, stage and stage kind (`srg.pipeline.events.read_event_log`)."""
    return layout.preset_results() / "pipeline_time.json"


def in_flight(layout) -> Path:
    """A run going on under another root, its finished records carried here between machines
    (carry_run.py) until it is collected into `layout.preset_results()`."""
    return layout.root / "results" / "in_flight" / layout.preset
