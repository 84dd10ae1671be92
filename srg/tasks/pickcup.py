"""PickCup: one cup on the table, of five types, each grasped with its own strategy; pick it up
and hold it upright.

The paper's three strategies (its Fig. "grasping strategies for the PickCup task"): a mug held
by its handle, a thin-walled cup held on its wall (one finger inside, one outside) and a cup
held across its diameter. Two more cups, a different mug (handle) and a different plastic cup
(diameter), are the few-shot objects: training sees them in only `FEW_SHOT_DEMOS` of the
demonstrations, and evaluation tries every cup alike (research question 2 of the paper).

Every cup is a compound of boxes and cylinders, which both engines collide alike (no concave
mesh). The cup stands at one of four positions, with seeded jitter and yaw. Left and right are
the robot's (+y is its left).

Which cup an episode shows is the seed's (the same in every simulator, variant and exposure):
- evaluation seeds (at or above DEMO_SEED_LIMIT): trial i shows cup i mod 5 at position
  (i div 5) mod 4, so every run of 20 trials tries each cup at each position once;
- demonstration seeds: the few-shot cups at the seeds listed in `FEW_SHOT_DEMO_SEEDS` (spread
  over the four positions), the three training cups in turn at the other seeds, at position
  seed mod 4.
"""

from __future__ import annotations

import numpy as np

from srg.sim.scene import CompoundObject, Part
from srg.tasks.grasps import GraspAnnotation
from srg.tasks.task import DEMO_SEED_LIMIT, Placement, Task, register_task

GRASP_DEPTH = 0.025  # the finger pads close this far below the rim (or the handle's top)
WALL = 0.004  # the thin-walled cup's wall
STAVES = 12  # the thin-walled cup's wall, as boxes around its axis (a compound holds at most 16 parts)


def _mug(name: str, radius: float, height: float, handle_reach: float, handle_height: float,
         body_rgba, handle_rgba, mass: float) -> tuple[CompoundObject, GraspAnnotation]:
    """A solid-bodied mug with a C-shaped handle on its +x side: two arms and an upright bar.
    The handle strategy closes the fingers across the bar (along y), at its middle."""
    bar, arm = 0.012, 0.010  # the bar's radial thickness, the arms' height
    thick = 0.018  # the handle's thickness along y, which the fingers close across
    bar_x = radius + handle_reach
    arm_len = handle_reach + bar / 2
    arm_x = radius + arm_len / 2 - 0.002  # the arms reach 2 mm into the body, so the handle is one piece
    arm_z = handle_height / 2 - arm / 2
    parts = (
        Part("cylinder", (radius, height)),
        Part("box", (bar, thick, handle_height), pos=(bar_x, 0.0, 0.0), rgba=handle_rgba),
        Part("box", (arm_len + 0.004, thick, arm), pos=(arm_x, 0.0, arm_z), rgba=handle_rgba),
        Part("box", (arm_len + 0.004, thick, arm), pos=(arm_x, 0.0, -arm_z), rgba=handle_rgba),
    )
    grasp = GraspAnnotation(position=(bar_x, 0.0, 0.0), closing_axis=(0.0, 1.0, 0.0), width=thick, strategy="handle")
    return CompoundObject(name, parts, mass=mass, friction=1.0, rgba=body_rgba), grasp


def _thin_walled_cup(name: str, radius: float, height: float, rgba, mass: float) -> tuple[CompoundObject, GraspAnnotation]:
    """An open cup: a bottom disc and a wall of `STAVES` thin boxes. The wall strategy closes
    the fingers across the wall (radially) at its +x side, one finger inside the cup."""
    mid = radius - WALL / 2
    stave = 2 * np.pi * mid / STAVES * 1.08  # a little wider than the arc, so the wall has no gaps
    bottom = 0.006
    parts = [Part("cylinder", (radius, bottom), pos=(0.0, 0.0, -height / 2 + bottom / 2))]
    for k in range(STAVES):
        a = 2 * np.pi * k / STAVES
        parts.append(Part("box", (WALL, stave, height - bottom), pos=(mid * np.cos(a), mid * np.sin(a), bottom / 2),
                          quat=(0.0, 0.0, np.sin(a / 2), np.cos(a / 2))))
    grasp = GraspAnnotation(position=(mid, 0.0, height / 2 - GRASP_DEPTH), closing_axis=(1.0, 0.0, 0.0), width=WALL,
                            strategy="wall", round=True)
    return CompoundObject(name, tuple(parts), mass=mass, friction=1.0, rgba=rgba), grasp


