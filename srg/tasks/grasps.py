"""Grasp annotations: where and how each object is meant to be grasped, in its own frame, and
that grasp in the world for the object's current pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from srg.geometry import quat_to_matrix, wrap_angle
from srg.sim.robot import top_down_quat


@dataclass(frozen=True)
class GraspAnnotation:
    """The intended grasp of an object, in the object's frame: the point between the finger
    pads, the axis the fingers close along, the opening it needs and the strategy's name."""

    position: tuple[float, float, float]
    closing_axis: tuple[float, float, float]
    width: float
    strategy: str


@dataclass(frozen=True)
class WorldGrasp:
    position: np.ndarray  # (3,) world
    closing_axis: np.ndarray  # (3,) world, unit, horizontal for top-down grasps
    quat: np.ndarray  # TCP orientation (x, y, z, w): top-down, closing along the axis, yaw in (-pi/2, pi/2]
    width: float
    strategy: str

    @property
    def yaw(self) -> float:
        return float(np.arctan2(self.closing_axis[1], self.closing_axis[0]))


def world_grasp(annotation: GraspAnnotation, obj_pos, obj_quat) -> WorldGrasp:
    R = quat_to_matrix(obj_quat)
    axis = R @ np.asarray(annotation.closing_axis, dtype=float)
    axis[2] = 0.0
    axis /= np.linalg.norm(axis)
    yaw = float(np.arctan2(axis[1], axis[0]))
    if yaw <= -np.pi / 2 or yaw > np.pi / 2:  # the two finger orders are the same grasp
        axis, yaw = -axis, float(wrap_angle(yaw + np.pi))
    return WorldGrasp(position=np.asarray(obj_pos) + R @ np.asarray(annotation.position), closing_axis=axis,
                      quat=top_down_quat(yaw), width=annotation.width, strategy=annotation.strategy)
