"""The environment under a result is the one a fresh clone installs: requirements.lock pins every
package, and what is installed of the simulation and learning stack is what it says."""

from importlib import metadata
from pathlib import Path

import pytest

LOCK = Path(__file__).resolve().parent.parent / "requirements.lock"
STACK = ("torch", "torchvision", "mujoco", "pybullet", "numpy", "opencv-python-headless", "diffusers", "rerun-sdk",
         "filterpy", "gymnasium", "scipy", "threadpoolctl")


def locked() -> dict[str, str]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"requirements.lock: {line!r} is not pinned with =="
            pins[name.lower().replace("_", "-")] = version
    return pins


def test_the_lock_pins_the_whole_stack():
    pins = locked()
    assert set(STACK) <= set(pins)
    assert "srg" not in pins  # the package itself is installed from the checkout


@pytest.mark.parametrize("package", STACK)
def test_installed_versions_are_the_locked_ones(package):
    assert metadata.version(package) == locked()[package], "re-run `make venv` (requirements.lock changed?)"
