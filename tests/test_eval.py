"""The exposure sweep: rows are the same for 1 and 2 workers, a killed sweep resumes with every
row exactly once, a changed checkpoint or perception model is not mixed in silently (every
variant's episode on every task: tests/test_task_contract.py)."""

import csv
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from conftest import blank_row, process_group_gone

from srg.context import EvalError
from srg.context import RunContext
from srg.eval import sweep
from srg.exposures import ExposureError, parse_exposures
from srg.layout import Layout
from srg.perception.frames import load_frames
from srg.perception.train import train_grasp
from srg.presets import PRESETS
from srg.store import EPISODE_FIELDS, StoreError, read_rows

SMOKE = PRESETS.get("smoke")


@pytest.fixture(scope="module")
def root(smoke_models):
    return smoke_models


def rows_without_wall_time(path):
    return sorted(({k: v for k, v in r.items() if k != "wall_seconds"} for r in read_rows(path)),
                  key=lambda r: (float(r["exposure_ms"]), int(r["trial"])))


def test_one_and_two_workers_write_the_same_rows(root):
    a = sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, root), exposures=[10, 100], trials=2, workers=1,
              out=root / "w1.csv", progress=False)
    b = sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, root), exposures=[10, 100], trials=2, workers=2,
              out=root / "w2.csv", progress=False)
    assert a["ran"] == b["ran"] == 4
    one, two = rows_without_wall_time(root / "w1.csv"), rows_without_wall_time(root / "w2.csv")
    assert one == two
    assert list(one[0]) == [f for f in EPISODE_FIELDS if f != "wall_seconds"]
    # trial i is the same scene at every exposure: paired episodes
    by_trial = {}
    for r in one:
        by_trial.setdefault(r["trial"], set()).add((r["seed"], r["placement"]))
    assert all(len(v) == 1 for v in by_trial.values())
    again = sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, root), exposures=[10, 100], trials=2, workers=1,
                  out=root / "w1.csv", progress=False)
    assert again["ran"] == 0 and again["already_done"] == 4
    assert len(read_rows(root / "w1.csv")) == 4


def test_a_killed_sweep_resumes_with_every_row_exactly_once(root):
    out = root / "killed.csv"
    cmd = [sys.executable, "-m", "srg", "eval", "--task", "pickbig", "--sim", "mujoco", "--variant", "dp",
           "--preset", "smoke", "--exposures", "10,60,100", "--trials", "2", "--workers", "1", "--out", str(out),
           "--root", str(root)]
    proc = subprocess.Popen(cmd, cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline and (not out.exists() or len(read_rows(out)) < 2):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the parent and its worker, mid-sweep
    proc.wait(timeout=60)
    written = len(read_rows(out))
    assert 2 <= written < 6
    subprocess.run(cmd, cwd=root, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)
    rows = read_rows(out)
    cells = [(r["exposure_ms"], r["trial"]) for r in rows]
    assert sorted(cells) == sorted((e, t) for e in ("10", "60", "100") for t in ("0", "1"))


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP], ids=lambda s: s.name)
def test_a_signal_stops_the_sweep_and_its_workers_with_one_line_and_a_rerun_finishes_it(root, signum):
    out = root / f"signalled-{signum.name}.csv"
    cmd = [sys.executable, "-m", "srg", "eval", "--task", "pickbig", "--sim", "mujoco", "--variant", "dp",
           "--preset", "smoke", "--exposures", "10,60,100", "--trials", "3", "--workers", "2", "--out", str(out),
           "--root", str(root)]
    proc = subprocess.Popen(cmd, cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline and (not out.exists() or len(read_rows(out)) < 1):
        time.sleep(0.2)
    proc.send_signal(signum)  # the command alone, as `kill`, a batch system or a closed terminal sends it
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum
    assert err.decode().strip().splitlines()[-1] == \
        f"srg eval: stopped by {signum.name}; what it wrote is kept, run it again to continue"
    assert process_group_gone(proc.pid, within=10)  # its spawn workers and their resource tracker with it
    assert 1 <= len(read_rows(out)) < 9
    subprocess.run(cmd, cwd=root, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)
    cells = [(r["exposure_ms"], r["trial"]) for r in read_rows(out)]
    assert sorted(cells) == sorted((e, t) for e in ("10", "60", "100") for t in ("0", "1", "2"))


def test_rows_of_another_checkpoint_are_not_mixed_in(root):
    out, layout = root / "stale.csv", Layout("smoke", root)
    sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, layout.root), exposures=[100], trials=1, workers=1,
          out=out, progress=False)
    rows = read_rows(out)
    rows[0]["checkpoint"] = "0123456789abcdef"  # as if the model had been retrained since
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(EvalError, match="--fresh"):
        sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, layout.root), exposures=[100], trials=1, workers=1,
              out=out, progress=False)
    r = sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, layout.root), exposures=[100], trials=1, workers=1,
              out=out, fresh=True, progress=False)
    assert r["ran"] == 1 and [x["checkpoint"] for x in read_rows(out)] == [r["checkpoint"]]


