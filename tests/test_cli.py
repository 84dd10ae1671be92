import json
import subprocess
import sys

import pytest


def srg(*args, check=True):
    p = subprocess.run([sys.executable, "-m", "srg", *args], capture_output=True, text=True, timeout=300)
    if check and p.returncode != 0:
        raise AssertionError(p.stderr)
    return p


def last_json(p):
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_list():
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS

    out = last_json(srg("list"))
    assert out["tasks"] == TASKS.names() and out["simulators"] == SIMULATORS.names()
    assert out["exposures_ms"] == [10, 20, 40, 60, 80, 100, 120, 140, 160, 170]
    assert {"smoke", "cpu", "paper"} <= set(out["presets"])


@pytest.mark.parametrize("args, needle", [
    (["expert", "--task", "pickhuge"], "pickbig"),
    (["expert", "--sim", "gazebo"], "pybullet"),
    (["expert", "--preset", "huge"], "smoke"),
])
def test_unknown_names_are_errors_listing_the_valid_ones(args, needle):
    p = srg(*args, check=False)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize("args, needle", [
    (["train", "--train-seed", "-1"], "training seed"),
    (["eval", "--train-seed", "one"], "training seed"),
    (["eval", "--split", "train"], "test"),
    (["report", "--split", "all"], "val"),
])
def test_bad_training_seeds_and_splits_are_errors(args, needle):
    p = srg(*args, check=False)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr


def test_expert_prints_json_last(tmp_path):
    out = last_json(srg("expert", "--episodes", "1", "--preset", "smoke", "--seed", "2"))
    assert out["episodes"] == 1 and out["tsr"] == 1.0 and out["gsr"] == 1.0
    assert {"grasp_attempts", "grasp_successes", "air_closes", "wall_seconds"} <= set(out)


def test_exposure_strip_writes_a_png(tmp_path):
    import cv2

    out = last_json(srg("exposure-strip", "--sim", "pybullet", "--preset", "smoke", "--out", str(tmp_path / "s.png")))
    img = cv2.imread(out["out"])
    assert img is not None and img.shape[1] > 10 * img.shape[0] / 3


def test_missing_egl_names_the_debian_packages(monkeypatch):
    import mujoco

    from srg.sim.base import SimUnavailableError
    from srg.sim.mujoco_backend import MujocoBackend
    from srg.tasks import TASKS

    def no_egl(*a, **k):
        raise RuntimeError("cannot open libEGL.so.1")

    monkeypatch.setattr(mujoco, "GLContext", no_egl)
    b = MujocoBackend(TASKS.get("pickbig").scene(80, 60))
    with pytest.raises(SimUnavailableError, match="libegl1"):
        b.render("front")


