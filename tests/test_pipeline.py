"""The pipeline's scheduler on fake stages (order, parallelism, a failure stopping its dependants
only, resuming after a kill) and the Table 1 graph's plan (what is done is skipped, with its
inputs)."""

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from srg.context import RunContext
from srg.exposures import EXPOSURES_MS
from srg.layout import Layout
from srg.pipeline.events import ALIVE_SECONDS, estimate_seconds, read_event_log
from srg.pipeline.scheduler import PipelineError, Scheduler, Stage, grant_cores, plan
from srg.pipeline.stages import table1_stages
from srg.presets import PRESETS
from srg.sim import SIMULATORS
from srg.store import EPISODE_FIELDS
from srg.tasks import TASKS
from srg.variants import VARIANTS

SMOKE = PRESETS.get("smoke")


def fake(tmp: Path, name: str, deps=(), seconds=0.0, fail=False, kind="train", cores=(1, 1)) -> Stage:
    """A stage that records when it ran in tmp/<name>.json and is done once that file exists."""
    out = tmp / f"{name}.json"
    code = textwrap.dedent(f"""
        import json, sys, time
        t0 = time.time()
        with open({str(tmp / 'starts.log')!r}, "a") as f:
            f.write({name!r} + "\\n")
        time.sleep({seconds})
        if {fail}:
            sys.exit(3)
        json.dump({{"start": t0, "end": time.time(), "cores": int(sys.argv[1])}}, open({str(out)!r}, "w"))
    """)
    return Stage(name, kind, lambda n: [sys.executable, "-c", code, str(n)], deps=tuple(deps),
                 done=out.exists, cores=cores)


def times(tmp: Path, name: str) -> dict:
    return json.loads((tmp / f"{name}.json").read_text())


def starts(tmp: Path) -> list[str]:
    path = tmp / "starts.log"
    return path.read_text().split() if path.exists() else []


def run(stages, targets, tmp, cores=2):
    return Scheduler(stages, cores, tmp / "logs", poll_seconds=0.02, show_progress=False).run(targets)


def test_stages_run_after_what_they_need(tmp_path):
    stages = [fake(tmp_path, "c", deps=["b"]), fake(tmp_path, "b", deps=["a"]), fake(tmp_path, "a")]
    result = run(stages, ["c"], tmp_path)
    assert result.ran == ["a", "b", "c"] and not result.failed
    assert times(tmp_path, "a")["end"] <= times(tmp_path, "b")["start"] <= times(tmp_path, "b")["end"] \
        <= times(tmp_path, "c")["start"]
    assert (tmp_path / "logs" / "pipeline.log").read_text().count(" start ") == 3


def test_independent_stages_share_the_cores(tmp_path):
    stages = [fake(tmp_path, "a", seconds=1.0), fake(tmp_path, "b", seconds=1.0)]
    run(stages, ["a", "b"], tmp_path, cores=2)
    a, b = times(tmp_path, "a"), times(tmp_path, "b")
    assert max(a["start"], b["start"]) < min(a["end"], b["end"])  # they overlapped
    one = tmp_path / "one"
    one.mkdir()
    stages = [fake(one, "a", seconds=0.5), fake(one, "b", seconds=0.5)]
    run(stages, ["a", "b"], one, cores=1)
    a, b = times(one, "a"), times(one, "b")
    assert min(a["end"], b["end"]) <= max(a["start"], b["start"])  # one core: one after the other


def test_a_lone_stage_gets_every_core_and_side_by_side_stages_one_each(tmp_path):
    elastic = (1, 4)
    run([fake(tmp_path, "alone", cores=elastic)], ["alone"], tmp_path, cores=4)
    assert times(tmp_path, "alone")["cores"] == 4
    pair = [fake(tmp_path, "x", cores=elastic, seconds=0.3), fake(tmp_path, "y", cores=elastic, seconds=0.3)]
    run(pair, ["x", "y"], tmp_path, cores=2)
    assert times(tmp_path, "x")["cores"] == times(tmp_path, "y")["cores"] == 1


