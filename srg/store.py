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
import io
import math
import os
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from srg.exposures import canonical_exposure
from srg.files import atomic_open, naming

EPISODE_FIELDS = ["task", "sim", "train_sim", "variant", "train_seed", "preset", "split", "exposure_ms", "trial",
                  "seed", "placement", "target", "tsr", "grasp_attempts", "grasp_successes", "air_closes", "steps",
                  "sim_seconds", "wall_seconds", "end_reason", "checkpoint", "git_commit", "device", "precision",
                  "recording", "grasps_failed_strategy", "grasps_failed_slip", "grasps_failed_dropped"]
# an episode's failed grasp attempts by how they failed (srg.tasks.monitor.GRASP_FAILURES)
GRASP_FAILURE_FIELDS = ("grasps_failed_strategy", "grasps_failed_slip", "grasps_failed_dropped")
MODEL_KEYS = ("task", "sim", "train_sim", "variant", "train_seed", "preset")  # the rows of one evaluated model
SPLITS = ("val", "test")  # evaluation seeds: `val` for whatever chooses, `test` for the tables alone

# The columns before the measurement protocol's second version. Such a file is read as it is:
# its rows were made by training seed 0 on the seeds that are now the `val` range, with the
# first-contact grasp metric and no count of closes on air (left empty). The first append
# rewrites it in today's columns (`prepare_for_append`).
EPISODE_FIELDS_V1 = ["task", "sim", "train_sim", "variant", "preset", "exposure_ms", "trial", "seed", "placement",
                     "tsr", "grasp_attempts", "grasp_successes", "steps", "sim_seconds", "wall_seconds",
                     "end_reason", "checkpoint", "git_commit"]
# The columns before rows counted how their failed grasp attempts failed: not recorded, empty.
EPISODE_FIELDS_V6 = EPISODE_FIELDS[:-len(GRASP_FAILURE_FIELDS)]
# The columns before rows named the demo recording their model learnt from
# (`srg.data.demos.recording_digest`): unknown, left empty.
EPISODE_FIELDS_V5 = EPISODE_FIELDS_V6[:-1]
# The columns before rows named the precision the policy's convolutions ran in: it was the one
# the policy trained in (its config.json says which), left empty.
EPISODE_FIELDS_V4 = EPISODE_FIELDS_V5[:-1]
# The columns before rows named the episode's target object: every such row is of a task with
# one target (PickBig), which an empty `target` stands for.
EPISODE_FIELDS_V3 = [f for f in EPISODE_FIELDS_V4 if f != "target"]
# The columns before rows named the device their networks ran on: every such row ran on the CPU.
EPISODE_FIELDS_V2 = EPISODE_FIELDS_V3[:-1]
# Older headers, and what their rows read as in today's columns; the first append rewrites such
# a file in today's columns (`prepare_for_append`).
_UNRECORDED_FAILURES = dict.fromkeys(GRASP_FAILURE_FIELDS, "")
OLDER_COLUMNS = {tuple(EPISODE_FIELDS_V1): {"train_seed": "0", "split": "val", "air_closes": "", "device": "cpu",
                                            "target": "", "precision": "", "recording": "", **_UNRECORDED_FAILURES},
                 tuple(EPISODE_FIELDS_V2): {"device": "cpu", "target": "", "precision": "", "recording": "",
                                            **_UNRECORDED_FAILURES},
                 tuple(EPISODE_FIELDS_V3): {"target": "", "precision": "", "recording": "", **_UNRECORDED_FAILURES},
                 tuple(EPISODE_FIELDS_V4): {"precision": "", "recording": "", **_UNRECORDED_FAILURES},
                 tuple(EPISODE_FIELDS_V5): {"recording": "", **_UNRECORDED_FAILURES},
                 tuple(EPISODE_FIELDS_V6): dict(_UNRECORDED_FAILURES)}


class StoreError(RuntimeError):
    """An episodes file that cannot be used as asked; the message names it and says what to do."""


def model_key(task: str, sim: str, variant: str, preset: str, train_sim: str | None = None,
              train_seed: int = 0) -> dict:
    return {"task": task, "sim": sim, "train_sim": train_sim or sim, "variant": variant,
            "train_seed": str(int(train_seed)), "preset": preset}


