"""Fault injection: what a careful user breaks, and that the harness answers with a named error
or one row per cell, never a hang, and never by changing a byte of what it was handed."""

import csv
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from conftest import blank_row

from srg.context import EvalError, RunContext
from srg.eval import run_cells, sweep
from srg.exposures import canonical_exposures, parse_exposures
from srg.layout import Layout
from srg.presets import PRESETS
from srg.report.table1 import report
from srg.rollout import ModelSpec
from srg.store import EPISODE_FIELDS, StoreError, prepare_for_append, read_episodes, read_rows
from srg.train import lock_run, train_policy
from srg.variants import VARIANTS

SMOKE = PRESETS.get("smoke")
TASK = Path("runs") / "smoke" / "mujoco" / "pickbig"


def digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture
def root(smoke_models, tmp_path):
    """A root of its own over the trained smoke models: each model folder links to the shared one
    (a checkpoint set is ~1 GB), and a test that changes a folder takes its own copy (`own`)."""
    (tmp_path / TASK).mkdir(parents=True)
    for folder in (smoke_models / TASK).iterdir():
        (tmp_path / TASK / folder.name).symlink_to(folder, target_is_directory=True)
    shutil.copytree(smoke_models / "demos", tmp_path / "demos")
    return tmp_path


def own(root: Path, name: str) -> Path:
    """Replace the link to the shared model folder `name` with a private copy, to change it."""
    folder = root / TASK / name
    shared = folder.resolve()
    folder.unlink()
    shutil.copytree(shared, folder)
    return folder


def once(root, variant="dp", **kw):
    args = dict(exposures=[100], trials=1, workers=1, progress=False)
    return sweep("pickbig", "mujoco", variant, RunContext.of(SMOKE, root), **{**args, **kw})


def srg(*args, root=None):
    return subprocess.run([sys.executable, "-m", "srg", *args, *(["--root", str(root)] if root else [])],
                          capture_output=True, text=True, timeout=300)


# ----------------------------------------------------------------------------------- hangs


@pytest.mark.parametrize("broken", ["dp/checkpoint.pt", "perception/grasp_detector.pt"])
def test_a_model_that_cannot_load_is_one_error_naming_the_file(root, broken):
    own(root, broken.split("/")[0])
    path = root / TASK / broken
    path.write_bytes(path.read_bytes()[:1000])  # cut short, as a kill mid-copy would
    before = digest(path)
    variant = "dp" if broken.startswith("dp") else "graspprompt"
    t0 = time.perf_counter()
    with pytest.raises(EvalError, match=broken.split("/")[1]) as raised:
        once(root, variant)
    assert "\n" not in str(raised.value)  # one line, not torch's paragraphs of advice
    assert time.perf_counter() - t0 < 60  # checked in the parent, before any worker starts
    assert not (root / "results" / "smoke" / "mujoco" / "episodes.csv").exists()
    assert digest(path) == before


