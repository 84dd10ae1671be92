"""The episodes store: results/<preset>/<sim>/episodes.csv, one row per evaluated episode.

Rows are appended one at a time, each under the file's lock and flushed before it is released,
so a sweep killed at any point keeps every row it wrote and a rerun skips them, and the sweeps of
different models can write one file at the same time; one model is swept by one process at a
time (`model_lock`). A model's rows are
those whose `MODEL_KEYS` match; each row carries the hash of the model that made it
(`model_hash`: the policy checkpoint and the perception weights the variant reads), so rows of
a retrained model are never mixed in silently. The report, the sweep and `repro/` read rows
through here.
"""

from __future__ import annotations

import csv
import fcntl
import hashlib
import os
from contextlib import contextmanager
from pathlib import Path

from srg.files import atomic_open

EPISODE_FIELDS = ["task", "sim", "train_sim", "variant", "preset", "exposure_ms", "trial", "seed", "placement",
                  "tsr", "grasp_attempts", "grasp_successes", "steps", "sim_seconds", "wall_seconds",
                  "end_reason", "checkpoint", "git_commit"]
MODEL_KEYS = ("task", "sim", "train_sim", "variant", "preset")  # the rows of one evaluated model


class StoreError(RuntimeError):
    """An episodes file that cannot be used as asked; the message names it and says what to do."""


def model_key(task: str, sim: str, variant: str, preset: str, train_sim: str | None = None) -> dict:
    return {"task": task, "sim": sim, "train_sim": train_sim or sim, "variant": variant, "preset": preset}


def format_exposure(exposure_ms: float) -> str:
    return f"{exposure_ms:g}"


@contextmanager
def _file_lock(path: Path):
    """The episodes file's own lock, held for each append, rewrite and repair (blocking: each
    holds it for the time one row takes to write)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def _drop_torn_tail(path: Path) -> None:
    """A last line cut short by a kill mid-write (no newline) is dropped from the file: its
    episode was not recorded and runs again."""
    with _file_lock(path):
        data = path.read_bytes()
        if data and not data.endswith(b"\n"):
            with open(path, "r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)


def read_rows(path: Path) -> list[dict]:
    """The rows of an episodes.csv (a torn last line repaired first, see `_drop_torn_tail`)."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return []
    with open(path, "rb") as f:
        f.seek(-1, os.SEEK_END)
        torn = f.read(1) != b"\n"
    if torn:
        _drop_torn_tail(path)
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames != EPISODE_FIELDS:
            raise StoreError(f"{path}: columns {reader.fieldnames} are not the episode columns {EPISODE_FIELDS}; "
                             "write to another --out")
        return list(reader)


def model_rows(rows: list[dict], model: dict) -> list[dict]:
    return [r for r in rows if all(r[k] == model[k] for k in MODEL_KEYS)]


def drop_model_rows(path: Path, model: dict) -> list[dict]:
    """Rewrite `path` without `model`'s rows (atomically, under the file's lock, so rows that
    other sweeps append meanwhile are kept); returns the rows kept."""
    path = Path(path)
    with _file_lock(path):
        kept = [r for r in read_rows(path) if any(r[k] != model[k] for k in MODEL_KEYS)]
        with atomic_open(path, newline="") as f:
            w = csv.DictWriter(f, EPISODE_FIELDS)
            w.writeheader()
            w.writerows(kept)
    return kept


def cells_left(rows_of_model: list[dict], exposures: list[float], trials: int) -> list[tuple[float, int]]:
    """The (exposure, trial) cells, trial-major, that none of one model's rows holds."""
    done = {(float(r["exposure_ms"]), int(r["trial"])) for r in rows_of_model}
    return [(e, i) for i in range(trials) for e in exposures if (e, i) not in done]


def model_hash(checkpoint: Path, variant, perception_dir: Path) -> str:
    """sha256 (16 hex digits) of the policy checkpoint followed by the perception weights the
    variant reads: a retrained depth student or detector changes the episodes as a retrained
    policy does. A variant that reads none gets its checkpoint's own hash."""
    from srg.perception import weights_files
    from srg.variants import perception_used

    h = hashlib.sha256()
    for path in [checkpoint, *weights_files(*perception_used(variant), perception_dir)]:
        if not path.exists():
            raise StoreError(f"{variant.name} reads {path}, which does not exist; train it first "
                             "(`make perception` or `srg perception train-depth|train-grasp`)")
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:16]


@contextmanager
def model_lock(path: Path, model: dict):
    """One sweep of a model into one episodes file at a time (a second would run its cells
    again). The lock files live in a hidden folder beside the file."""
    path = Path(path).resolve()
    folder = path.parent / f".{path.name}.locks"
    folder.mkdir(parents=True, exist_ok=True)
    name = "_".join(model[k] for k in MODEL_KEYS)
    with open(folder / f"{name}.lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreError(f"another sweep of {name} is writing {path}; wait for it or write to another "
                             "--out") from None
        yield


@contextmanager
def appender(path: Path):
    """Yields `append(row)`, which adds one row to `path` under its lock and flushes it (the
    file is opened for each row, so a rewrite by `drop_model_rows` is never written past)."""
    path = Path(path)

    def append(row: dict) -> None:
        with _file_lock(path), open(path, "a", newline="") as f:
            writer = csv.DictWriter(f, EPISODE_FIELDS)
            if f.tell() == 0:
                writer.writeheader()
            writer.writerow(row)
            f.flush()  # a row is on disk the moment its episode ends

    yield append
