"""The commit a result records is dirty when code differs from it, not when the harness's own outputs do."""

import subprocess

from srg.provenance import changed_files, describe_checkout


def _git(root, *args):
    subprocess.run(["git", "-c", "user.email=t@t", "-c", "user.name=t", *args], cwd=root, check=True, timeout=60,
                   capture_output=True)


def test_dirty_means_code_changed_not_results(tmp_path):
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "episodes.csv").write_text("a\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "commit", "-qm", "init")
    clean = describe_checkout(tmp_path)
    assert len(clean) == 40 and "+" not in clean

    (tmp_path / "results" / "episodes.csv").write_text("a\nb\n")  # a sweep appended a row
    (tmp_path / "untracked.txt").write_text("scratch\n")
    assert describe_checkout(tmp_path) == clean

    (tmp_path / "code.py").write_text("x = 2\n")
    assert describe_checkout(tmp_path) == clean + "+dirty"
    assert changed_files(tmp_path) == ["code.py"]


def test_a_new_variant_file_not_committed_is_a_change(tmp_path):
    (tmp_path / "ablations").mkdir()
    (tmp_path / "ablations" / "dp.toml").write_text("name = 'dp'\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "commit", "-qm", "init")
    assert changed_files(tmp_path) == []
    (tmp_path / "ablations" / "mine.toml").write_text("name = 'mine'\n")
    assert changed_files(tmp_path) == ["ablations/mine.toml"] and describe_checkout(tmp_path).endswith("+dirty")


def test_not_a_checkout(tmp_path):
    assert describe_checkout(tmp_path) == "unknown"