def test_grant_cores_leaves_room_for_the_stages_after():
    s = lambda name, lo, hi: Stage(name, "train", lambda n: [], cores=(lo, hi))
    assert [(x.name, n) for x, n in grant_cores([s("a", 1, 2)], 2, idle=True)] == [("a", 2)]
    assert [(x.name, n) for x, n in grant_cores([s("a", 1, 2), s("b", 1, 2), s("c", 1, 2)], 2, idle=True)] == \
        [("a", 1), ("b", 1)]
    assert grant_cores([s("a", 2, 2)], 1, idle=False) == []  # waits for a second core
    assert [n for _, n in grant_cores([s("a", 2, 2)], 1, idle=True)] == [1]  # nothing else could free one


def test_a_failed_stage_stops_its_dependants_only(tmp_path):
    stages = [fake(tmp_path, "bad", fail=True), fake(tmp_path, "child", deps=["bad"]),
              fake(tmp_path, "grandchild", deps=["child"]), fake(tmp_path, "other", seconds=0.2),
              fake(tmp_path, "after_other", deps=["other"])]
    result = run(stages, ["grandchild", "after_other"], tmp_path)
    assert result.failed == ["bad"]
    assert sorted(result.not_run) == ["child", "grandchild"]
    assert sorted(result.ran) == ["after_other", "other"]
    assert "child" not in starts(tmp_path)
    assert "exit 3" in (tmp_path / "logs" / "pipeline.log").read_text()


def test_done_stages_are_skipped_with_their_inputs(tmp_path):
    stages = [fake(tmp_path, "a"), fake(tmp_path, "b", deps=["a"]), fake(tmp_path, "c", deps=["b"])]
    (tmp_path / "b.json").write_text("{}")  # b's outputs exist: a is not needed for c
    todo, done = plan(stages, ["c"])
    assert [s.name for s in todo] == ["c"] and done == ["b"]
    assert run(stages, ["c"], tmp_path).ran == ["c"]
    assert starts(tmp_path) == ["c"]


def test_bad_graphs_are_errors(tmp_path):
    with pytest.raises(PipelineError, match="unknown stage"):
        plan([fake(tmp_path, "a", deps=["nope"])], ["a"])
    with pytest.raises(PipelineError, match="cycle"):
        plan([fake(tmp_path, "a", deps=["b"]), fake(tmp_path, "b", deps=["a"])], ["a"])


PIPELINE_SCRIPT = """
import sys
sys.path.insert(0, {tests!r})
from pathlib import Path
from test_pipeline import fake, run
tmp = Path({tmp!r})
stages = [fake(tmp, "first", seconds=0.2), fake(tmp, "slow", deps=["first"], seconds=30),
          fake(tmp, "last", deps=["slow"])]
run(stages, ["last"], tmp, cores=1)
"""