def test_a_worker_killed_mid_episode_is_replaced_and_every_cell_written_once(root):
    out = root / "episodes.csv"
    cmd = [sys.executable, "-m", "srg", "eval", "--task", "pickbig", "--sim", "mujoco", "--variant", "dp",
           "--preset", "smoke", "--exposures", "10,40,100,170", "--trials", "2", "--workers", "1",
           "--out", str(out), "--root", str(root)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and not (out.exists() and len(read_rows(out)) >= 1):
            time.sleep(0.2)
        workers = [p for p in _children(proc.pid) if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()]
        assert workers, "no sweep worker found"
        os.kill(workers[0], signal.SIGKILL)  # as the OOM killer would
        assert proc.wait(timeout=300) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    cells = sorted((r["exposure_ms"], r["trial"]) for r in read_rows(out))
    assert cells == sorted((e, t) for e in ("10", "40", "100", "170") for t in ("0", "1"))


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out += [int(c) for c in text]
    return out


def test_workers_that_keep_dying_stop_the_sweep_with_a_named_error(root):
    spec = ModelSpec("pickbig", "mujoco", "mujoco", "dp", "smoke", "test",
                     str(root / TASK / "dp" / "checkpoint.pt"), str(root / TASK / "perception"), (-1, -1))  # no worker can build its renderer
    written = []
    t0 = time.perf_counter()
    with pytest.raises(EvalError, match="workers died"):
        run_cells(spec, [(100.0, 0), (100.0, 1)], 1, lambda *a: written.append(a))
    assert written == [] and time.perf_counter() - t0 < 240


# -------------------------------------------------------------------- reading must not damage


def write_rows(path: Path, rows: list[dict], tail: str = "") -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        w.writerows(rows)
        f.write(tail)


def a_row(**kw) -> dict:
    return blank_row(**kw)


def test_a_foreign_file_is_an_error_for_every_reader_and_stays_as_it_was(root):
    foreign = root / "results" / "smoke" / "mujoco" / "episodes.csv"
    foreign.parent.mkdir(parents=True)
    foreign.write_text("name,score\nalice,3\nbob,4")  # no newline at the end either
    before = digest(foreign)
    with pytest.raises(StoreError, match="not an episodes file"):
        read_rows(foreign)
    with pytest.raises(StoreError, match="not an episodes file"):
        report(RunContext.of("smoke", root), "mujoco")
    for cmd in (["eval", "--preset", "smoke", "--variant", "dp", "--check"], ["report", "--preset", "smoke"]):
        p = srg(*cmd, root=root)
        assert p.returncode == 2 and "not an episodes file" in p.stderr
    with pytest.raises(StoreError, match="not an episodes file"):
        once(root)
    assert digest(foreign) == before


def test_a_torn_last_line_is_left_out_by_readers_and_dropped_only_by_the_writer(tmp_path):
    path = tmp_path / "episodes.csv"
    write_rows(path, [a_row(trial="0")], tail="pickbig,muj")
    before = digest(path)
    found = read_episodes(path)
    assert len(found.rows) == 1 and found.torn_tail and not found.bad_lines
    assert len(read_rows(path)) == 1 and digest(path) == before
    prepare_for_append(path)
    assert path.read_text().endswith("\n") and len(read_rows(path)) == 1


def test_rows_that_do_not_parse_are_named_by_line_and_repaired_only_when_asked(root):
    path = root / "results" / "smoke" / "mujoco" / "episodes.csv"
    path.parent.mkdir(parents=True)
    other = dict(variant="full")  # another model's rows: the sweep of dp keeps them
    write_rows(path, [a_row(trial="0", **other), a_row(trial="x", **other), a_row(trial="1", **other)],
               tail="garbage,\n")
    before = digest(path)
    with pytest.raises(StoreError, match=r"line 3: trial = 'x' is not a number; line 5: 2 fields"):
        read_rows(path)
    with pytest.raises(StoreError, match="--repair"):
        once(root)
    assert digest(path) == before
    once(root, repair=True)
    backups = list(path.parent.glob("episodes.csv.bak-*"))
    assert len(backups) == 1 and digest(backups[0]) == before
    rows = read_rows(path)
    assert [(r["variant"], r["trial"]) for r in rows] == [("full", "0"), ("full", "1"), ("dp", "0")]


# -------------------------------------------------------------------------- one row per cell


def test_repeated_and_near_equal_exposures_are_one_cell(root):
    assert parse_exposures("100,100,100.0000001,10") == [100.0, 10.0]
    assert canonical_exposures([12.3456789, 12.3456791]) == [12.346]
    first = once(root, exposures=[12.3456789, 12.3456789])
    again = once(root, exposures=[12.3456791])
    assert first["ran"] == 1 and again["ran"] == 0
    [row] = read_rows(root / "results" / "smoke" / "mujoco" / "episodes.csv")
    assert row["exposure_ms"] == "12.346"


# a hand-edit of a valid file, and the reason a reader gives for the line it made invalid
HAND_EDITS = [({"tsr": "2"}, "tsr = '2' is not 0 or 1"),
              ({"trial": "-1"}, "trial = -1 is negative"),
              ({"grasp_attempts": "1", "grasp_successes": "2"}, "grasp_successes = 2 is more than grasp_attempts = 1"),
              ({"variant": "bogus"}, "variant = 'bogus' is not registered"),
              ({"task": "pickmoon"}, "task = 'pickmoon' is not registered"),
              ({"exposure_ms": "nan"}, "exposure_ms = 'nan' is not a positive number"),
              ({"exposure_ms": "100.0"}, r"the cell \(dp, test, 100.0 ms, trial 0\) is written twice"),
              ({"checkpoint": "another", "trial": "1"}, "checkpoint another is not the model's of its other rows"),
              ({"grasp_attempts": "1", "grasps_failed_slip": "1", "grasps_failed_dropped": "1"},
               "grasps_failed_strategy, grasps_failed_slip, grasps_failed_dropped = 0, 1, 1 are not within the 1 failed")]


@pytest.mark.parametrize("edit,why", HAND_EDITS, ids=[e[1].split(" ")[0] for e in HAND_EDITS])
def test_a_hand_edited_row_is_refused_by_the_report_and_the_sweep_naming_its_line(tmp_path, edit, why):
    path = tmp_path / "results" / "smoke" / "mujoco" / "episodes.csv"
    path.parent.mkdir(parents=True)
    valid = [a_row(trial="0"), a_row(trial="0", exposure_ms="10", checkpoint="abc")]
    write_rows(path, valid)
    assert read_rows(path) == valid  # a valid file reads as before
    write_rows(path, [*valid, a_row(trial="0") | edit])
    before = digest(path)
    with pytest.raises(StoreError, match=f"line 4: {why}"):
        report(RunContext.of("smoke", tmp_path), "mujoco")
    with pytest.raises(StoreError, match=f"line 4: {why}"):
        prepare_for_append(path)  # what the sweep does first
    assert digest(path) == before


# ----------------------------------------------------------------------------- model identity


def test_check_counts_rows_of_a_retrained_model_as_not_done(root):
    own(root, "dp")
    once(root)
    check = ["eval", "--preset", "smoke", "--variant", "dp", "--exposures", "100", "--trials", "1", "--check"]
    assert srg(*check, root=root).returncode == 0
    layout = Layout("smoke", root)
    # another training (seed 7) replaces the checkpoint of seed 0's folder: another model there
    train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(SMOKE, layout.root), seed=7,
                 demo_dir=root / "demos", progress=False, fresh=True,
                 out=layout.policy_run("mujoco", "pickbig", "dp"))
    rows_file = Layout("smoke", root).episodes("mujoco")
    before = digest(rows_file)
    p = srg(*check, root=root)
    assert p.returncode == 1 and '"rows_of_another_model": 1' in p.stdout
    assert digest(rows_file) == before


