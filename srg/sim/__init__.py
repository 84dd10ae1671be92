"""Simulator registry. Engines are imported only when a backend is built, so listing the
simulators (or running a task's pure logic) never starts MuJoCo or PyBullet."""

from __future__ import annotations

from typing import Callable

from srg.registry import Registry
from srg.sim.base import Frame, SimBackend, SimUnavailableError
from srg.sim.scene import SceneSpec

SIMULATORS: Registry[Callable[[SceneSpec], SimBackend]] = Registry("simulator")


def _mujoco():
    from srg.sim.mujoco_backend import MujocoBackend

    return MujocoBackend


def _pybullet():
    from srg.sim.pybullet_backend import PybulletBackend

    return PybulletBackend


SIMULATORS.register_lazy("mujoco", _mujoco)
SIMULATORS.register_lazy("pybullet", _pybullet)


def make_backend(sim: str, scene: SceneSpec, render_profile: str = "harness") -> SimBackend:
    return SIMULATORS.get(sim)(scene, render_profile=render_profile)


__all__ = ["SIMULATORS", "make_backend", "Frame", "SimBackend", "SimUnavailableError", "SceneSpec"]