def test_a_killed_pipeline_resumes_where_it_stopped(tmp_path):
    script = PIPELINE_SCRIPT.format(tests=str(Path(__file__).parent), tmp=str(tmp_path))
    proc = subprocess.Popen([sys.executable, "-c", script], start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline and "slow" not in starts(tmp_path):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the pipeline and the stage it runs
    proc.wait(timeout=10)
    assert starts(tmp_path) == ["first", "slow"] and not (tmp_path / "slow.json").exists()
    stages = [fake(tmp_path, "first"), fake(tmp_path, "slow", deps=["first"]), fake(tmp_path, "last", deps=["slow"])]
    result = run(stages, ["last"], tmp_path, cores=1)
    assert result.ran == ["slow", "last"] and result.skipped_done == ["first"]
    assert starts(tmp_path) == ["first", "slow", "slow", "last"]


def test_demos_and_perception_start_before_trainings_that_are_ready_as_well(tmp_path):
    # a model's cross-simulator sweep needs the other simulator's perception: with it trained
    # first, every model is swept in both simulators as soon as it is trained
    stages = [fake(tmp_path, "train_a", kind="train"), fake(tmp_path, "perception_b", kind="perception"),
              fake(tmp_path, "demos_b", kind="demos"), fake(tmp_path, "sweep_a", kind="sweep", deps=["train_a"])]
    run(stages, ["sweep_a", "perception_b", "demos_b"], tmp_path, cores=1)
    assert sorted(starts(tmp_path)[:2]) == ["demos_b", "perception_b"]
    assert starts(tmp_path)[2:] == ["train_a", "sweep_a"]


def test_sigterm_stops_the_pipeline_and_its_stages_and_logs_them(tmp_path):
    script = PIPELINE_SCRIPT.format(tests=str(Path(__file__).parent), tmp=str(tmp_path))
    proc = subprocess.Popen([sys.executable, "-c", script], start_new_session=True, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline and "slow" not in starts(tmp_path):
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)  # the pipeline alone, as a batch system's time limit sends it
    _, err = proc.communicate(timeout=60)
    assert b"srg.signals.Stopped: stopped by SIGTERM" in err  # the Scheduler alone: no cli to print one line
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):  # the 30 s stage went with it
        os.killpg(proc.pid, 0)
    events = read_event_log(tmp_path / "logs" / "pipeline.log")
    [invocation] = events["invocations"]
    assert invocation["ended"] and invocation["done"] == 1 and events["finished"] == ["first"]
    assert " stopped  slow" in (tmp_path / "logs" / "pipeline.log").read_text()
    before = signal.getsignal(signal.SIGTERM)
    run([fake(tmp_path, "quick")], ["quick"], tmp_path)
    assert signal.getsignal(signal.SIGTERM) is before  # a run puts the caller's handlers back


# ------------------------------------------------------------------------ the Table 1 graph


def _write_complete_results(layout: Layout, sim: str) -> None:
    path = layout.episodes(sim)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        for task in TASKS.names():
            for v in VARIANTS.names():
                for t in EXPOSURES_MS:
                    for trial in range(SMOKE.eval.trials):
                        w.writerow({k: "0" for k in EPISODE_FIELDS} | {"split": "test",
                            "task": task, "sim": sim, "train_sim": sim, "variant": v, "preset": "smoke",
                            "exposure_ms": f"{t:g}", "trial": trial, "checkpoint": "committed"})
            for kind in ("depth", "grasp"):
                out = layout.perception_results(sim, task, kind)
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text("exposure_ms\n100\n")


def test_complete_committed_results_leave_only_the_report_to_run(tmp_path):
    layout = Layout("smoke", tmp_path)
    sims = SIMULATORS.names()
    stages, targets = table1_stages(RunContext.of(SMOKE, layout.root), sims, TASKS.names(), VARIANTS.names(), cores=2)
    todo, _ = plan(stages, targets["table1"])
    kinds = {s.kind for s in todo}
    assert {"demos", "perception", "train", "sweep", "report"} <= kinds  # nothing is there yet
    for sim in sims:
        _write_complete_results(layout, sim)
    todo, done = plan(stages, targets["table1"])
    assert sorted(s.name for s in todo) == sorted(f"report {sim}" for sim in sims)
    assert not any(name.startswith(("demos", "train", "perception ")) for name in done)


def test_a_missing_cell_trains_and_sweeps_that_model_alone(tmp_path):
    layout = Layout("smoke", tmp_path)
    sim, task, variant = SIMULATORS.names()[0], TASKS.names()[0], VARIANTS.names()[0]
    _write_complete_results(layout, sim)
    path = layout.episodes(sim)
    rows = list(csv.DictReader(open(path)))
    gone = next(r for r in rows if (r["task"], r["variant"]) == (task, variant))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        w.writerows(r for r in rows if r is not gone)
    stages, targets = table1_stages(RunContext.of(SMOKE, layout.root), [sim], TASKS.names(), VARIANTS.names(),
                                    cores=2)
    todo = {s.name for s in plan(stages, targets["table1"])[0]}
    where = f"{sim}/{task}"
    assert {f"sweep {where}/{variant}", f"train {where}/{variant}", f"demos {where}", f"report {sim}"} <= todo
    assert not any(n.startswith(("train", "sweep")) and not n.endswith(f"{where}/{variant}") for n in todo)