def is_v1(row: dict) -> bool:
    """A row of the first protocol (first-contact GSR, no air_closes), read from an old file."""
    return row["air_closes"] == ""


# Fields that must parse, and how: a row that does not is reported with its line number.
NUMERIC_FIELDS = {"train_seed": int, "exposure_ms": float, "trial": int, "seed": int, "tsr": int,
                  "grasp_attempts": int, "grasp_successes": int, "air_closes": int, "steps": int,
                  "sim_seconds": float, "wall_seconds": float}


@dataclass
class EpisodesFile:
    """What an episodes file holds, read without changing a byte of it."""

    path: Path
    rows: list[dict]
    bad_lines: list[tuple[int, str]]  # (line number, why) of rows that do not parse
    torn_tail: bool  # the last line has no newline: a kill mid-write; its episode runs again
    older_columns: bool = False  # written in an older version's columns (OLDER_COLUMNS)

    def check(self) -> "EpisodesFile":
        """Raise a StoreError listing the rows that do not parse, if any."""
        if self.bad_lines:
            shown = "; ".join(f"line {n}: {why}" for n, why in self.bad_lines[:10])
            more = f" (and {len(self.bad_lines) - 10} more)" if len(self.bad_lines) > 10 else ""
            raise StoreError(f"{self.path}: {len(self.bad_lines)} row(s) are not valid episodes: {shown}{more}; "
                             "`srg eval ... --repair` drops them (keeping a backup beside the file)")
        return self


def _parse_problem(row: dict, names: dict[str, frozenset]) -> str | None:
    if None in row or any(v is None for v in row.values()):  # DictReader's marks of a short or long row
        given = sum(v is not None for k, v in row.items() if k is not None) + len(row.get(None) or [])
        return f"{given} fields where {len(EPISODE_FIELDS)} belong"
    for field, kind in NUMERIC_FIELDS.items():
        if field == "air_closes" and row[field] == "":
            continue  # a first-protocol row: not counted then
        try:
            kind(row[field])
        except ValueError:
            return f"{field} = {row[field]!r} is not a number"
    if row["split"] not in SPLITS:
        return f"split = {row['split']!r} is not one of {', '.join(SPLITS)}"
    return _range_problem(row, names)


def _range_problem(row: dict, names: dict[str, frozenset]) -> str | None:
    """Why a row that parses cannot be an episode: a value out of its range, or a name that is
    not registered (a report would count it as it stands)."""
    if row["tsr"] not in ("0", "1"):
        return f"tsr = {row['tsr']!r} is not 0 or 1"
    for field in ("train_seed", "trial", "seed", "grasp_attempts", "grasp_successes", "steps"):
        if int(row[field]) < 0:
            return f"{field} = {row[field]} is negative"
    if row["air_closes"] != "" and int(row["air_closes"]) < 0:
        return f"air_closes = {row['air_closes']} is negative"
    if int(row["grasp_successes"]) > int(row["grasp_attempts"]):
        return f"grasp_successes = {row['grasp_successes']} is more than grasp_attempts = {row['grasp_attempts']}"
    failures = [row.get(f, "") for f in GRASP_FAILURE_FIELDS]
    if any(failures):  # rows from before they were counted leave them empty
        try:
            counts = [int(v) for v in failures]
        except ValueError:
            return f"{', '.join(GRASP_FAILURE_FIELDS)} = {', '.join(map(repr, failures))} are not counts"
        if min(counts) < 0 or sum(counts) > int(row["grasp_attempts"]) - int(row["grasp_successes"]):
            return (f"{', '.join(GRASP_FAILURE_FIELDS)} = {', '.join(failures)} are not within the "
                    f"{int(row['grasp_attempts']) - int(row['grasp_successes'])} failed attempt(s)")
    exposure = float(row["exposure_ms"])
    if not (math.isfinite(exposure) and exposure > 0):
        return f"exposure_ms = {row['exposure_ms']!r} is not a positive number of milliseconds"
    for field in ("sim_seconds", "wall_seconds"):
        if not (math.isfinite(float(row[field])) and float(row[field]) >= 0):
            return f"{field} = {row[field]!r} is not a duration"
    for field, known in names.items():
        if row[field] not in known:
            return f"{field} = {row[field]!r} is not registered ({', '.join(sorted(known))})"
    return None


