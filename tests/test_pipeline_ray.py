"""The scheduler's stages as Ray tasks (srg.pipeline.executors.RayExecutor) on a local Ray: the
same stages, the same order and logs as processes here, where each ran in the event log, and
a stage stopped with the run."""

import subprocess
import sys
import time

import pytest

from srg.pipeline.events import log_events
from srg.pipeline.scheduler import Scheduler, Stage

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def executor():
    from srg.pipeline.executors import RayExecutor

    ex = RayExecutor(cores=2)
    yield ex
    ex.close()


def stage(tmp, name, deps=(), seconds=0.0, code=0):
    out = tmp / f"{name.replace(' ', '_')}.done"
    program = f"import pathlib, sys, time; print('running'); time.sleep({seconds}); pathlib.Path({str(out)!r}).touch(); sys.exit({code})"
    return Stage(name, "demos", lambda n: [sys.executable, "-c", program], deps=tuple(deps), done=out.exists)


def test_stages_run_as_ray_tasks_in_their_order_and_log_where(tmp_path, executor):
    stages = [stage(tmp_path, "demos a"), stage(tmp_path, "demos b", deps=("demos a",)),
              stage(tmp_path, "demos c", code=3)]
    log = tmp_path / "logs"
    result = Scheduler(stages, 2, log, poll_seconds=0.05, show_progress=False,
                       executor=executor).run(["demos b", "demos c"])
    assert sorted(result.ran) == ["demos a", "demos b"] and result.failed == ["demos c"]
    events = list(log_events(log / "pipeline.log"))
    starts = [text.split(" on ")[0] for _, what, text in events if what == "start"]
    assert starts.index("demos a") < starts.index("demos b")
    where = {text.rsplit(" ", 1)[0]: text.rsplit(" ", 1)[1] for _, what, text in events if what == "ran on"}
    assert set(where) == {"demos a", "demos b", "demos c"} and "unknown" not in where.values()
    assert "running" in (log / "demos_a.log").read_text()  # the task appended the command's output


def test_a_stage_running_on_ray_is_stopped_with_the_run(tmp_path, executor):
    from srg.pipeline.executors import RayStage

    marker = tmp_path / "child.pid"
    program = (f"import os, pathlib, time; pathlib.Path({str(marker)!r}).write_text(str(os.getpid())); "
               "time.sleep(120)")
    log = tmp_path / "x.log"
    with open(log, "a") as f:
        handle = executor.start([sys.executable, "-c", program], f, 1)
    assert isinstance(handle, RayStage)
    for _ in range(300):
        if marker.exists() and marker.read_text():
            break
        time.sleep(0.1)
    pid = int(marker.read_text())
    handle.terminate()
    assert handle.wait(timeout=90) != 0  # cancelled (-SIGTERM), or its worker ended after the grace time
    for _ in range(100):  # the command's process group is stopped with the task
        if subprocess.run(["kill", "-0", str(pid)], capture_output=True).returncode != 0:
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"the stage's command {pid} outlived its cancelled task")