def test_a_policy_over_several_tasks_is_one_training_that_every_tasks_sweep_waits_for(tmp_path):
    """With `[policy] train_tasks`, each variant trains once per simulator on every listed
    task's demos (demos of a listed task not asked for included), and each task's sweep reads
    that one model."""
    import dataclasses

    from srg.layout import tasks_key

    shared = tuple(TASKS.names())
    preset = dataclasses.replace(SMOKE, name="smoke-shared", policy=dataclasses.replace(SMOKE.policy, train_tasks=shared))
    layout = Layout("smoke-shared", tmp_path)
    sim, variant = SIMULATORS.names()[0], VARIANTS.names()[0]
    stages, targets = table1_stages(RunContext.of(preset, layout.root), [sim], shared[:1], [variant], cores=2)
    by_name = {s.name: s for s in stages}
    trains = [s for s in stages if s.kind == "train"]
    assert [s.name for s in trains] == [f"train {sim}/{tasks_key(shared)}/{variant}"]
    assert set(trains[0].deps) == {f"demos {sim}/{t}" for t in shared}
    assert trains[0].deps[0] in by_name and all(d in by_name for d in trains[0].deps)
    sweep = by_name[f"sweep {sim}/{shared[0]}/{variant}"]
    assert trains[0].name in sweep.deps
    assert layout.policy_run(sim, shared, variant) == layout.task_runs(sim, "+".join(sorted(shared))) / variant
    stages, _ = table1_stages(RunContext.of(preset, layout.root), [sim], shared, [variant], cores=2)
    assert sum(s.kind == "train" for s in stages) == 1 and sum(s.kind == "sweep" for s in stages) == len(shared)
    with pytest.raises(ValueError, match="not among them"):
        dataclasses.replace(preset, policy=dataclasses.replace(preset.policy, train_tasks=shared[:1])) \
            .training_tasks("a-task-not-listed")


def test_the_progress_line_shows_each_running_stage_and_the_run_eta(tmp_path):
    stage = fake(tmp_path, "train_x", seconds=0.0)
    stage.progress = lambda: (30, 100)
    sched = Scheduler([stage], 2, tmp_path / "logs", show_progress=False)
    sched._took = {"train": [60.0]}  # one training finished in a minute
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait(timeout=10)
    from srg.pipeline.scheduler import _Running

    running = {"train_x": _Running(stage, proc, 1, time.perf_counter() - 30.0, None, start_units=0)}
    line = sched._status(running, {"waiting": fake(tmp_path, "w")})
    assert "train_x [1c 0m30s 30/100 ETA 1m10s]" in line  # 30 units in 30 s, 70 to go
    assert "1 waiting" in line and line.endswith("run ETA 1m05s")  # (70 s + 60 s) over 2 cores


def test_a_stage_whose_progress_starts_again_lower_is_timed_from_where_it_went_back(tmp_path, monkeypatch):
    from srg.pipeline.scheduler import _Running

    stage = fake(tmp_path, "train_x", seconds=0.0)
    sched = Scheduler([stage], 1, tmp_path / "logs", show_progress=False)
    sched._took = {}  # no training finished yet
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait(timeout=10)
    clock = [1000.0]
    monkeypatch.setattr(time, "perf_counter", lambda: clock[0])
    # started at 1000 s with a log carried at 800 of 1000 steps, begun again from step 0
    running = {"train_x": _Running(stage, proc, 1, 1000.0, None, start_units=800)}
    for at, units in ((1030.0, 20), (1060.0, 50)):
        clock[0] = at
        stage.progress = lambda u=units: (u, 1000)
        line = sched._status(running, {})
    assert "50/1000 ETA 15m50s" in line  # 30 steps in the 30 s since it went back: 950 to go at 1 a second