def test_a_retrained_detector_is_a_different_model(root, tmp_path):
    """The rows' model hash covers the perception weights a variant reads, and only those."""
    src, runs = root / "runs" / "smoke" / "mujoco" / "pickbig", tmp_path / "runs"
    task_dir = runs / "smoke" / "mujoco" / "pickbig"
    for name in ("dp", "graspprompt", "perception"):
        shutil.copytree(src / name, task_dir / name)
    once = dict(exposures=[100], trials=1, workers=1, out=tmp_path / "episodes.csv", progress=False)
    dp = sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, tmp_path), **once)
    assert dp["checkpoint"] == hashlib.sha256((task_dir / "dp" / "checkpoint.pt").read_bytes()).hexdigest()[:16]
    assert sweep("pickbig", "mujoco", "graspprompt", RunContext.of(SMOKE, tmp_path), **once)["ran"] == 1
    front = load_frames(root / "demos", "train", 0.5, cameras=("front",), every=3)
    train_grasp(front, task_dir / "perception", steps=2, batch=2, lr=1e-3, width=4, augment_prob=0.5, seed=1,
                progress=False)
    # DP reads no detector
    assert sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, tmp_path), **once)["already_done"] == 1
    with pytest.raises(EvalError, match="perception weights"):
        sweep("pickbig", "mujoco", "graspprompt", RunContext.of(SMOKE, tmp_path), **once)
    (task_dir / "perception" / "grasp_detector.pt").unlink()
    with pytest.raises(StoreError, match="train it first"):
        sweep("pickbig", "mujoco", "graspprompt", RunContext.of(SMOKE, tmp_path), **once)


def test_a_sweep_runs_the_policy_in_the_precision_asked_and_its_rows_say_which(root):
    once = dict(exposures=[100], trials=1, workers=1, progress=False)
    sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, root), out=root / "auto.csv", **once)
    sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, root), out=root / "bf16.csv", precision="bf16", **once)
    assert [r["precision"] for r in read_rows(root / "auto.csv")] == ["fp32"]  # trained in float32
    assert [r["precision"] for r in read_rows(root / "bf16.csv")] == ["bf16"]
    with pytest.raises(ValueError, match="--precision must be one of auto, fp32, bf16"):
        sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, root), out=root / "x.csv", precision="fp16",
              **once)


def test_bad_sweep_inputs_get_clear_errors(root):
    with pytest.raises(ExposureError, match="comma-separated"):
        parse_exposures("10;100")
    with pytest.raises(ExposureError, match="names no exposure"):
        parse_exposures(",")
    for workers in (0, -1, 1000):
        with pytest.raises(EvalError, match=f"--workers must be between 1 and .*, got {workers}"):
            sweep("pickbig", "mujoco", "dp", RunContext.of(SMOKE, root), trials=1, workers=workers, progress=False)
    with pytest.raises(ValueError, match="exposure must be"):
        parse_exposures("0,100")
    with pytest.raises(EvalError, match="srg train"):
        sweep("pickbig", "pybullet", "dp", RunContext.of(SMOKE, root), train_sim="pybullet", trials=1, progress=False)
    from srg.registry import UnknownNameError

    with pytest.raises(UnknownNameError):
        sweep("pickbig", "mujoco", "nope", RunContext.of(SMOKE, root), trials=1, progress=False)


def test_missing_cells_and_check_say_what_a_model_still_needs(tmp_path):
    out = tmp_path / "episodes.csv"
    base = blank_row() | {"task": "pickbig", "sim": "mujoco", "train_sim": "mujoco",
                                              "preset": "smoke", "variant": "dp"}
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        w.writerow(base | {"exposure_ms": "10", "trial": "0"})
        w.writerow(base | {"exposure_ms": "100", "trial": "1"})
        w.writerow(base | {"variant": "full", "exposure_ms": "10", "trial": "1"})  # another model's row
    from srg.eval import missing_cells

    left = missing_cells("pickbig", "mujoco", "dp", RunContext.of(SMOKE), exposures=[10, 100], trials=2, out=out)
    assert left == [(100.0, 0), (10.0, 1)]
    assert missing_cells("pickbig", "mujoco", "dp", RunContext.of(SMOKE), exposures=[10], trials=1, out=out) == []
    cli = [sys.executable, "-m", "srg", "eval", "--task", "pickbig", "--sim", "mujoco", "--variant", "dp",
           "--preset", "smoke", "--out", str(out), "--check"]
    assert subprocess.run(cli + ["--exposures", "10", "--trials", "1"], capture_output=True, timeout=120).returncode == 0
    r = subprocess.run(cli + ["--exposures", "10,100", "--trials", "2"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 1 and '"missing_cells": 2' in r.stdout
