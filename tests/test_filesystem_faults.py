"""A full disk and a read-only filesystem, as a machine gives them: `srg report`, `demos`, `eval`
and `train` stop with one line naming the path, and what was on the disk is as it was. Each case
runs on a tmpfs this test mounts (skipped where this user cannot mount one)."""

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import blank_row

from srg.store import EPISODE_FIELDS


@pytest.fixture()
def mount(tmp_path):
    """A fresh 256 MB tmpfs: yields its path; unmounted at the end."""
    point = tmp_path / "fs"
    point.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256m", "tmpfs", str(point)], capture_output=True,
                          text=True)
    if done.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip() or done.returncode}")
    yield point
    subprocess.run(["umount", "-l", str(point)], check=False)


def make_full(point: Path) -> None:
    """Fill the filesystem to its last byte (unbuffered: a buffer would fail at close)."""
    fd = os.open(point / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        for size in (1 << 20, 1 << 12, 1):
            try:
                while True:
                    os.write(fd, b"\0" * size)
            except OSError:
                pass
    finally:
        os.close(fd)


def make_read_only(point: Path) -> None:
    subprocess.run(["mount", "-o", "remount,ro", str(point)], check=True)


SPOIL = {"full": make_full, "read-only": make_read_only}
WHY = {"full": "no space left on its device", "read-only": "the filesystem is read-only"}


def srg(*args: str, root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "srg", *args, "--root", str(root)], capture_output=True, text=True,
                          env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}, timeout=600)


def digests(root: Path) -> dict:
    return {p.relative_to(root): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != "filler"}


def assert_one_line(done: subprocess.CompletedProcess, command: str, why: str) -> None:
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    [line] = [x for x in done.stderr.splitlines() if x.startswith(f"srg {command}: error:")]
    assert why in line, line


def write_episodes(path: Path) -> None:
    import csv

    path.parent.mkdir(parents=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        w.writerows([blank_row(exposure_ms=str(e)) for e in (10, 100)])


@pytest.mark.parametrize("spoil", SPOIL)
def test_report_and_demos_on_a_spoilt_disk_are_one_line_and_leave_it_as_it_was(mount, spoil):
    write_episodes(mount / "results" / "smoke" / "mujoco" / "episodes.csv")
    before = digests(mount)
    SPOIL[spoil](mount)
    assert_one_line(srg("report", "--preset", "smoke", "--sim", "mujoco", root=mount), "report", WHY[spoil])
    assert_one_line(srg("demos", "--task", "pickbig", "--sim", "mujoco", "--preset", "smoke", "--episodes", "1",
                        root=mount), "demos", WHY[spoil])
    assert digests(mount) == before


@pytest.mark.parametrize("spoil", SPOIL)
def test_eval_and_train_on_a_spoilt_disk_are_one_line_and_leave_it_as_it_was(mount, spoil, smoke_models):
    task = Path("runs") / "smoke" / "mujoco" / "pickbig"
    for part in (task / "dp", task / "perception", Path("demos")):  # what DP's eval and training read
        shutil.copytree(smoke_models / part, mount / part)
    before = digests(mount)
    SPOIL[spoil](mount)
    assert_one_line(srg("eval", "--task", "pickbig", "--sim", "mujoco", "--variant", "dp", "--preset", "smoke",
                        "--exposures", "100", "--trials", "1", "--workers", "1", root=mount), "eval", WHY[spoil])
    assert_one_line(srg("train", "--task", "pickbig", "--sim", "mujoco", "--variant", "dp", "--preset", "smoke",
                        "--demos", str(mount / "demos"), "--train-seed", "3", root=mount), "train", WHY[spoil])
    after = digests(mount)
    assert {p: after[p] for p in before} == before  # what was there is as it was
    empty = hashlib.sha256(b"").hexdigest()
    assert all(after[p] == empty for p in set(after) - set(before))  # at most empty locks (and rows file) are new