def test_events_time_a_scheduler_run_from_its_own_log(tmp_path, monkeypatch):
    def sleeper(name, kind, seconds):
        marker = tmp_path / name
        return Stage(name, kind, lambda n: [sys.executable, "-c",
                                            f"import time, pathlib; time.sleep({seconds}); pathlib.Path({str(marker)!r}).touch()"],
                     done=marker.exists)

    stages = [sleeper("train a/x", "train", 1.0), sleeper("sweep a/x", "sweep", 0.5)]
    monkeypatch.setattr(sys, "argv", ["srg", "pipeline", "table1", "--preset", "smoke"])
    Scheduler(stages, 1, tmp_path / "logs", poll_seconds=0.02, show_progress=False,
              alive_seconds=0.2).run(["train a/x", "sweep a/x"])
    log = (tmp_path / "logs" / "pipeline.log").read_text()
    assert " alive " in log and " commit " in log
    times = read_event_log(tmp_path / "logs" / "pipeline.log")
    [run] = times["invocations"]
    assert run["ended"] and run["commit"] and run["argv"] == "pipeline table1 --preset smoke"
    # one core: the stages ran one after the other, inside the invocation's wall time (the log
    # has one-second resolution)
    assert times["kind_seconds"]["train"] == pytest.approx(1.0, abs=1.0)
    assert times["kind_seconds"]["sweep"] == pytest.approx(0.5, abs=1.0)
    assert times["wall_seconds"] + 1 >= sum(times["kind_seconds"].values()) - 1


def test_events_end_a_killed_invocation_at_its_last_event(tmp_path):
    log = tmp_path / "pipeline.log"
    log.write_text(
        "2026-12-17T10:00:00 plan     2 to run, 0 done: -\n"
        "2026-12-17T10:00:00 commit   abc123\n"
        "2026-12-17T10:00:00 start    train mujoco/pickbig/dp on 1 core(s): srg train ...\n"
        "2026-12-17T10:00:10 start    demos mujoco/pickcup on 1 core(s): srg demos ...\n"
        "2026-12-17T10:01:10 done     demos mujoco/pickcup (1m0s)\n"
        "2026-12-17T10:05:00 alive    train mujoco/pickbig/dp\n"          # then the machine went
        "2026-12-17T12:00:00 plan     1 to run, 1 done: demos mujoco/pickcup\n"
        "2026-12-17T12:00:00 commit   abc123\n"
        "2026-12-17T12:00:01 start    train mujoco/pickbig/dp on 2 core(s): srg train ... --resume\n"
        "2026-12-17T12:30:01 done     train mujoco/pickbig/dp (30m0s)\n"
        "2026-12-17T12:30:02 end      {}\n")
    times = read_event_log(log)
    assert [r["seconds"] for r in times["invocations"]] == [300.0, 1802.0]
    assert [r["ended"] for r in times["invocations"]] == [False, True]
    assert [(r["to_run"], r["done"], r["failed"]) for r in times["invocations"]] == [(2, 1, 0), (1, 1, 0)]
    assert times["wall_seconds"] == 2102.0 and times["commits"] == ["abc123"]
    assert times["unlogged_at_most_seconds"] == ALIVE_SECONDS  # the killed one's last minutes
    assert times["stage_seconds"]["train mujoco/pickbig/dp"] == 300.0 + 1800.0
    assert times["kind_seconds"] == {"demos": 60.0, "train": 2100.0}

    assert times["finished"] == ["demos mujoco/pickcup", "train mujoco/pickbig/dp"]


def test_the_eta_guesses_from_stages_finished_in_an_earlier_invocation(tmp_path):
    logs = tmp_path / "logs"
    first = fake(tmp_path, "train a", seconds=0.0)
    Scheduler([first], 1, logs, poll_seconds=0.02, show_progress=False).run(["train a"])
    fresh = Scheduler([fake(tmp_path, "train b")], 1, tmp_path / "other_logs", show_progress=False)
    fresh.run([])  # no earlier invocation in its log: a training's time is unknown
    assert fresh._status({}, {"train b": fake(tmp_path, "train b")}).endswith("run ETA unknown until a stage of each kind finishes")
    again = Scheduler([first, fake(tmp_path, "train b")], 1, logs, show_progress=False)
    again.run([])
    assert again._took == {"train": [read_event_log(logs / "pipeline.log")["stage_seconds"]["train a"]]}
    assert again._status({}, {"train b": fake(tmp_path, "train b")}).startswith("1 waiting; run ETA ")
    assert "unknown" not in again._status({}, {"train b": fake(tmp_path, "train b")})