def _tumbler(name: str, sections, rgba, mass: float) -> tuple[CompoundObject, GraspAnnotation]:
    """A cup of stacked cylinders (radius, height), bottom first, held across its diameter
    near the rim."""
    height = sum(h for _, h in sections)
    parts, z = [], -height / 2
    for r, h in sections:
        parts.append(Part("cylinder", (r, h), pos=(0.0, 0.0, z + h / 2)))
        z += h
    top_radius = sections[-1][0]
    grasp = GraspAnnotation(position=(0.0, 0.0, height / 2 - GRASP_DEPTH), closing_axis=(1.0, 0.0, 0.0),
                            width=2 * top_radius, strategy="diameter", round=True)
    return CompoundObject(name, tuple(parts), mass=mass, friction=1.0, rgba=rgba), grasp


_CUPS = {
    "mug": _mug("mug", 0.038, 0.090, handle_reach=0.026, handle_height=0.060, body_rgba=(0.78, 0.16, 0.14, 1.0),
                handle_rgba=(0.78, 0.16, 0.14, 1.0), mass=0.10),
    "paper_cup": _thin_walled_cup("paper_cup", 0.045, 0.100, rgba=(0.93, 0.90, 0.80, 1.0), mass=0.04),
    "tumbler": _tumbler("tumbler", ((0.030, 0.100),), rgba=(0.20, 0.55, 0.85, 1.0), mass=0.08),
    # the few-shot cups: a green mug of another shape (taller, slimmer, a longer handle), and a
    # blue plastic cup that widens towards its rim
    "green_mug": _mug("green_mug", 0.034, 0.100, handle_reach=0.030, handle_height=0.070,
                      body_rgba=(0.20, 0.62, 0.30, 1.0), handle_rgba=(0.16, 0.50, 0.24, 1.0), mass=0.10),
    "plastic_cup": _tumbler("plastic_cup", ((0.026, 0.035), (0.029, 0.035), (0.032, 0.035)),
                            rgba=(0.15, 0.30, 0.80, 1.0), mass=0.05),
}
TRAINING_CUPS = ("mug", "paper_cup", "tumbler")
FEW_SHOT_DEMOS = {"green_mug": 5, "plastic_cup": 10}
# The demonstration seeds that show a few-shot cup; seed mod 4 is the position, so each cup's
# seeds spread over all four. Demonstrations are seeds 0, 1, ...: any preset with at least 100
# of them holds exactly FEW_SHOT_DEMOS of each (fewer for a smaller preset).
FEW_SHOT_DEMO_SEEDS = {"green_mug": (3, 24, 45, 66, 87), "plastic_cup": (1, 10, 19, 28, 37, 46, 55, 64, 73, 82)}

CX, DX, DY = 0.56, 0.06, 0.10
POSITIONS = (
    Placement("near_left", {"cup": (CX - DX, DY)}),
    Placement("near_right", {"cup": (CX - DX, -DY)}),
    Placement("far_left", {"cup": (CX + DX, DY)}),
    Placement("far_right", {"cup": (CX + DX, -DY)}),
)
# The handle (and the annotated wall point) faces the robot's left, seen side-on by the front
# camera, give or take the yaw jitter.
NOMINAL_YAW = np.pi / 2


@register_task
class PickCup(Task):
    name = "pickcup"
    display_name = "PickCup"
    prompt = "pick up the cup"
    objects = tuple(cup for cup, _ in _CUPS.values())
    target = "mug"  # the cup of a placement given without a seed; each episode's is the seed's
    grasps = {name: grasp for name, (_, grasp) in _CUPS.items()}
    placements = POSITIONS
    cups = tuple(_CUPS)
    few_shot = tuple(FEW_SHOT_DEMOS)  # evaluated like the others, reported apart
    jitter_xy = 0.015
    jitter_yaw = np.radians(35)
    max_steps = 100
    max_tilt = np.radians(30)  # the cup held upright
    # which part of the cup the fingers hold: the TCP within 2 cm of the handle's bar, the wall
    # or the axis (its closing axis is judged as well, except across a round cup's diameter)
    grasp_position_tolerance = 0.02

    def cup_for(self, seed: int) -> tuple[str, int]:
        """(the cup, the position index) of an episode seed (the module's docstring)."""
        seed = int(seed)
        if seed >= DEMO_SEED_LIMIT:
            return self.cups[seed % len(self.cups)], (seed // len(self.cups)) % len(self.placements)
        for cup, seeds in FEW_SHOT_DEMO_SEEDS.items():
            if seed in seeds:
                return cup, seed % len(self.placements)
        # the k-th demonstration of a training cup takes them in turn, so each gets a third
        k = seed - sum(s < seed for seeds in FEW_SHOT_DEMO_SEEDS.values() for s in seeds)
        return TRAINING_CUPS[k % len(TRAINING_CUPS)], seed % len(self.placements)

    def initial_state(self, seed: int, placement: int | None = None):
        cup, position = self.cup_for(seed)
        p = self.placements[position if placement is None else placement]
        p = Placement(p.name, p.xy, {cup: NOMINAL_YAW})
        return self.place(seed, p, {cup: p.xy["cup"]}, cup)

    def prompted_objects(self, prompt: str) -> tuple[str, ...]:
        return self.cups  # one cup stands on the table: whichever it is