def registered_names() -> dict[str, frozenset]:
    """The names a row may carry: the tasks, simulators and variants registered now (a task or
    variant file a user adds included)."""
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS
    from srg.variants import VARIANTS

    sims = frozenset(SIMULATORS.names())
    return {"task": frozenset(TASKS.names()), "sim": sims, "train_sim": sims, "variant": frozenset(VARIANTS.names())}


def _file_problems(rows: list[tuple[int, dict]]) -> list[tuple[int, str]]:
    """Rows that parse and are in range, but contradict the file: a cell (model, split, exposure,
    trial) written twice (the later is the extra), or a model's rows of one split from two models
    (a checkpoint hash other than its first row's: the rows of a retrained model replace the
    old ones, `srg eval --fresh`, and are never mixed with them)."""
    seen, first_hash, problems = set(), {}, []
    for _, row in rows:
        first_hash.setdefault((*(row[k] for k in MODEL_KEYS), row["split"]), row["checkpoint"])
    for line, row in rows:
        model = (*(row[k] for k in MODEL_KEYS), row["split"])
        cell = (*model, canonical_exposure(row["exposure_ms"]), int(row["trial"]))
        if cell in seen:
            problems.append((line, f"the cell ({row['variant']}, {row['split']}, {row['exposure_ms']} ms, trial "
                                   f"{row['trial']}) is written twice"))
        elif row["checkpoint"] != first_hash[model]:
            problems.append((line, f"checkpoint {row['checkpoint']} is not the model's of its other rows "
                                   f"({first_hash[model]}): two models' rows mixed"))
        seen.add(cell)
    return problems