def test_a_partial_checkpoint_is_swept_only_when_asked_and_marked(root):
    own(root, "dp")
    layout = Layout("smoke", root)
    train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(SMOKE, layout.root), demo_dir=root / "demos",
                 progress=False, fresh=True, stop_after=2)
    with pytest.raises(EvalError, match="trained 2 of its preset's 4 steps.*--allow-partial"):
        once(root)
    r = once(root, allow_partial=True)
    assert r["checkpoint"].endswith("+partial2")
    assert read_rows(layout.episodes("mujoco"))[0]["checkpoint"] == r["checkpoint"]


def test_a_finished_run_is_not_trained_over_and_a_running_one_is_locked(root):
    run = own(root, "dp")
    before = digest(run / "checkpoint.pt")
    kw = dict(demo_dir=root / "demos", progress=False)
    with pytest.raises(ValueError, match="trained 4 of 4 steps; --resume continues it, --fresh"):
        train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(SMOKE, root), **kw)
    assert digest(run / "checkpoint.pt") == before
    held = lock_run(run)
    try:
        with pytest.raises(ValueError, match="another training is writing"):
            train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(SMOKE, root), fresh=True, **kw)
    finally:
        held.close()
    assert digest(run / "checkpoint.pt") == before
    assert train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(SMOKE, root), resume=True, **kw)["up_to_date"]


def test_a_temporary_file_left_by_a_killed_writer_is_removed_on_the_next_write(root):
    from srg.training_kit import save_checkpoint

    own(root, "dp")
    stale = root / TASK / "dp" / ".checkpoint.999999999-dead.tmp.pt"
    stale.write_bytes(b"half a checkpoint")
    save_checkpoint(root / TASK / "dp" / "checkpoint.pt", {"step": 1})
    assert not stale.exists() and torch.load(root / TASK / "dp" / "checkpoint.pt")["step"] == 1


