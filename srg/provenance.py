"""Provenance attached to every result: git commit, package versions, machine, config."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path

from srg.layout import SOURCE_ROOT

REPO_ROOT = SOURCE_ROOT
PACKAGES = ("srg", "numpy", "torch", "torchvision", "mujoco", "pybullet", "opencv-python-headless",
            "diffusers", "gymnasium", "filterpy", "rerun-sdk")


# Outputs the harness itself writes into tracked files (episodes.csv grows during a sweep, a
# report rewrites its tables): changing them does not change what produced a result.
OUTPUT_DIRS = ("results",)


def describe_checkout(root: Path) -> str:
    """root's commit, with '+dirty' when tracked files outside OUTPUT_DIRS differ from it."""
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                             check=True).stdout.strip()
        excluded = [f":(exclude){d}" for d in OUTPUT_DIRS]
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".", *excluded],
                               cwd=root, capture_output=True, text=True, check=True).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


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


def provenance(**config) -> dict:
    return {
        "git_commit": git_commit(), "packages": package_versions(), "python": sys.version.split()[0],
        "platform": platform.platform(), "cpu_count": os.cpu_count(), "config": config,
    }

