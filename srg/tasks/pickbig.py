"""PickBig: two blocks of the same shape and colour that differ only in size; grasp the larger
one across its diameter (its short horizontal side) and lift it.

As in the paper, the pair is placed in eight named configurations (side by side, one behind
the other, and on the four diagonals, each with the big block on either side), with a small
seeded jitter in position and yaw. Left and right are the robot's (+y is its left).
"""

from __future__ import annotations

import numpy as np

from srg.sim.scene import BoxObject
from srg.tasks.grasps import GraspAnnotation
from srg.tasks.task import Placement, Task, register_task

BLOCK_RGBA = (0.80, 0.22, 0.12, 1.0)
BIG = (0.050, 0.070, 0.055)  # short side, long side, height (m); 5 cm fits the 8 cm gripper
SMALL_SCALE = 0.7  # the small block is the big one scaled by this: same shape, 30% smaller
SMALL = tuple(round(v * SMALL_SCALE, 4) for v in BIG)
GRASP_DEPTH = 0.025  # the finger pads close this far below the top face


def _diameter_grasp(size) -> GraspAnnotation:
    sx, _, sz = size
    return GraspAnnotation(position=(0.0, 0.0, sz / 2 - min(GRASP_DEPTH, sz / 2)),
                           closing_axis=(1.0, 0.0, 0.0), width=sx, strategy="diameter")


CX, DY, DX = 0.55, 0.09, 0.085  # workspace centre and half-separations of the pair


def _pair(name, big_xy, small_xy) -> Placement:
    return Placement(name=name, xy={"big_block": big_xy, "small_block": small_xy})


@register_task
class PickBig(Task):
    name = "pickbig"
    display_name = "PickBig"
    prompt = "pick up the bigger block"
    objects = (
        BoxObject("big_block", BIG, mass=0.12, friction=1.0, rgba=BLOCK_RGBA),
        BoxObject("small_block", SMALL, mass=0.05, friction=1.0, rgba=BLOCK_RGBA),
    )
    target = "big_block"
    grasps = {"big_block": _diameter_grasp(BIG), "small_block": _diameter_grasp(SMALL)}
    placements = (
        _pair("big_left", (CX, DY), (CX, -DY)),
        _pair("big_right", (CX, -DY), (CX, DY)),
        _pair("big_near", (CX - DX, 0.0), (CX + DX, 0.0)),
        _pair("big_far", (CX + DX, 0.0), (CX - DX, 0.0)),
        _pair("big_near_left", (CX - DX, DY), (CX + DX, -DY)),
        _pair("big_near_right", (CX - DX, -DY), (CX + DX, DY)),
        _pair("big_far_left", (CX + DX, DY), (CX - DX, -DY)),
        _pair("big_far_right", (CX + DX, -DY), (CX - DX, DY)),
    )
    jitter_xy = 0.015
    jitter_yaw = np.radians(20)
    max_steps = 100
