"""Which recording of the demos a model learnt from, and the rule that models compared with each
other learnt from the same one.

A demo set's recording is its digest (`srg.data.demos.recording_digest`); a training records it
in its config.json (`run_recording`), every episode row of the model carries it (`recording`),
and the report names it per model and marks the comparisons between models of different
recordings. A recording made again (a run that outlived its machine records its demos anew)
need not be the same data; `check_recording` refuses a training whose recording is not its
peers'.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path


class RecordingError(ValueError):
    """A model would learn from another recording of the demos than the models it is compared with."""


def run_recording(run_dir: Path) -> str | None:
    """The demo recording a trained policy learnt from (its config.json's), None where the run
    predates the record or is not a policy's."""
    try:
        config = json.loads((Path(run_dir) / "config.json").read_text())
    except (OSError, ValueError):
        return None
    return config.get("recording") if isinstance(config, dict) and "variant" in config else None


def check_recording(out: Path, demo_dirs: list[Path], recording: str, resume: bool, peers: Path | None,
                    allow: bool) -> None:
    """Refuse (or, with `allow`, warn about) a training whose demos are another recording than
    the one its own first steps learnt from (a recording made again, on another machine, that
    is not the same data) or than its peers' (every policy run under `peers`)."""
    found = []
    if resume and (theirs := run_recording(out)) not in (None, recording):
        found.append(f"its own first steps learnt from {theirs}")
    if peers is not None and peers.is_dir():
        for run in sorted({c.parent for c in (*peers.glob("*/config.json"), *peers.glob("*/seed-*/config.json"))}):
            if run != out and (theirs := run_recording(run)) not in (None, recording):
                found.append(f"{run.relative_to(peers)} learnt from {theirs}")
    if not found:
        return
    where = ", ".join(str(d) for d in demo_dirs)
    text = (f"{out}: the demos at {where} are recording {recording}, but " + "; ".join(found) + ". Models compared "
            "with each other must learn from one recording")
    if not allow:
        raise RecordingError(f"{text}: train them again from this one (--fresh), bring back the recording they "
                             "learnt from, or pass --allow-other-recording (the report then marks every comparison "
                             "across recordings)")
    warnings.warn(f"{text}; --allow-other-recording: the report marks the comparisons across recordings",
                  RuntimeWarning, stacklevel=3)