def test_a_dry_runs_estimate_uses_the_finished_stages_of_each_kind_less_what_a_stage_ran(tmp_path):
    log = tmp_path / "pipeline.log"
    log.write_text("2026-12-17T10:00:00 plan     2 to run, 0 done: -\n"
                   "2026-12-17T10:00:00 start    train a on 1 core(s): srg train ...\n"
                   "2026-12-17T10:00:00 start    train b on 1 core(s): srg train ...\n"
                   "2026-12-17T10:01:00 done     train a (1m00s)\n"
                   "2026-12-17T10:01:20 alive    train b\n")  # then the machine went, train b 80 s in
    stages = [fake(tmp_path, "train a"), fake(tmp_path, "train b"), fake(tmp_path, "sweep c", kind="sweep")]
    est = estimate_seconds(stages[1:], read_event_log(log), stages, cores=2)
    assert est == {"seconds": 0.0, "kinds_without_estimate": ["sweep"], "finished_stages_behind_it": 1}
    stages.append(fake(tmp_path, "train d"))
    est = estimate_seconds(stages[3:], read_event_log(log), stages, cores=2)
    assert est["seconds"] == 30.0 and est["kinds_without_estimate"] == []  # 60 s over 2 cores


def test_a_dry_runs_estimate_of_a_training_counts_what_its_checkpoint_keeps_not_what_it_ran(tmp_path):
    log = tmp_path / "pipeline.log"
    log.write_text("2026-12-17T10:00:00 plan     2 to run, 0 done: -\n"
                   "2026-12-17T10:00:00 start    train a on 1 core(s): srg train ...\n"
                   "2026-12-17T10:00:00 start    train b on 1 core(s): srg train ...\n"
                   "2026-12-17T10:01:40 done     train a (1m40s)\n"
                   "2026-12-17T10:01:40 alive    train b\n")  # train b ran 100 s, on a machine since gone
    stages = [fake(tmp_path, "train a"), fake(tmp_path, "train b")]
    for kept, seconds in (((0, 4000), 100.0), ((1000, 4000), 75.0), ((4000, 4000), 0.0)):
        stages[1].kept = lambda k=kept: k  # its checkpoint here: none, a quarter, all of it
        assert estimate_seconds(stages[1:], read_event_log(log), stages, cores=1)["seconds"] == seconds


def test_a_changed_tree_is_refused_for_what_results_rest_on(tmp_path):
    from srg.pipeline.stages import run_pipeline

    repo = tmp_path / "checkout"
    (repo / "srg").mkdir(parents=True)
    (repo / "srg" / "code.py").write_text("x = 1\n")
    git = lambda *a: subprocess.run(["git", "-c", "user.email=t@t", "-c", "user.name=t", *a], cwd=repo, check=True,
                                    capture_output=True, timeout=60)
    git("init", "-q")
    git("add", ".")
    git("commit", "-qm", "init")
    (repo / "srg" / "code.py").write_text("x = 2\n")
    args = ("demos", RunContext.of(SMOKE, tmp_path), [SIMULATORS.names()[0]], [TASKS.names()[0]], VARIANTS.names())
    with pytest.raises(PipelineError, match=r"differ from the commit \(srg/code.py\).*--allow-dirty"):
        run_pipeline(*args, source_root=repo, progress=False)
    assert run_pipeline(*args, source_root=repo, dry_run=True)["uncommitted_changes"] == ["srg/code.py"]
    ran = run_pipeline(*args, source_root=repo, progress=False, allow_dirty=True)
    assert ran["ran"] == [f"demos {SIMULATORS.names()[0]}/{TASKS.names()[0]}"] and not ran["failed"]


