"""repro/collect_run.py brings a finished run's results into a checkout, and refuses an
incomplete run, a row of another commit or split, and an invocation at a commit no re-run names."""

import csv
import json

import pytest
from conftest import load_repro_script

from srg.exposures import EXPOSURES_MS
from srg.store import EPISODE_FIELDS

RUN = "a" * 40
RERUN = "b" * 40


def _load():
    return load_repro_script("collect_run")


def _row(variant, exposure, trial, tsr, commit=RUN, split="test", seed=0):
    return {"task": "pickbig", "sim": "mujoco", "train_sim": "mujoco", "variant": variant, "train_seed": seed,
            "preset": "cpu", "split": split, "exposure_ms": f"{exposure:g}", "trial": trial,
            "seed": 2_000_000 + trial, "placement": "big_left", "target": "", "tsr": tsr, "grasp_attempts": 1,
            "grasp_successes": tsr, "air_closes": 0, "steps": 40, "sim_seconds": 4.0, "wall_seconds": 2.0,
            "end_reason": "success" if tsr else "time_limit", "checkpoint": "abc", "git_commit": commit,
            "device": "cpu"}


def _run_root(tmp_path, rows, events):
    root = tmp_path / "run"
    path = root / "results" / "cpu" / "mujoco" / "episodes.csv"
    path.parent.mkdir(parents=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        w.writerows(rows)
    log = root / "runs" / "cpu" / "pipeline" / "pipeline.log"
    log.parent.mkdir(parents=True)
    log.write_text("".join(f"2026-12-17T10:00:{i:02d} {line}\n" for i, line in enumerate(events)))
    return root


def _events(commit=RUN, finish=True):
    out = ["plan     1 to run, 0 done: -", f"commit   {commit}",
           "start    sweep mujoco/pickbig/dp on 1 core(s): srg eval ..."]
    if finish:
        out += ["done     sweep mujoco/pickbig/dp (0m05s)", "end      {}"]
    return out


def _rows(commit=RUN, **kw):
    return [_row("dp", t, i, int(i > 0), commit=commit, **kw) for t in EXPOSURES_MS for i in range(3)]


def test_a_complete_run_is_copied_with_its_commit_event_log_times_and_reports(tmp_path):
    collect = _load().collect
    root = _run_root(tmp_path, _rows(), _events())
    dest = tmp_path / "checkout"
    (dest / "results" / "cpu" / "old").mkdir(parents=True)  # the previous results leave
    (dest / "results" / "in_flight" / "cpu").mkdir(parents=True)  # and the copy carried between machines
    prov = {"git_commit": RUN, "packages": {"torch": "2.14.1"}, "platform": "Linux",
            "config": {"sim": "mujoco", "physics": {"timestep": 0.002}}}
    demos = root / "data" / "cpu" / "mujoco" / "pickbig" / "demos"
    demos.mkdir(parents=True)
    (demos / "provenance.json").write_text(json.dumps(prov))
    policy = root / "runs" / "cpu" / "mujoco" / "pickbig" / "dp"
    policy.mkdir(parents=True)
    (policy / "config.json").write_text(json.dumps({"seed": 0, "provenance": {**prov, "config": {"sim": "mujoco"}}}))
    summary = collect(root, "cpu", [], dest_root=dest, report_commit="c" * 40)
    out = dest / "results" / "cpu"
    assert not (out / "old").exists() and sorted(p.name for p in (dest / "results").iterdir()) == ["cpu"]
    run = json.loads((out / "run.json").read_text())
    assert run["commit"] == RUN and run["reruns"] == [] and run["report_commit"] == "c" * 40
    assert run["made_with"] == {"commits": {RUN: 2}, "packages": [{"torch": "2.14.1"}], "platforms": ["Linux"],
                                "physics": {"mujoco": {"timestep": 0.002}}}
    assert (out / "pipeline_events.log").read_text() == (root / "runs/cpu/pipeline/pipeline.log").read_text()
    times = json.loads((out / "pipeline_time.json").read_text())
    assert times["wall_seconds"] == 4.0 and times["kind_seconds"] == {"sweep": 1.0}
    assert (out / "mujoco" / "table1.md").exists() and summary["sims"] == ["mujoco"]
    assert _load().row_problems(out, run) == []


def test_an_incomplete_run_is_refused(tmp_path):
    module = _load()
    root = _run_root(tmp_path, _rows(), _events(finish=False))
    with pytest.raises(module.CollectError, match="not complete"):
        module.collect(root, "cpu", [], dest_root=tmp_path / "checkout", report_commit="c" * 40)


def test_rows_of_another_commit_need_a_listed_rerun(tmp_path):
    module = _load()
    rows = _rows() + [_row("full", t, i, 1, commit=RERUN) for t in EXPOSURES_MS for i in range(3)]
    again = ["plan     0 to run, 1 done: sweep mujoco/pickbig/dp", f"commit   {RERUN}", "end      {}"]
    root = _run_root(tmp_path, rows, _events() + again)
    with pytest.raises(module.CollectError, match="no re-run names"):
        module.collect(root, "cpu", [], dest_root=tmp_path / "checkout", report_commit="c" * 40, dry_run=True)
    rerun = {"sim": "mujoco", "train_sim": "mujoco", "task": "pickbig", "variant": "full", "train_seed": 0,
             "commit": RERUN, "why": "a fix"}
    wrong_model = {**rerun, "variant": "dp"}
    with pytest.raises(module.CollectError, match="expected"):
        module.collect(root, "cpu", [wrong_model], dest_root=tmp_path / "checkout", report_commit="c" * 40,
                       dry_run=True)
    summary = module.collect(root, "cpu", [rerun], dest_root=tmp_path / "checkout", report_commit="c" * 40,
                             dry_run=True)
    assert summary["reruns"] == [rerun] and not (tmp_path / "checkout").exists()  # a dry run writes nothing
    with pytest.raises(module.CollectError, match="lacks why"):
        module.collect(root, "cpu", [{k: v for k, v in rerun.items() if k != "why"}],
                       dest_root=tmp_path / "checkout", report_commit="c" * 40, dry_run=True)


def test_bounds_and_perception_evaluations_of_another_commit_are_refused(tmp_path):
    module = _load()
    root = _run_root(tmp_path, _rows(), _events())
    sim_dir = root / "results" / "cpu" / "mujoco"
    (sim_dir / "pickbig").mkdir()
    (sim_dir / "pickbig" / "perception_depth.json").write_text(json.dumps({"provenance": {"git_commit": RUN}}))
    with (sim_dir / "bounds.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, ["task", "split", "git_commit"])
        w.writeheader()
        w.writerow({"task": "pickbig", "split": "test", "git_commit": RUN})
    assert module.row_problems(root / "results" / "cpu", {"preset": "cpu", "commit": RUN}) == []
    (sim_dir / "pickbig" / "perception_grasp.json").write_text(json.dumps({"provenance": {"git_commit": RERUN}}))
    with pytest.raises(module.CollectError, match="perception_grasp.json: evaluated at"):
        module.collect(root, "cpu", [], dest_root=tmp_path / "checkout", report_commit="c" * 40, dry_run=True)


def test_a_val_row_or_a_dirty_commit_is_refused(tmp_path):
    module = _load()
    root = _run_root(tmp_path, _rows() + [_row("dp", 100, 7, 1, split="val")], _events())
    with pytest.raises(module.CollectError, match="split val"):
        module.collect(root, "cpu", [], dest_root=tmp_path / "checkout", report_commit="c" * 40, dry_run=True)
    dirty = _run_root(tmp_path / "d", _rows(commit=RUN + "+dirty"), _events(commit=RUN + "+dirty"))
    with pytest.raises(module.CollectError, match="not a clean commit"):
        module.collect(dirty, "cpu", [], dest_root=tmp_path / "checkout", report_commit="c" * 40, dry_run=True)
