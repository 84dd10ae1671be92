"""Grasp annotations: where and how each object is meant to be grasped, in its own frame, and
that grasp in the world for the object's current pose."""

from __future__ import annotations

from dataclasses import dataclass, replace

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
    # The object is round about its z axis, so the grasp turned about that axis is the same
    # grasp (a cup's wall held anywhere round its rim, a diameter along any direction): the
    # expert takes the annotated one, the strategy check whichever turn fits the fingers best.
    round: bool = False
    # Where the strategy is a height on the object (a bottle by its neck, not its body): the TCP
    # within this of the annotated point's height, judged once the fingers settle.
    height_tolerance: float | None = None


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


def turned_to_fit(annotation: GraspAnnotation, obj_T_tcp: np.ndarray) -> GraspAnnotation:
    """A round object's annotated grasp turned about its z axis to the turn nearest a TCP pose
    (in the object's frame): towards the TCP for a grasp off the axis (a wall), to the TCP's
    closing axis for one on it (a diameter). Any other annotation is returned as it is."""
    if not annotation.round:
        return annotation
    p, axis = np.asarray(annotation.position, float), np.asarray(annotation.closing_axis, float)
    if np.hypot(p[0], p[1]) > 1e-6:
        turn = np.arctan2(obj_T_tcp[1, 3], obj_T_tcp[0, 3]) - np.arctan2(p[1], p[0])
    else:
        tcp_axis = obj_T_tcp[:3, 1]
        turn = np.arctan2(tcp_axis[1], tcp_axis[0]) - np.arctan2(axis[1], axis[0])
    c, s = np.cos(turn), np.sin(turn)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return replace(annotation, position=tuple(Rz @ p), closing_axis=tuple(Rz @ axis))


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