# ------------------------------------------------------------------- inputs silently skipped


def test_a_truncated_demo_stops_training_and_is_recorded_again(root):
    from srg.data.demos import DemoLoadError, record_demos

    demos = root / "demos"
    bad = demos / "episode_000001.npz"
    bad.write_bytes(bad.read_bytes()[:2000])
    before = digest(bad)
    with pytest.raises(DemoLoadError, match="episode_000001.npz"):
        train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(SMOKE), out=root / "new", demo_dir=demos,
                     progress=False)
    assert digest(bad) == before
    from srg.perception.frames import load_frames

    with pytest.raises(DemoLoadError, match="episode_000001.npz"):
        load_frames(demos, "train", 0.5)
    r = record_demos("pickbig", "mujoco", 2, demos, image_size=(60, 80), progress=False)
    assert r["recorded_again"] == [1] and r["recorded"] == 1 and r["load_errors"] == []
    (demos / "episode_000000.npz").unlink()  # a manifest row whose file is gone
    with pytest.raises(DemoLoadError, match="episode_000000.npz"):
        train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(SMOKE), out=root / "new2",
                     demo_dir=demos, progress=False)
    assert record_demos("pickbig", "mujoco", 2, demos, image_size=(60, 80), progress=False)["recorded_again"] == [0]


# ----------------------------------------------------------------------- errors one can act on


@pytest.mark.parametrize("gl", ["bogus", "", "glfw"])
def test_an_unusable_mujoco_gl_is_one_line_naming_the_choices(gl, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")} | {"MUJOCO_GL": gl}
    p = subprocess.run([sys.executable, "-m", "srg", "expert", "--episodes", "1", "--preset", "smoke"], env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "MUJOCO_GL" in p.stderr and "egl" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_an_unknown_train_sim_names_the_simulators(tmp_path):
    p = srg("eval", "--preset", "smoke", "--variant", "dp", "--train-sim", "bogus", root=tmp_path)
    assert p.returncode == 2 and "unknown simulator 'bogus'; valid simulators: mujoco, pybullet" in p.stderr


# ------------------------------------------------------------------------- SIGKILL at random


TRAIN = """
import dataclasses, sys
from pathlib import Path
import torch
from srg.context import RunContext
from srg.presets import PRESETS
from srg.train import train_policy
from srg.variants import VARIANTS
torch.set_num_threads(1)
smoke = PRESETS.get("smoke")
preset = dataclasses.replace(smoke, policy=dataclasses.replace(smoke.policy, steps=24, checkpoint_every=2))
out, demos, resume = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3] == "1"
train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(preset), seed=5, out=out, demo_dir=demos,
             resume=resume, progress=False)
"""


def test_a_training_killed_at_random_points_resumes_to_the_same_weights(smoke_models, tmp_path):
    import numpy as np

    from srg.training_kit import read_state

    demos = smoke_models / "demos"
    train = lambda out, resume: [sys.executable, "-c", TRAIN, str(out), str(demos), "1" if resume else "0"]
    subprocess.run(train(tmp_path / "straight", False), check=True, timeout=300, capture_output=True)
    out, rng, kills = tmp_path / "killed", np.random.default_rng(0), 0
    steps_seen = []
    for attempt in range(4):  # three kills at random moments, then a run to the end
        proc = subprocess.Popen(train(out, (out / "checkpoint.pt").exists()), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        try:
            proc.wait(timeout=float(rng.uniform(4.0, 12.0)) if attempt < 3 else 300)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=30)
            kills += 1
        if (out / "checkpoint.pt").exists():  # never a torn checkpoint: the old one or the new one
            steps_seen.append(read_state(out / "checkpoint.pt")["step"])
            assert steps_seen[-1] % 2 == 0
        if proc.returncode == 0:
            break
    assert kills >= 1 and proc.returncode == 0, steps_seen
    a, b = read_state(tmp_path / "straight" / "checkpoint.pt"), read_state(out / "checkpoint.pt")
    assert a["step"] == b["step"] == 24
    assert all(torch.equal(a[k][n], b[k][n]) for k in ("model", "ema") for n in a[k])
