"""Grasp-box labels: the intended grasp of each object, projected into the front camera as an
oriented box (x, y, w, h, theta) with its class.

The box is centred on the projected grasp point; w spans the object's width along the closing
axis (between where the two finger pads touch it), h the finger pads' extent across it, and
theta is the image angle of the closing axis in [-pi/2, pi/2) (a grasp and its half-turn are the
same grasp). Whether the grasp is visible comes from the segmentation: the fraction of the
box's pixels that show the object itself, so a box hidden by the arm is marked as such. An
object parked off the table has no box (NaN) and nothing visible.
"""

from __future__ import annotations

import numpy as np

from srg.geometry import project_points, wrap_half_turn
from srg.sim.base import SimBackend
from srg.tasks.task import Task

FINGER_PAD_WIDTH = 0.02  # metres across the closing axis; the Panda's pads are ~2 cm wide


def grasp_box(intrinsics, world_T_cam, position, closing_axis, width) -> np.ndarray:
    """(x, y, w, h, theta) of a top-down grasp in the image."""
    across = np.cross([0.0, 0.0, 1.0], closing_axis)
    pts = np.array([position, position + closing_axis * width / 2, position - closing_axis * width / 2,
                    position + across * FINGER_PAD_WIDTH / 2, position - across * FINGER_PAD_WIDTH / 2])
    uv, _ = project_points(intrinsics, world_T_cam, pts)
    along = uv[1] - uv[2]
    theta = float(np.arctan2(along[1], along[0]))
    return np.array([uv[0, 0], uv[0, 1], np.linalg.norm(along), np.linalg.norm(uv[3] - uv[4]),
                     float(wrap_half_turn(theta))])


def box_pixel_mask(box, height: int, width: int) -> np.ndarray:
    x, y, w, h, theta = box
    vv, uu = np.mgrid[0:height, 0:width]
    du, dv = uu - x, vv - y
    c, s = np.cos(theta), np.sin(theta)
    along, across = du * c + dv * s, -du * s + dv * c
    return (np.abs(along) <= max(w, 1.0) / 2) & (np.abs(across) <= max(h, 1.0) / 2)


def grasp_labels(task: Task, backend: SimBackend, front_seg: np.ndarray, present, camera: str = "front"):
    """Boxes (n_obj, 5), class ids (n_obj,) and visible fractions (n_obj,) for every object of
    the task; those not `present` on the table get NaN boxes, seen nowhere."""
    K = backend.camera_intrinsics(camera)
    T = backend.camera_pose(camera)
    boxes, classes, visible = [], [], []
    for o in task.objects:
        classes.append(task.class_id(o.name))
        if o.name not in present:
            boxes.append(np.full(5, np.nan))
            visible.append(0.0)
            continue
        g = task.grasp(backend, o.name)
        box = grasp_box(K, T, g.position, g.closing_axis, g.width)
        mask = box_pixel_mask(box, K.height, K.width)
        n = int(mask.sum())
        seen = float((front_seg[mask] == backend.scene.seg_id(o.name)).sum() / n) if n else 0.0
        boxes.append(box)
        visible.append(seen)
    return np.array(boxes, np.float32), np.array(classes, np.int16), np.array(visible, np.float32)
