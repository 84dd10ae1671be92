"""Provenance attached to every result: git commit, package versions, machine, config."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path

from srg.blas import kernels_provenance
from srg.layout import SOURCE_ROOT

REPO_ROOT = SOURCE_ROOT
PACKAGES = ("srg", "numpy", "torch", "torchvision", "mujoco", "pybullet", "opencv-python-headless",
            "diffusers", "gymnasium", "filterpy", "rerun-sdk", "threadpoolctl")


# What does not produce a result: the outputs the harness itself writes into tracked files
# (episodes.csv grows during a sweep, a report rewrites its tables) and the tests.
NOT_PRODUCING = ("results", "tests")
# Where a new file, not yet committed, changes what runs: code, variants, presets, the pins.
CODE_PATHS = ("srg", "ablations", "repro", "pyproject.toml", "requirements.lock", "Makefile")


def changed_files(root: Path) -> list[str] | None:
    """The files of the checkout at `root` that differ from its commit and could change a result:
    modified tracked files outside NOT_PRODUCING, and new files git does not ignore in CODE_PATHS
    (a variant file not committed yet). None when `root` is not a git checkout."""
    git = lambda *args: subprocess.run(["git", *args], cwd=root, capture_output=True, text=True,
                                       check=True).stdout
    try:
        tracked = git("status", "--porcelain", "--untracked-files=no", "--", ".",
                      *[f":(exclude){d}" for d in NOT_PRODUCING])
        new = git("ls-files", "--others", "--exclude-standard", "--", *CODE_PATHS)
    except (OSError, subprocess.CalledProcessError):
        return None
    return [line[3:] for line in tracked.splitlines() if line.strip()] + new.split()


def file_at(commit: str, path: str, root: Path | None = None) -> bytes:
    """A file as `commit` of the checkout at `root` (this one by default) held it: results a
    later run replaced stay readable by the scripts that measured from them."""
    shown = subprocess.run(["git", "show", f"{commit}:{path}"], cwd=root or REPO_ROOT, capture_output=True,
                           timeout=60)
    if shown.returncode:
        raise FileNotFoundError(f"{commit} holds no {path} ({shown.stderr.decode(errors='replace').strip()})")
    return shown.stdout


def describe_checkout(root: Path) -> str:
    """root's commit, with '+dirty' when its code or configs differ from it (`changed_files`)."""
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                             check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha + ("+dirty" if changed_files(root) else "")


@lru_cache(maxsize=1)
def git_commit() -> str:
    """This checkout's commit ('+dirty' when its code or configs differ from it), once per process."""
    return describe_checkout(REPO_ROOT)


def package_versions() -> dict[str, str]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def machine() -> str:
    """The host name, the machine id and the boot id, where there are: machines made from one
    image share a name and a machine id, and a new machine is at least a new boot."""
    ids = [f"{what} {path.read_text().strip()[:12]}" for what, path in
           (("machine", Path("/etc/machine-id")), ("boot", Path("/proc/sys/kernel/random/boot_id"))) if path.exists()]
    return platform.node() + (f" ({', '.join(ids)})" if ids else "")


def provenance(**config) -> dict:
    from srg.device import cpu_kind

    return {
        "git_commit": git_commit(), "packages": package_versions(), "python": sys.version.split()[0],
        "platform": platform.platform(), "cpu_count": os.cpu_count(), "cpu": cpu_kind(),
        "blas": kernels_provenance(), "config": config,
    }

