"""A task: the object that owns everything one experiment's world is.

It builds its scene (`scene`), sets it up from a seed (`initial_state`), says how its objects
are meant to be grasped (`grasps`, `classes`), what counts as success and as the intended grasp
(`success_condition`, `grasp_matches`), what the robot is told (`prompt_for`) and how the
privileged expert does it (`expert`). The defaults here are the pick tasks' behaviour: pick the
target with its annotated grasp, lift it `lift_height` and hold it while the other objects stay
down. A task module subclasses `Task`, overrides what differs and registers itself where it is
defined with `@register_task`; `srg.tasks` imports every module in this package (and those
named in `SRG_TASKS`), so adding a task is adding one module.

A task never imports a physics engine: it reads poses and contacts through the SimBackend
protocol, by body name.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from srg.geometry import yaw_quat
from srg.registry import Registry
from srg.sim.base import SimBackend
from srg.sim.scene import BoxObject, CompoundObject, SceneSpec, default_cameras
from srg.tasks.expert import ScriptedExpert
from srg.tasks.grasps import GraspAnnotation, WorldGrasp, world_grasp
from srg.tasks.monitor import EpisodeMonitor


@dataclass(frozen=True)
class Placement:
    """A named configuration: each object's nominal (x, y) on the table and yaw."""

    name: str
    xy: dict[str, tuple[float, float]]
    yaw: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class InitialState:
    seed: int
    placement: str
    object_poses: dict[str, tuple[np.ndarray, np.ndarray]]


class Task:
    """Base class of the tasks; the defaults are the pick tasks' behaviour (see the module)."""

    name: str
    display_name: str  # as in the paper's tables: PickBig, PickCup, PickGoods
    prompt: str
    objects: tuple[BoxObject | CompoundObject, ...]  # any shape both engines load alike
    target: str  # the object to pick
    grasps: dict[str, GraspAnnotation]
    placements: tuple[Placement, ...]
    jitter_xy: float = 0.015  # metres, uniform in [-j, j]
    jitter_yaw: float = np.radians(20)
    max_steps: int = 100  # 10 s at 10 Hz
    lift_height: float = 0.10  # TSR: the target at least this far above where it rested
    hold_steps: int = 3  # ... with the success condition met for this many consecutive control steps
    distractor_tolerance: float = 0.02  # other objects must stay within this of their rest height
    grasp_lift: float = 0.05  # a grasp attempt succeeds once the object is carried this high
    # The strategy, judged once the fingers have settled: the closing axis within this of the
    # annotated one. A box's two ways of being grasped from above are a quarter turn apart, so
    # 45 degrees tells them apart without asking the policy to imitate the annotation closely.
    grasp_axis_tolerance: float = np.radians(45)
    # ... and, where a task's strategies differ by where the fingers hold the object rather than
    # how (a mug's handle or its wall), the TCP within this of the annotated grasp point, in the
    # horizontal plane; None where the axis alone tells the strategies apart.
    grasp_position_tolerance: float | None = None
    slip_tolerance: float = 0.015  # the object may move this much in the hand during the lift
    workspace_radius: float = 1.5  # an object beyond this from the base (or below the table) is lost

    # ------------------------------------------------------------------------- the world
    def scene(self, width: int, height: int) -> SceneSpec:
        return SceneSpec(objects=self.objects, cameras=default_cameras(width, height))

    def object(self, name: str) -> BoxObject | CompoundObject:
        return next(o for o in self.objects if o.name == name)

    def initial_state(self, seed: int, placement: int | None = None) -> InitialState:
        """Seed -> placement (seed mod the number of placements, unless given) and jitter.
        The same seed gives the same scene in every simulator, variant and exposure."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7919]))
        p = self.placements[int(seed) % len(self.placements) if placement is None else placement]
        poses = {}
        for o in self.objects:
            x, y = np.asarray(p.xy[o.name]) + rng.uniform(-self.jitter_xy, self.jitter_xy, 2)
            yaw = p.yaw.get(o.name, 0.0) + rng.uniform(-self.jitter_yaw, self.jitter_yaw)
            poses[o.name] = (np.array([x, y, o.rest_height]), yaw_quat(yaw))
        return InitialState(seed=int(seed), placement=p.name, object_poses=poses)

    def prompt_for(self, state: InitialState) -> str:
        """The instruction of an episode (a task whose target varies names it here)."""
        return self.prompt

    # ---------------------------------------------------------------------------- grasps
    @property
    def classes(self) -> tuple[str, ...]:
        """Grasp-box classes: one per (object, strategy), the detector's label set."""
        return tuple(f"{name}/{g.strategy}" for name, g in self.grasps.items())

    def class_id(self, object_name: str) -> int:
        return self.classes.index(f"{object_name}/{self.grasps[object_name].strategy}")

    def grasp(self, backend: SimBackend, object_name: str | None = None) -> WorldGrasp:
        name = object_name or self.target
        return world_grasp(self.grasps[name], *backend.body_pose(name))

    # ---------------------------------------------------------------------------- checks
    def monitor(self, backend: SimBackend) -> EpisodeMonitor:
        return EpisodeMonitor(self, backend)

    def success_condition(self, monitor: EpisodeMonitor) -> bool:
        """This control step counts towards success: the target lifted `lift_height` and held
        between both fingers, every other object still down."""
        others_down = all(monitor.height_above_rest(o.name) < self.distractor_tolerance
                          for o in self.objects if o.name != self.target)
        lifted = monitor.height_above_rest(self.target) >= self.lift_height
        return lifted and monitor.held(self.target) and others_down

    def grasp_matches(self, backend: SimBackend, world_T_tcp: np.ndarray) -> bool:
        """The target, held with the fingers settled, is held with the task's strategy: the
        closing axis (the TCP's y) within `grasp_axis_tolerance` of the annotated one, and the
        TCP within `grasp_position_tolerance` of the annotated point where that is set."""
        g = self.grasp(backend)
        cos = abs(float(np.dot(world_T_tcp[:3, 1], g.closing_axis)))
        axis_ok = np.arccos(min(1.0, cos)) <= self.grasp_axis_tolerance
        tol = self.grasp_position_tolerance
        return bool(axis_ok and (tol is None or np.linalg.norm(world_T_tcp[:2, 3] - g.position[:2]) <= tol))

    # ---------------------------------------------------------------------------- expert
    def expert(self, rng: np.random.Generator, **kwargs) -> ScriptedExpert:
        """The privileged expert of one demonstration (`rng` draws its style)."""
        return ScriptedExpert(self, rng, **kwargs)


TASKS: Registry[Task] = Registry("task")


def register_task(cls: type[Task]) -> type[Task]:
    """Class decorator: register one instance of the task under its `name`."""
    TASKS.register(cls.name, cls())
    return cls
