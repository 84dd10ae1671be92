"""Carry a multi-session run's finished work from one machine to the next, through git.

    python repro/carry_run.py save    --root /tmp/v2root --preset cpu   # before a session ends; commit what it writes
    python repro/carry_run.py restore --root /tmp/v2root --preset cpu   # on a new machine, before the pipeline
    python repro/carry_run.py status  --root /tmp/v2root --preset cpu   # what differs between the two

A run root lives on one machine, and a machine may be replaced between sessions, taking every
checkpoint and row with it. `save` copies the run's small, finished records into the checkout
(`run_files.in_flight`, results/in_flight/<preset>/), where a commit keeps them:

- results/<preset>/ of the root: every episodes row, the perception evaluations, the floors and
  ceilings, the pixel comparisons and the reports written so far;
- the pipeline's event log (runs/<preset>/pipeline/pipeline.log), which times the whole run;
- what the demos, perception models and policies recorded of their making (their JSON files and
  train_log.csv), which `collect_run.py` puts in run.json;
- the perception models' weights, up to 8 MB a file (the cpu preset's depth student is 7.4 MB,
  its detector 3.0 MB, 62 MB for its twelve): they cost most of the first stages' time (about
  2 h) to train again, and with them carried every policy of the run reads the same depth
  student and detector, whichever machine trained it, and the hash in every row can be checked.

Policy checkpoints, resume states and the demos themselves (hundreds of MB) stay behind. `restore` puts the records back into a new machine's root, and the pipeline, run again
at the run's commit, goes on from them: a sweep whose rows are complete is done without its
model, so a model is trained again only if one of its sweeps is unfinished, and the demos and
perception models only for the stages that still need them. A model trained again that differs
from the one that made its rows (its hash is in every row) is not patched: its sweep stops with
`srg eval`'s error, and is run again with `--fresh` at the same commit.

CSV files and the event log are copied up to their last whole line, since a sweep may be
appending to them; `carried.json` lists every file with its sha256, and `restore` checks them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import time
from pathlib import Path

from srg.files import write_json_atomic
from srg.layout import SOURCE_ROOT, Layout
from srg.provenance import machine

from run_files import in_flight

INDEX = "carried.json"
README = """# A run in flight: {preset}

The finished records of the reproduction running under `{root}` at commit {commit}, saved
{saved_at} by `{command}` ({files} files). They are here so that the run survives its machine:
on a new one, `python repro/carry_run.py restore --root R --preset {preset}` puts them into a
new root R, and the pipeline, run again at {commit} with `--root R`, goes on from them;
{again}.
`repro/collect_run.py` removes this folder when it brings the finished run into results/{preset}/.
"""
LINE_FILES = (".csv", ".log")  # appended to while the run goes on: cut at their last whole line
WEIGHTS_MAX_BYTES = 8 << 20  # perception weights above this stay behind with the checkpoints


class CarryError(RuntimeError):
    pass


def carried_files(layout: Layout) -> list[Path]:
    """The files of a run root that `save` carries, relative to the root, sorted."""
    from srg.perception import DEPTH_WEIGHTS, DETECTOR_WEIGHTS

    root, p = layout.root, layout.preset
    weights = {*DEPTH_WEIGHTS.values(), *DETECTOR_WEIGHTS.values()}
    found = [*layout.preset_results().rglob("*"),
             layout.pipeline_logs() / "pipeline.log",
             *root.glob(f"data/{p}/*/*/demos/provenance.json"),
             *(f for f in (root / "runs" / p).rglob("*") if f.suffix == ".json" or f.name == "train_log.csv"),
             *(f for f in root.glob(f"runs/{p}/*/*/perception/*")
               if f.name in weights and f.stat().st_size <= WEIGHTS_MAX_BYTES)]
    return sorted({f.relative_to(root) for f in found if f.is_file() and _is_record(f.relative_to(root))})


def _is_record(rel: Path) -> bool:
    """Whether a file of the root is a record, not a working file: hidden files and the store's
    lock files (`episodes.csv.lock`, empty, git-ignored, so a commit would never hold them) stay."""
    return not any(part.startswith(".") for part in rel.parts) and rel.suffix != ".lock"


def _snapshot(path: Path) -> bytes:
    data = path.read_bytes()
    if path.suffix in LINE_FILES and data and not data.endswith(b"\n"):
        data = data[:data.rfind(b"\n") + 1]  # a row being written: it is carried next time
    return data


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _run_of(layout: Layout) -> tuple[str | None, str | None]:
    """(the commit the run started at, the command line of its latest invocation, where its
    event log records one)."""
    from srg.pipeline.events import read_event_log

    log = layout.pipeline_logs() / "pipeline.log"
    invocations = read_event_log(log)["invocations"] if log.exists() else []
    if not invocations:
        return None, None
    return invocations[0]["commit"], invocations[-1].get("argv")


def save(root: Path, preset: str, dest: Path) -> dict:
    """Copy the root's carried files into `dest` (replacing what it held) with their index."""
    layout = Layout(preset, root)
    files = carried_files(layout)
    if not files:
        raise CarryError(f"{root}: nothing of preset {preset} to carry (no results/{preset}/ or event log)")
    staging = dest.with_name(f".{dest.name}.saving")
    shutil.rmtree(staging, ignore_errors=True)
    index = {}
    for rel in files:
        data = _snapshot(root / rel)
        (staging / rel).parent.mkdir(parents=True, exist_ok=True)
        (staging / rel).write_bytes(data)
        index[str(rel)] = {"sha256": _sha(data), "bytes": len(data)}
    commit, argv = _run_of(layout)
    record = {"preset": preset, "run_root": str(root), "run_commit": commit, "pipeline_argv": argv,
              "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine": machine(), "files": index,
              "command": "python repro/carry_run.py " + " ".join(sys.argv[1:])}
    write_json_atomic(staging / INDEX, record)
    again = (f"its last command line was `python -m srg {argv}`" if argv
             else "its event log does not record the command line that started it")
    (staging / "README.md").write_text(README.format(**{**record, "root": root, "files": len(index),
                                                        "commit": commit, "again": again}))
    shutil.rmtree(dest, ignore_errors=True)
    dest.parent.mkdir(parents=True, exist_ok=True)
    staging.rename(dest)
    return {k: v for k, v in record.items() if k != "files"} | {"files": len(index),
                                                               "bytes": sum(f["bytes"] for f in index.values())}


