"""PickGoods: four retail items and two distractors in clutter; the prompt names the item to pick.

Each item has a fixed grasp strategy: the chocolate bar and the biscuit and tissue boxes across
their short side, the bottle by its neck. The distractors (a soda can and a juice carton) are
never asked for. All six stand on a 2 x 3 grid of spots, arranged by one of six named layouts
(`LAYOUTS`), with seeded jitter and yaw. The prompt ("pick up the bottle") is the only thing
that says which item is wanted: the observation carries it, the policy's task-prompt embedding
reads it, and the grasp detector is asked for the prompted item's class. Lifting anything else
ends the episode (`wrong_object`).

Which item is asked for is the seed's: seed mod 4 (so trial i asks for item i mod 4), the layout
(seed div 4) mod 6. Left and right are the robot's (+y is its left).
"""

from __future__ import annotations

import numpy as np

from srg.sim.scene import BoxObject, CompoundObject, Part
from srg.tasks.grasps import GraspAnnotation
from srg.tasks.task import Placement, Task, register_task

GRASP_DEPTH = 0.025  # the finger pads close this far below an item's top


def _box(name, size, rgba, mass) -> tuple[BoxObject, GraspAnnotation]:
    """A box lying with its long side along x, held across its short horizontal side (y)."""
    sx, sy, sz = size
    grasp = GraspAnnotation(position=(0.0, 0.0, sz / 2 - min(GRASP_DEPTH, sz / 2)), closing_axis=(0.0, 1.0, 0.0),
                            width=sy, strategy="across")
    return BoxObject(name, size, mass=mass, friction=1.0, rgba=rgba), grasp


def _bottle(name, rgba, cap_rgba, mass) -> tuple[CompoundObject, GraspAnnotation]:
    """A body, a shoulder, a neck and a cap, held by the neck."""
    body_r, body_h, shoulder_h, neck_r, neck_h, cap_h = 0.030, 0.120, 0.020, 0.013, 0.030, 0.012
    height = body_h + shoulder_h + neck_h + cap_h
    z0 = -height / 2
    parts = (
        Part("cylinder", (body_r, body_h), pos=(0.0, 0.0, z0 + body_h / 2)),
        Part("cylinder", (0.021, shoulder_h), pos=(0.0, 0.0, z0 + body_h + shoulder_h / 2)),
        Part("cylinder", (neck_r, neck_h), pos=(0.0, 0.0, z0 + body_h + shoulder_h + neck_h / 2)),
        Part("cylinder", (neck_r + 0.002, cap_h), pos=(0.0, 0.0, height / 2 - cap_h / 2), rgba=cap_rgba),
    )
    neck_z = z0 + body_h + shoulder_h + neck_h / 2
    grasp = GraspAnnotation(position=(0.0, 0.0, neck_z), closing_axis=(1.0, 0.0, 0.0), width=2 * neck_r,
                            strategy="neck", round=True, height_tolerance=0.02)
    return CompoundObject(name, parts, mass=mass, friction=1.0, rgba=rgba), grasp


def _can(name, rgba, mass) -> tuple[BoxObject | CompoundObject, GraspAnnotation]:
    radius, height = 0.032, 0.115
    grasp = GraspAnnotation(position=(0.0, 0.0, height / 2 - GRASP_DEPTH), closing_axis=(1.0, 0.0, 0.0),
                            width=2 * radius, strategy="diameter", round=True)
    return CompoundObject(name, (Part("cylinder", (radius, height)),), mass=mass, friction=1.0, rgba=rgba), grasp


_ITEMS = {
    "chocolate_bar": _box("chocolate_bar", (0.130, 0.040, 0.030), rgba=(0.42, 0.16, 0.52, 1.0), mass=0.08),
    "biscuit_box": _box("biscuit_box", (0.120, 0.055, 0.075), rgba=(0.92, 0.66, 0.14, 1.0), mass=0.12),
    "tissue_box": _box("tissue_box", (0.110, 0.065, 0.055), rgba=(0.62, 0.84, 0.92, 1.0), mass=0.08),
    "bottle": _bottle("bottle", rgba=(0.22, 0.62, 0.40, 1.0), cap_rgba=(0.95, 0.95, 0.95, 1.0), mass=0.15),
}
_DISTRACTORS = {
    "soda_can": _can("soda_can", rgba=(0.82, 0.10, 0.12, 1.0), mass=0.10),
    "juice_carton": _box("juice_carton", (0.060, 0.060, 0.110), rgba=(0.95, 0.45, 0.10, 1.0), mass=0.10),
}
ITEM_NAMES = {"chocolate_bar": "chocolate bar", "biscuit_box": "biscuit box", "tissue_box": "tissue box",
              "bottle": "bottle"}

# The grid of spots: two rows (near, far) of three (left, centre, right), 16-17 cm apart, which
# leaves room for the open fingers beside any item.
SPOTS = [(x, y) for x in (0.47, 0.64) for y in (0.16, 0.0, -0.16)]
# Which object stands on which spot (spots in SPOTS' order), one line per layout: every item
# stands at the front and at the back, at the side and in the middle in some layout.
LAYOUTS = (
    ("chocolate_bar", "bottle", "biscuit_box", "soda_can", "tissue_box", "juice_carton"),
    ("tissue_box", "chocolate_bar", "soda_can", "biscuit_box", "juice_carton", "bottle"),
    ("bottle", "juice_carton", "tissue_box", "chocolate_bar", "biscuit_box", "soda_can"),
    ("biscuit_box", "soda_can", "chocolate_bar", "bottle", "tissue_box", "juice_carton"),
    ("juice_carton", "tissue_box", "bottle", "soda_can", "chocolate_bar", "biscuit_box"),
    ("soda_can", "biscuit_box", "juice_carton", "tissue_box", "bottle", "chocolate_bar"),
)


def _layout(k: int, order) -> Placement:
    return Placement(f"layout{k}", xy=dict(zip(order, SPOTS)))


@register_task
class PickGoods(Task):
    name = "pickgoods"
    display_name = "PickGoods"
    prompt = "pick up the chocolate bar"  # of a placement given without a seed; each episode names its item
    objects = tuple(o for o, _ in (*_ITEMS.values(), *_DISTRACTORS.values()))
    target = "chocolate_bar"
    grasps = {name: g for name, (_, g) in (*_ITEMS.items(), *_DISTRACTORS.items())}
    placements = tuple(_layout(k, order) for k, order in enumerate(LAYOUTS))
    items = tuple(_ITEMS)
    jitter_xy = 0.012
    jitter_yaw = np.radians(20)
    max_steps = 100
    wrong_object_ends_episode = True

    def initial_state(self, seed: int, placement: int | None = None):
        seed = int(seed)
        target = self.items[seed % len(self.items)]
        p = self.placements[(seed // len(self.items)) % len(self.placements) if placement is None else placement]
        return self.place(seed, p, p.xy, target)

    def prompt_for(self, state) -> str:
        return f"pick up the {ITEM_NAMES[state.target]}"

    def prompted_objects(self, prompt: str) -> tuple[str, ...]:
        named = [item for item, words in ITEM_NAMES.items() if prompt == f"pick up the {words}"]
        if not named:
            raise ValueError(f"{self.name}: the prompt {prompt!r} names none of the items "
                             f"({', '.join(ITEM_NAMES.values())})")
        return tuple(named)
