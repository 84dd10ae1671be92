"""Bring a finished reproduction from its run root into the checkout's results/, checked.

    python repro/collect_run.py --root /tmp/v2root --preset cpu [--rerun FILE] [--dry-run]

A multi-session run (`make crosssim PRESET=cpu` with `SRG_ROOT` elsewhere) leaves its tables in
<root>/results/<preset>/ and its schedule in <root>/runs/<preset>/pipeline/pipeline.log. This:

1. refuses a run that is not complete: the event log's last invocation must have ended with
   every stage it planned done (run the pipeline once more: "0 to run" proves it);
2. takes the run's commit from the event log (its first invocation's) and refuses any episodes
   row that is not of that clean commit, or of the commit of a re-run that `--rerun` names
   (a JSON list of {sim, train_sim, task, variant, train_seed, commit, why}), of the test split
   and of this preset, and any floor and ceiling row or perception evaluation of another commit;
3. replaces results/<preset>/ with the run's (the old results stay in git history), and adds
   `run.json` (the commit, the re-runs, the report commit, and what the run's demos, models and
   perception recorded of their making: commits, package versions, platforms, physics), `pipeline_events.log` (the event
   log itself) and `pipeline_time.json` (`srg.pipeline.events.read_event_log` of it: the wall time of
   every invocation and in all, the seconds per stage and per stage kind), and removes the copy
   of the run that repro/carry_run.py carried between machines (results/in_flight/<preset>/);
4. writes every report again from the copied rows with this checkout's code, which must be a
   clean commit (`run.json` names it): the rows are the run's, the tables today's report's.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from srg.files import read_csv, write_json_atomic
from srg.layout import SOURCE_ROOT, Layout
from srg.pipeline.events import read_event_log
from srg.provenance import changed_files, describe_checkout
from srg.store import EPISODE_FIELDS, read_rows

from run_files import in_flight, run_events, run_record, run_times

RERUN_KEYS = ("sim", "train_sim", "task", "variant", "train_seed", "commit", "why")


class CollectError(RuntimeError):
    pass


def completed_run(event_log: Path) -> dict:
    """The event log's times, if its last invocation found or left the goal complete."""
    if not event_log.exists():
        raise CollectError(f"no event log at {event_log}")
    times = read_event_log(event_log)
    if not times["invocations"]:
        raise CollectError(f"{event_log}: no pipeline invocation in it")
    last = times["invocations"][-1]
    if not last["ended"] or last["failed"] or last["to_run"] is None or last["done"] < last["to_run"]:
        raise CollectError(f"{event_log}: the last invocation ({last['started']}) planned {last['to_run']} stages, "
                           f"{last['done']} finished, {last['failed']} failed"
                           f"{'' if last['ended'] else ', and it did not end'}: the run is not complete")
    return times


def model_key(row: dict) -> tuple[str, ...]:
    return (row["sim"], row["train_sim"], row["task"], row["variant"], str(row["train_seed"]))


def row_problems(results: Path, run: dict) -> list[str]:
    """Why the rows under `results` (<sim>/episodes.csv) are not all of `run`'s commit (or a
    listed re-run's), the test split, `run`'s preset and today's columns, and why the floors and
    ceilings (<sim>/bounds.csv) and the perception evaluations (<sim>/<task>/perception_*.json)
    are not of the run's commit; empty when they all are."""
    reruns = {model_key(r): r["commit"] for r in run.get("reruns", [])}
    files = sorted(results.glob("*/episodes.csv"))
    if not files:
        return [f"{results}: no <sim>/episodes.csv"]
    problems = []
    for path in files:
        with path.open(newline="") as f:
            header = f.readline().strip().split(",")
        if header != list(EPISODE_FIELDS):
            problems.append(f"{path}: not today's columns")
        for n, r in enumerate(read_rows(path), start=2):
            expected = reruns.get(model_key(r), run["commit"])
            if r["git_commit"] != expected:
                problems.append(f"{path}:{n} {'/'.join(model_key(r))}: commit {r['git_commit']}, expected {expected}")
            if r["split"] != "test" or r["preset"] != run["preset"]:
                problems.append(f"{path}:{n}: split {r['split']}, preset {r['preset']}")
    for path in sorted(results.glob("*/bounds.csv")):
        for n, r in enumerate(read_csv(path), start=2):
            if r["git_commit"] != run["commit"] or r["split"] != "test":
                problems.append(f"{path}:{n}: commit {r['git_commit']}, split {r['split']}")
    for path in sorted(results.glob("*/*/perception_*.json")):
        commit = json.loads(path.read_text()).get("provenance", {}).get("git_commit")
        if commit != run["commit"]:
            problems.append(f"{path}: evaluated at {commit}, expected {run['commit']}")
    return problems


