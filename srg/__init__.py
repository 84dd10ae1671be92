"""srg: a harness that reproduces and stress-tests "Spatial RoboGrasp" in MuJoCo and PyBullet."""

import os

# MuJoCo picks its OpenGL platform when first imported; headless EGL unless the user chose.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

# before anything imports numpy: its BLAS's kernels change a recording's last bits (srg/blas.py)
from srg.blas import pin_kernels  # noqa: E402

pin_kernels()

__version__ = "0.1.0"


def make_env(*args, **kwargs):
    from srg.env import make_env as _make_env

    return _make_env(*args, **kwargs)


make_env.__doc__ = "srg.make_env(task, sim, seed=None, exposure_ms=None, ...) -> gymnasium.Env"