def test_each_training_seed_is_a_model_with_its_own_training_and_sweep(tmp_path):
    from dataclasses import replace

    preset = replace(SMOKE, policy=replace(SMOKE.policy, train_seeds=2))
    layout = Layout("smoke", tmp_path)
    sim, task, variant = SIMULATORS.names()[0], TASKS.names()[0], VARIANTS.names()[0]
    stages, _ = table1_stages(RunContext.of(preset, layout.root), [sim], [task], [variant], cores=2)
    by_name = {s.name: s for s in stages}
    where = f"{sim}/{task}/{variant}"
    for seed, label in ((0, where), (1, f"{where}/seed-1")):
        assert by_name[f"sweep {label}"].deps[0] == f"train {label}"
        argv = by_name[f"sweep {label}"].command(1)
        assert argv[argv.index("--split") + 1] == "test"
        assert ("--train-seed" in argv) == bool(seed)
    assert layout.policy_run(sim, task, variant, 1) == layout.policy_run(sim, task, variant) / "seed-1"
    assert {f"sweep {where}", f"sweep {where}/seed-1"} <= set(by_name[f"report {sim}"].deps)


def test_train_seeds_of_gives_the_named_models_their_own_number_of_trainings(tmp_path):
    """`train_seeds_of` trains and sweeps the models it names that many times, in the table and
    across simulators, and leaves every other model at train_seeds."""
    from dataclasses import replace

    from srg.pipeline.stages import crosssim_stages

    sims, tasks, variants = SIMULATORS.names(), TASKS.names(), VARIANTS.names()
    named_task, named_variant = tasks[0], variants[-1]
    preset = replace(SMOKE, policy=replace(SMOKE.policy, train_seeds=1,
                                           train_seeds_of={f"{named_task}/{named_variant}": 3}))
    layout = Layout("smoke", tmp_path)
    stages, _ = table1_stages(RunContext.of(preset, layout.root), sims, tasks, variants, cores=2)
    if len(sims) == 2:
        crosssim_stages(stages, RunContext.of(preset, layout.root), sims, tasks, variants)
    trains = {s.name for s in stages if s.kind == "train"}
    sweeps = [s.name for s in stages if s.kind in ("sweep", "crosssim-sweep")]
    for sim in sims:
        for task in tasks:
            for v in variants:
                seeds = 3 if (task, v) == (named_task, named_variant) else 1
                where = f"{sim}/{task}/{v}"
                assert {f"train {where}"} | {f"train {where}/seed-{k}" for k in range(1, seeds)} == \
                    {t for t in trains if t == f"train {where}" or t.startswith(f"train {where}/seed-")}
                own = [s for s in sweeps if s == f"sweep {where}" or s.startswith(f"sweep {where}/seed-")]
                assert len(own) == seeds
                if len(sims) == 2:
                    assert len([s for s in sweeps if s.startswith(f"crosssim-sweep {where}")]) == seeds


def test_the_crosssim_goal_sweeps_each_model_in_the_other_simulator_once_it_is_trained(tmp_path):
    """Every model trained in one simulator is swept in the other as soon as its training (and
    the perception models of its own simulator that it reads) are done, not after the table;
    the report waits for those sweeps, the own sweeps, the bounds and the pixels."""
    import itertools

    from srg.pipeline.stages import SweepBackend, crosssim_stages

    layout = Layout("smoke", tmp_path)
    sims = SIMULATORS.names()
    if len(sims) != 2:
        pytest.skip("the cross-simulator goal compares two simulators")
    stages, targets = table1_stages(RunContext.of(SMOKE, layout.root), sims, TASKS.names(), VARIANTS.names(), cores=2)
    report = crosssim_stages(stages, RunContext.of(SMOKE, layout.root), sims, TASKS.names(), VARIANTS.names())
    by_name = {s.name: s for s in stages}
    assert len({s.name for s in stages}) == len(stages)
    cross = [s for s in stages if s.kind == "crosssim-sweep"]
    assert len(cross) == 2 * len(TASKS.names()) * len(VARIANTS.names()) * SMOKE.policy.train_seeds
    for (train_sim, sim), task, variant in itertools.product(itertools.permutations(sims, 2), TASKS.names(),
                                                             VARIANTS.names()):
        s = by_name[f"crosssim-sweep {sim}/{task}/{variant}/from-{train_sim}"]
        assert s.deps[0] == f"train {train_sim}/{task}/{variant}"
        assert all(d.startswith((f"train {train_sim}/", f"perception {train_sim}/")) for d in s.deps)
        argv = s.command(1)
        assert argv[argv.index("--sim") + 1] == sim and argv[argv.index("--train-sim") + 1] == train_sim
    final = by_name[report[0]]
    assert {s.name for s in cross} <= set(final.deps)
    assert {s.name for s in stages if s.kind in ("sweep", "bounds", "pixels")} <= set(final.deps)
    todo, _ = plan(stages, targets["table1"] + report)
    assert {s.kind for s in todo} >= {"crosssim-sweep", "bounds", "pixels", "report"}
    with pytest.raises(PipelineError, match="two simulators"):
        crosssim_stages(stages, RunContext.of(SMOKE, layout.root), sims[:1], TASKS.names(), VARIANTS.names())
    ray = SweepBackend("ray", "auto", 16)
    assert ray.args(1) == ["--backend", "ray", "--address", "auto", "--workers", "16"] and ray.cores(SMOKE) == (1, 1)
    assert SweepBackend().args(2) == ["--workers", "2"]