def run_provenance(source: Layout) -> dict:
    """What the run's demos, perception models and policies recorded of how they were made (the
    provenance JSON beside each): the commits they name (how many files each), the package
    versions and platforms they ran with (one entry when the whole run used one), and each
    simulator's physics parameters as its demos recorded them."""
    commits, packages, platforms, physics = {}, [], [], {}
    files = sorted(source.root.glob(f"data/{source.preset}/*/*/demos/provenance.json")) + \
        sorted(source.root.glob(f"runs/{source.preset}/**/*.json"))
    for path in files:
        try:
            record = json.loads(path.read_text())
        except ValueError:
            continue
        prov = record.get("provenance", record) if isinstance(record, dict) else {}
        if not isinstance(prov, dict) or "git_commit" not in prov:
            continue
        commits[prov["git_commit"]] = commits.get(prov["git_commit"], 0) + 1
        for seen, value in ((packages, prov.get("packages")), (platforms, prov.get("platform"))):
            if value is not None and value not in seen:
                seen.append(value)
        sim = prov.get("config", {}).get("sim")
        if path.name == "provenance.json" and sim and "physics" in prov.get("config", {}):
            physics.setdefault(sim, prov["config"]["physics"])
    return {"commits": commits, "packages": packages, "platforms": platforms, "physics": physics}


def _clean_head() -> str:
    """This checkout's commit; refused when its code or configs differ from it."""
    changed = changed_files(SOURCE_ROOT)
    if changed is None or changed:
        raise CollectError("the reports are written by this checkout's code, which "
                           + ("is not a git checkout" if changed is None else
                              "has uncommitted changes:\n  " + "\n  ".join(changed)))
    return describe_checkout(SOURCE_ROOT)


def collect(root: Path, preset: str, reruns: list[dict], dest_root: Path = SOURCE_ROOT, dry_run: bool = False,
            report_commit: str | None = None) -> dict:
    """Check the run under `root` and bring its results to `dest_root`; `report_commit` is the
    commit whose code writes the reports (default: this checkout's, which must be clean)."""
    source = Layout(preset, root)
    event_log = source.pipeline_logs() / "pipeline.log"
    times = completed_run(event_log)
    run = {"preset": preset, "commit": times["invocations"][0]["commit"], "reruns": reruns}
    if not run["commit"] or run["commit"].endswith("+dirty"):
        raise CollectError(f"{event_log}: the run started at {run['commit']!r}, not a clean commit")
    for r in reruns:
        missing = [k for k in RERUN_KEYS if k not in r]
        if missing:
            raise CollectError(f"a re-run lacks {', '.join(missing)}: {r}")
    unexpected = sorted(set(times["commits"]) - {run["commit"]} - {r["commit"] for r in reruns})
    if unexpected:
        raise CollectError(f"{event_log}: invocations at {', '.join(unexpected)}, which no re-run names")
    problems = row_problems(source.preset_results(), run)
    if problems:
        raise CollectError(f"{len(problems)} problem(s) in the run's rows:\n  " + "\n  ".join(problems[:20]))
    report_commit = report_commit or _clean_head()
    sims = sorted(p.parent.name for p in source.preset_results().glob("*/episodes.csv"))
    summary = {**run, "report_commit": report_commit, "sims": sims, "wall_seconds": times["wall_seconds"],
               "unlogged_at_most_seconds": times["unlogged_at_most_seconds"],
               "invocations": len(times["invocations"])}
    if dry_run:
        return summary

    # the copy is assembled under a staging root and moved into place whole
    layout = Layout(preset, dest_root)
    staging = Layout(preset, dest_root / "results" / f".{preset}.collect")
    shutil.rmtree(staging.root, ignore_errors=True)
    shutil.copytree(source.preset_results(), staging.preset_results())
    shutil.copyfile(event_log, run_events(staging))
    write_json_atomic(run_times(staging), {"command": f"read_event_log({run_events(layout).name})", **times})
    write_json_atomic(run_record(staging), {**run, "report_commit": report_commit, "run_root": str(root),
                                             "made_with": run_provenance(source),
                                             "collected_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                             "command": "python repro/collect_run.py " + " ".join(sys.argv[1:])})
    shutil.rmtree(layout.preset_results(), ignore_errors=True)
    staging.preset_results().rename(layout.preset_results())
    shutil.rmtree(staging.root)
    shutil.rmtree(in_flight(layout), ignore_errors=True)  # its records, carried between machines, are in now
    if in_flight(layout).parent.is_dir() and not any(in_flight(layout).parent.iterdir()):
        in_flight(layout).parent.rmdir()

    from srg.context import RunContext
    from srg.presets import PRESETS
    from srg.report.crosssim import crosssim_report
    from srg.report.table1 import report

    ctx = RunContext(PRESETS.get(preset), layout)
    summary["reports"] = [report(ctx, sim)["table"] for sim in sims]
    if len(sims) > 1:
        summary["reports"].append(crosssim_report(ctx)["report"])
    return summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True, help="the run root (SRG_ROOT of the run)")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--rerun", type=Path, default=None, help="a JSON list of the models re-run at another commit")
    ap.add_argument("--dry-run", action="store_true", help="check the run, copy and write nothing")
    ap.add_argument("--dest", type=Path, default=SOURCE_ROOT,
                    help="the root whose results/ receives it (default: this checkout; another to rehearse)")
    args = ap.parse_args()
    reruns = json.loads(args.rerun.read_text()) if args.rerun else []
    try:
        print(json.dumps(collect(args.root.resolve(), args.preset, reruns, dest_root=args.dest.resolve(),
                                 dry_run=args.dry_run)))
    except CollectError as e:
        sys.exit(f"collect_run: {e}")


if __name__ == "__main__":
    main()