def read_episodes(path: Path, registered: bool = True) -> EpisodesFile:
    """Read an episodes file; never writes. A file whose header is not the episode columns (of
    today, or of an older version: its rows are read with `OLDER_COLUMNS`' defaults) is an error
    naming it (nothing is read or changed); a torn last line is left out. `registered=False`
    accepts names that are not registered today: a committed probe's rows of a variant file
    that was not kept, read as a record, never counted into a table."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return EpisodesFile(path, [], [], False)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise StoreError(f"{path}: not an episodes file (not UTF-8 text: {e})") from None
    torn = not text.endswith("\n")
    if torn:
        text = text[:text.rfind("\n") + 1]
    try:
        reader = csv.DictReader(io.StringIO(text, newline=""))
        header = tuple(reader.fieldnames or ())
        if header != tuple(EPISODE_FIELDS) and header not in OLDER_COLUMNS:
            raise StoreError(f"{path}: not an episodes file: its columns {reader.fieldnames} are not "
                             f"{EPISODE_FIELDS}; write to another --out")
        defaults = OLDER_COLUMNS.get(header)
        parsed, bad, names = [], [], registered_names() if registered else {}
        for row in reader:
            if defaults is not None and None not in row and None not in row.values():
                row = {f: row[f] if f in row else defaults[f] for f in EPISODE_FIELDS}
            problem = _parse_problem(row, names)
            if problem:
                bad.append((reader.line_num, problem))
            else:
                parsed.append((reader.line_num, row))
    except csv.Error as e:
        raise StoreError(f"{path}: not readable as CSV ({e})") from None
    contradicting = _file_problems(parsed)
    dropped = {line for line, _ in contradicting}
    bad = sorted(bad + contradicting)
    return EpisodesFile(path, [row for line, row in parsed if line not in dropped], bad, torn, defaults is not None)


def read_rows(path: Path, registered: bool = True) -> list[dict]:
    """The rows of an episodes file, for readers: never writes; rows that are not valid
    episodes are an error listing their lines (`registered`: as `read_episodes`)."""
    return read_episodes(path, registered).check().rows


@contextmanager
def _file_lock(path: Path):
    """The episodes file's own lock (keyed by the resolved file, whatever path names it), held
    for each append, rewrite and repair (blocking: each holds it for the time one row takes)."""
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def prepare_for_append(path: Path, repair: bool = False) -> EpisodesFile:
    """What a writer does before it appends, under the file's lock: validate the header (a
    foreign file is an error and stays untouched), rewrite a file of older columns in today's
    (its rows keep their values, with `OLDER_COLUMNS`' defaults), drop a torn last line, and refuse
    rows that do not parse unless `repair`, which drops them and keeps the file as it was in
    `<name>.bak-<time>` beside it."""
    path = Path(path)
    with _file_lock(path):
        found = read_episodes(path)
        if found.bad_lines and not repair:
            found.check()
        if found.bad_lines:
            backup = path.with_name(f"{path.name}.bak-{time.strftime('%Y%m%dT%H%M%S')}")
            shutil.copy2(path, backup)
            _rewrite(path, found.rows)
        elif found.older_columns:
            _rewrite(path, found.rows)
        elif found.torn_tail:
            with open(path, "r+b") as f:
                _drop_torn_tail(f)
        return EpisodesFile(path, found.rows, [], False)


def _drop_torn_tail(f) -> None:
    """Cut a last line that has no newline (a writer killed mid-row) off the open binary file."""
    f.seek(0, os.SEEK_END)
    if f.tell() == 0:
        return
    f.seek(-1, os.SEEK_END)
    if f.read(1) != b"\n":
        f.seek(0)
        f.truncate(f.read().rfind(b"\n") + 1)


def _rewrite(path: Path, rows: list[dict]) -> None:
    with atomic_open(path, newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        w.writerows(rows)


def model_rows(rows: list[dict], model: dict) -> list[dict]:
    return [r for r in rows if all(r[k] == model[k] for k in MODEL_KEYS)]


def drop_model_rows(path: Path, model: dict, split: str | None = None) -> list[dict]:
    """Rewrite `path` without `model`'s rows (of one split, if given), atomically, under the
    file's lock, so rows that other sweeps append meanwhile are kept; returns the rows kept."""
    path = Path(path)
    with _file_lock(path):
        kept = [r for r in read_rows(path)
                if any(r[k] != model[k] for k in MODEL_KEYS) or (split is not None and r["split"] != split)]
        _rewrite(path, kept)
    return kept


def cells_left(rows_of_model: list[dict], exposures: list[float], trials: int, split: str) -> list[tuple[float, int]]:
    """The (exposure, trial) cells of `split`, trial-major, that none of one model's rows holds."""
    done = {(canonical_exposure(float(r["exposure_ms"])), int(r["trial"])) for r in rows_of_model
            if r["split"] == split}
    return [(e, i) for i in range(trials) for e in exposures if (canonical_exposure(e), i) not in done]


def model_hash(checkpoint: Path, variant, perception_dir: Path) -> str:
    """sha256 (16 hex digits) of the policy checkpoint followed by the perception weights the
    variant reads: a retrained depth student or detector changes the episodes as a retrained
    policy does. A variant that reads none gets its checkpoint's own hash."""
    from srg.perception import weights_files

    h = hashlib.sha256()
    reads = variant.reads
    for path in [checkpoint, *weights_files(reads.depth_provider, reads.prompt_provider, perception_dir)]:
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
    name = "_".join(model[k] for k in MODEL_KEYS)  # one lock per model, whichever split it sweeps
    with open(folder / f"{name}.lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreError(f"another sweep of {name} is writing {path}; wait for it or write to another "
                             "--out") from None
        yield


def append_row(path: Path, row: dict, fields: list[str] = EPISODE_FIELDS) -> None:
    """Add one row to `path` under its lock and flush it. The file is opened for each row, so a
    rewrite by `drop_model_rows` is never written past, and a torn line that another writer left
    when it was killed is dropped first. `fields`: the file's columns (an episodes file's by
    default)."""
    line = io.StringIO(newline="")
    writer = csv.DictWriter(line, fields)
    with naming(path), _file_lock(path), open(path, "a+b") as f:
        _drop_torn_tail(f)
        f.seek(0, os.SEEK_END)
        if f.tell() == 0:
            writer.writeheader()
        writer.writerow(row)
        f.write(line.getvalue().encode())
        f.flush()  # a row is on disk the moment its episode ends
