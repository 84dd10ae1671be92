"""Which recording of the demos each trained model of a run learnt from, from its event log.

    python repro/probes/model_recordings.py --root /tmp/v2root --preset cpu   # the run's own event log
    python repro/probes/model_recordings.py --log results/cpu/pipeline_events.log --preset cpu

A run that outlives its machine records its demos again on the next one (they are not carried),
and recordings made at one commit on different CPUs are not the same array for array
(`results/checks/demo_digests.json`). So the models of one table may have learnt from different
recordings. The pipeline's event log says when each demo set was recorded ("done demos
<sim>/<task>") and when each training last started before it finished; a training learns from
the set's recording done last before that start (a training that moved machines started again
from step 0, after the set was recorded again there). Each recording of a set is numbered in
order, named by when it was done, and matched to the demo-digest record taken of it (the first
record of that set, at the run's commit, after the recording and before the next one), whose
machine, boot and CPU say where it was made, and whose digest says which recordings of the set
are the same demos array for array. Written as JSON (`--out`, default
results/checks/model_recordings.json): per model, its training's start and end and its
recording; per recording, its models.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from datetime import datetime
from pathlib import Path

from srg.files import write_json_atomic
from srg.layout import SOURCE_ROOT, Layout
from srg.pipeline.events import event_stage, log_events

DIGESTS = SOURCE_ROOT / "results" / "checks" / "demo_digests.json"
OUT = SOURCE_ROOT / "results" / "checks" / "model_recordings.json"


def set_of(model: str) -> str:
    """The demo set ("<sim>/<task>") a model ("<sim>/<task>/<variant>[/seed-k]") trains on."""
    return "/".join(model.split("/")[:2])


def recordings_and_trainings(log: Path) -> tuple[dict[str, list[datetime]], dict[str, tuple[datetime, datetime]]]:
    """From an event log: each demo set's recordings (the times its demos stage finished, in
    order) and each finished training's last start before it finished, and that finish."""
    recorded: dict[str, list[datetime]] = defaultdict(list)
    started: dict[str, datetime] = {}
    trained: dict[str, tuple[datetime, datetime]] = {}
    for at, what, text in log_events(log):
        stage = event_stage(what, text)
        if not stage or " " not in stage:
            continue
        kind, name = stage.split(" ", 1)
        if kind == "demos" and what == "done":
            recorded[name].append(at)
        elif kind == "train" and what == "start":
            started[name] = at
        elif kind == "train" and what == "done" and name in started:
            trained[name] = (started[name], at)
    return dict(recorded), trained


def digest_record_of(records: list[dict], demo_set: str, done: datetime, until: datetime | None,
                     commit: str | None) -> dict | None:
    """The first demo-digest record of `demo_set` taken after its recording finished at `done`
    and before the next recording (`until`), at `commit` when one is given."""
    for r in sorted(records, key=lambda r: r["recorded_at"]):
        at = datetime.fromisoformat(r["recorded_at"])
        s = r.get("sets", {}).get(demo_set)
        if s is None or at < done or (until is not None and at >= until):
            continue
        if commit is None or s.get("git_commit", "").startswith(commit):
            return {"recorded_at": r["recorded_at"], "machine": r.get("machine"), "cpu": r.get("cpu"),
                    "sha256": s["sha256"]}
    return None


def model_recordings(log: Path, digests: list[dict], commit: str | None = None) -> dict:
    """Per model, the recording it learnt from; per recording of each set, its models, the digest
    record taken of it (None where none was) and the other recordings of the set with the same
    digest (the same demos array for array)."""
    recorded, trained = recordings_and_trainings(log)
    models, sets = {}, {}
    for demo_set, times in sorted(recorded.items()):
        sets[demo_set] = [{"recording": i + 1, "done": t.isoformat(), "models": [],
                           "digest": digest_record_of(digests, demo_set, t, times[i + 1] if i + 1 < len(times) else None,
                                                      commit)}
                          for i, t in enumerate(times)]
        for r in sets[demo_set]:
            sha = (r["digest"] or {}).get("sha256")
            r["same_as"] = [o["recording"] for o in sets[demo_set]
                            if sha and o is not r and (o["digest"] or {}).get("sha256") == sha]
    for model, (start, done) in sorted(trained.items()):
        times = recorded.get(set_of(model), [])
        before = [i for i, t in enumerate(times) if t <= start]
        entry = {"train_started": start.isoformat(), "train_done": done.isoformat(),
                 "recording": before[-1] + 1 if before else None}
        models[model] = entry
        if before:
            sets[set_of(model)][before[-1]]["models"].append(model)
    return {"models": models, "recordings": sets}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--root", type=Path, help="the run root: reads runs/<preset>/pipeline/pipeline.log")
    where.add_argument("--log", type=Path, help="an event log itself (a collected run's pipeline_events.log)")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--digests", type=Path, default=DIGESTS, help="the demo-digest records to match")
    ap.add_argument("--commit", default=None, help="only digest records of demos recorded at this commit")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    log = args.log or Layout(args.preset, args.root.resolve()).pipeline_logs() / "pipeline.log"
    if not log.is_file():
        ap.error(f"no event log at {log}")
    digests = json.loads(args.digests.read_text())["records"] if args.digests.is_file() else []
    out = {"what": __doc__.splitlines()[0], "event_log": str(log),
           "command": "python repro/probes/model_recordings.py " + (f"--log {args.log}" if args.log else
                                                            f"--root {args.root} --preset {args.preset}"),
           **model_recordings(log, digests, args.commit)}
    write_json_atomic(args.out, out)
    per_set = {s: [len(r["models"]) for r in rs] for s, rs in out["recordings"].items()}
    print(json.dumps({"models": len(out["models"]), "models_per_recording": per_set}))


if __name__ == "__main__":
    main()