def read_index(src: Path) -> dict:
    path = src / INDEX
    if not path.exists():
        raise CarryError(f"{src}: no {INDEX}; nothing was saved there")
    record = json.loads(path.read_text())
    # an index saved before lock files were left out lists them, and git never held them
    record["files"] = {rel: f for rel, f in record["files"].items() if _is_record(Path(rel))}
    bad = [rel for rel, f in record["files"].items()
           if not (src / rel).is_file() or _sha((src / rel).read_bytes()) != f["sha256"]]
    if bad:
        raise CarryError(f"{src}: {len(bad)} file(s) missing or not what {INDEX} lists: {', '.join(bad[:5])}")
    return record


def compare(root: Path, src: Path) -> dict[str, list[str]]:
    """The carried files by their state in `root`: missing there, the same, or different."""
    out: dict[str, list[str]] = {"missing": [], "same": [], "different": []}
    for rel, f in read_index(src)["files"].items():
        here = root / rel
        state = "missing" if not here.exists() else "same" if _sha(_snapshot(here)) == f["sha256"] else "different"
        out[state].append(rel)
    return out


def restore(root: Path, preset: str, src: Path) -> dict:
    """Put the carried files into `root`. Refused when the root holds any of them with other
    contents: it has gone on from them (or is another run), and copying would lose its rows."""
    record = read_index(src)
    if record["preset"] != preset:
        raise CarryError(f"{src} carries preset {record['preset']}, not {preset}")
    states = compare(root, src)
    if states["different"]:
        raise CarryError(f"{root} holds {len(states['different'])} of the carried files with other contents "
                         f"({', '.join(states['different'][:5])}): it has gone on from them or is another run; "
                         "restore into a new root")
    for rel in states["missing"]:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / rel, root / rel)
    return {"preset": preset, "run_commit": record["run_commit"], "saved_at": record["saved_at"],
            "saved_on": record["machine"], "restored": len(states["missing"]), "already_there": len(states["same"])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("save", "restore", "status"))
    ap.add_argument("--root", type=Path, required=True, help="the run root (SRG_ROOT of the run)")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--carried", type=Path, default=None,
                    help="where the records are carried (default: this checkout's results/in_flight/<preset>)")
    args = ap.parse_args()
    carried = (args.carried or in_flight(Layout(args.preset, SOURCE_ROOT))).resolve()
    root = args.root.resolve()
    try:
        if args.action == "save":
            out = save(root, args.preset, carried)
        elif args.action == "restore":
            out = restore(root, args.preset, carried)
            out["next"] = (f"run the pipeline at {out['run_commit']} (a worktree of it) with --root {root}"
                           if out["run_commit"] else "the carried run has no event log yet")
        else:
            out = {k: len(v) for k, v in compare(root, carried).items()}
    except CarryError as e:
        sys.exit(f"carry_run: {e}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
