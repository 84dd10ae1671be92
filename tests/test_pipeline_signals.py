"""`srg pipeline` told to stop during a sweep (SIGTERM from a batch system, SIGHUP from a closed
terminal, SIGINT from Ctrl-C): one line, no process of it left after 10 s (the sweep stage, its
spawn workers, their resource tracker), and a rerun writes every cell once."""

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from conftest import process_group_gone

from srg.exposures import EXPOSURES_MS
from srg.layout import Layout
from srg.presets import PRESETS
from srg.store import read_rows

SMOKE = PRESETS.get("smoke")
PIPELINE = ["pipeline", "table1", "--preset", "smoke", "--tasks", "pickbig", "--sims", "mujoco", "--variants", "dp",
            "--allow-dirty"]


def srg(*args, root, **kw):
    return [sys.executable, "-m", "srg", *args, "--root", str(root)], dict(
        env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}, **kw)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A smoke root where table1 (PickBig, MuJoCo, DP) has only its sweep and report left."""
    root = tmp_path_factory.mktemp("pipeline_signals")
    cmd, kw = srg("pipeline", "perception", *PIPELINE[2:], root=root)  # demos and perception models
    subprocess.run(cmd, check=True, capture_output=True, timeout=900, **kw)
    cmd, kw = srg("train", "--task", "pickbig", "--sim", "mujoco", "--variant", "dp", "--preset", "smoke", root=root)
    subprocess.run(cmd, check=True, capture_output=True, timeout=900, **kw)
    return root


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP], ids=lambda s: s.name)
def test_a_signal_during_a_sweep_stops_the_pipeline_and_all_its_processes(trained, tmp_path, signum):
    root = tmp_path / "root"
    shutil.copytree(trained, root, symlinks=True)
    rows = Layout("smoke", root).episodes("mujoco")
    cmd, kw = srg(*PIPELINE, root=root)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True, **kw)
    deadline = time.time() + 300
    while time.time() < deadline and (not rows.exists() or not read_rows(rows)):
        time.sleep(0.1)
    assert rows.exists() and len(read_rows(rows)) < len(EXPOSURES_MS), "the sweep ended before the signal"
    proc.send_signal(signum)  # the pipeline alone; it stops its stages itself
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum
    assert err.decode().strip().splitlines()[-1] == \
        f"srg pipeline: stopped by {signum.name}; what it wrote is kept, run it again to continue"
    assert process_group_gone(proc.pid, within=10)  # its stages, their workers and resource trackers
    subprocess.run(cmd, check=True, capture_output=True, timeout=900, **kw)
    cells = sorted((float(r["exposure_ms"]), int(r["trial"])) for r in read_rows(rows))
    assert cells == sorted((e, t) for e in EXPOSURES_MS for t in range(SMOKE.eval.trials))