def test_bench_train_without_demos_says_how_to_record_them(tmp_path):
    p = subprocess.run([sys.executable, "-m", "srg", "bench", "train", "--preset", "smoke", "--sims", "pybullet",
                        "--root", str(tmp_path)],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert p.returncode == 2 and "srg demos --task pickbig --sim pybullet --preset smoke" in p.stderr


def test_bench_train_trains_on_the_task_it_is_given_and_refuses_an_unknown_one(tmp_path):
    from srg.tasks import TASKS

    task = TASKS.names()[-1]
    common = ["bench", "train", "--preset", "smoke", "--sims", "mujoco", "--root", str(tmp_path)]
    p = subprocess.run([sys.executable, "-m", "srg", *common, "--task", task],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert p.returncode == 2 and f"srg demos --task {task} --sim mujoco --preset smoke" in p.stderr
    p = subprocess.run([sys.executable, "-m", "srg", *common, "--task", "no-such-task"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert p.returncode != 0 and "no-such-task" in p.stderr and TASKS.names()[0] in p.stderr


def test_a_pipeline_dry_run_says_what_would_run_and_about_how_long(tmp_path):
    p = srg("pipeline", "table1", "--preset", "smoke", "--tasks", "pickbig", "--variants", "dp", "--sims", "mujoco",
            "--root", str(tmp_path), "--dry-run")
    out = last_json(p)
    assert out["would_run"] and out["done"] == [] and not (tmp_path / "runs").exists()  # nothing ran
    assert out["estimate"]["finished_stages_behind_it"] == 0 and "train" in out["estimate"]["kinds_without_estimate"]
    assert f"would run {len(out['would_run'])} stage(s), 0 done" in p.stderr and "no estimate yet for" in p.stderr


def test_bench_train_takes_a_precision_and_refuses_an_unknown_one(tmp_path):
    from srg.bench_train import _with_precision, bench_train
    from srg.context import RunContext
    from srg.presets import PRESETS

    smoke = PRESETS.get("smoke")
    assert _with_precision(smoke, "bf16").policy.precision == "bf16" and _with_precision(smoke, None) is smoke
    with pytest.raises(ValueError, match="precision must be one of auto, fp32, bf16"):
        bench_train(RunContext.of(smoke, tmp_path), precision="fp16")
    p = subprocess.run([sys.executable, "-m", "srg", "bench", "train", "--preset", "smoke", "--precision", "fp16",
                        "--root", str(tmp_path)], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert p.returncode == 2 and "invalid choice: 'fp16'" in p.stderr


def test_bench_train_profile_trains_in_the_precision_it_is_given(tmp_path, monkeypatch):
    import srg.bench_train
    from srg.cli import main

    seen = []
    monkeypatch.setattr(srg.bench_train, "bench_train_profile", lambda ctx, **kw: seen.append(ctx.preset) or {})
    for precision, expected in (("fp32", "fp32"), ("bf16", "bf16"), (None, "fp32")):  # smoke's own: fp32
        assert main(["bench", "train", "--profile", "--preset", "smoke", "--root", str(tmp_path),
                     *(["--precision", precision] if precision else [])]) == 0
        assert seen[-1].policy.precision == expected


def test_a_librarys_exception_reaches_the_user_as_one_line_naming_the_input(tmp_path, monkeypatch, capsys):
    """scipy's own complaint (here: a bootstrap over one observation) is not the message: the
    line names the command's input and where the traceback was kept, and says what to do."""
    import tempfile

    import numpy as np
    from scipy import stats

    import srg.report.table1
    from srg.cli import main

    def broken_report(*args, **kwargs):
        stats.bootstrap((np.zeros(1),), np.mean)

    monkeypatch.setattr(srg.report.table1, "report", broken_report)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert main(["report", "--preset", "smoke", "--sim", "mujoco", "--root", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("srg report: error: scipy raised ValueError in srg.cli.cmd_report")
    assert "--preset smoke" in err and "--sim mujoco" in err and "a bug in srg" in err
    log = next(tmp_path.glob("srg-report-*.log"))
    assert str(log) in err and "Traceback" in log.read_text() and "broken_report" in log.read_text()


def test_srgs_own_errors_keep_their_message(tmp_path, capsys):
    from srg.cli import main

    assert main(["report", "--preset", "smoke", "--sim", "mujoco", "--root", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("srg report: error: no episodes at") and "srg eval" in err


def test_the_filesystem_refusing_a_write_is_one_line_naming_the_path(tmp_path):
    # --out naming a directory: IsADirectoryError from the store, one line that says what to do
    out = tmp_path / "a_directory"
    out.mkdir()
    p = subprocess.run([sys.executable, "-m", "srg", "report", "--preset", "smoke", "--sim", "mujoco",
                        "--episodes", str(out), "--root", str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert str(out) in p.stderr and "Traceback" not in p.stderr


def test_every_filesystem_error_srg_names_has_its_line():
    import errno
    import os

    from srg.cli import FILESYSTEM_ERRORS, filesystem_error

    for code, what in FILESYSTEM_ERRORS.items():
        assert filesystem_error(OSError(code, os.strerror(code), "/data/x.csv")) == f"/data/x.csv: {what}"
    assert filesystem_error(OSError(errno.ECONNREFUSED, "refused")) is None  # not the filesystem's: a bug's path


def test_list_takes_the_root_every_command_takes(tmp_path, capsys):
    from srg.cli import main

    assert main(["list", "--root", str(tmp_path)]) == 0
    assert '"tasks"' in capsys.readouterr().out
