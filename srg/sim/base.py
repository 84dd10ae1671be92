"""The SimBackend protocol: all that tasks, the environment and the recorder see of an engine.

Tasks and the expert talk to a backend only through these methods, by body and camera name.
Poses are (position, quaternion xyzw) in the world frame; renders are numpy arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from srg.sim.scene import Intrinsics, SceneSpec


@dataclass
class Frame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray | None  # (H, W) float32, metres along the optical axis
    seg: np.ndarray | None  # (H, W) int32: SEG_BACKGROUND, SEG_ROBOT or an object's seg id


RENDER_PROFILES = ("harness", "plain")


def check_render_profile(profile: str) -> str:
    """'harness': the harness's rendering choices; 'plain': the engine's defaults (bench baseline)."""
    if profile not in RENDER_PROFILES:
        raise ValueError(f"render_profile must be one of {', '.join(RENDER_PROFILES)}, got {profile!r}")
    return profile


class SimUnavailableError(RuntimeError):
    """The engine or its renderer cannot start here; the message says what to install."""


@runtime_checkable
class SimBackend(Protocol):
    name: str
    scene: SceneSpec

    def reset(self, arm_q: np.ndarray, finger_width: float,
              object_poses: dict[str, tuple[np.ndarray, np.ndarray]]) -> None: ...

    def set_joint_targets(self, arm_q: np.ndarray, finger_width: float) -> None: ...

    def step(self, n: int) -> None:
        """Advance the physics by n time steps of scene.physics.timestep."""

    @property
    def sim_time(self) -> float: ...

    def joint_positions(self) -> np.ndarray:
        """(9,): the seven arm joints, then the two finger joints (metres each)."""

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]: ...

    def body_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]: ...

    def in_contact(self, body_a: str, body_b: str) -> bool: ...

    def is_finite(self) -> bool: ...

    def render(self, camera: str, depth: bool = True, seg: bool = False) -> Frame: ...

    def camera_intrinsics(self, camera: str) -> Intrinsics: ...

    def camera_pose(self, camera: str) -> np.ndarray:
        """World-from-camera 4x4 transform (OpenCV axes), read from the engine's state."""

    def physics_parameters(self) -> dict: ...

    def close(self) -> None: ...