def quiet_stage(tmp: Path, name: str, prints: int, then_sleep: float) -> Stage:
    """A stage that writes `prints` lines a tenth of a second apart, then nothing for `then_sleep` s."""
    code = f"import sys, time\nfor i in range({prints}):\n    print(i, flush=True); time.sleep(0.1)\ntime.sleep({then_sleep})"
    return Stage(name, "sweep", lambda n: [sys.executable, "-c", code])


def test_a_stage_that_writes_nothing_for_the_stall_time_is_reported_and_one_past_its_limit_fails(tmp_path):
    from srg.pipeline.events import log_events

    log = tmp_path / "logs"
    quiet = quiet_stage(tmp_path, "sweep quiet", prints=3, then_sleep=2.5)
    busy = quiet_stage(tmp_path, "sweep busy", prints=25, then_sleep=0.0)
    result = Scheduler([quiet, busy], 2, log, poll_seconds=0.02, status_seconds=0.1, show_progress=False,
                       stall_seconds=1.0).run(["sweep quiet", "sweep busy"])
    assert sorted(result.ran) == ["sweep busy", "sweep quiet"]  # a stall is reported, not ended
    events = [(what, text) for _, what, text in log_events(log / "pipeline.log")]
    stalled = [text for what, text in events if what == "stalled"]
    assert len(stalled) == 1 and stalled[0].startswith("sweep quiet: no output or progress for")

    hung = quiet_stage(tmp_path, "sweep hung", prints=1, then_sleep=60.0)
    t0 = time.perf_counter()
    result = Scheduler([hung], 1, log, poll_seconds=0.02, status_seconds=0.1, show_progress=False,
                       limit_seconds=1.0).run(["sweep hung"])
    assert result.failed == ["sweep hung"] and time.perf_counter() - t0 < 30
    events = [(what, text) for _, what, text in log_events(log / "pipeline.log")]
    assert [w for w, _ in events].count("timeout") == 1
    assert any(w == "failed" and "stopped at the stage time limit of 0m01s" in t for w, t in events)


def test_a_preset_sets_the_stall_time_and_the_stage_limit_and_refuses_nonsense(tmp_path):
    from srg.config import ConfigError
    from srg.presets import PRESET_DIR, load_preset

    for name in PRESETS.names():
        p = PRESETS.get(name).pipeline
        assert p.stall_minutes > 0 and p.stage_hours >= 0
    bad = tmp_path / "bad.toml"
    bad.write_text('extends = "smoke"\nname = "bad"\n\n[pipeline]\nstall_minutes = 0\n')
    (tmp_path / "smoke.toml").write_text((PRESET_DIR / "smoke.toml").read_text())
    with pytest.raises(ConfigError, match=r"\[pipeline\] stall_minutes must be positive"):
        load_preset(bad)
