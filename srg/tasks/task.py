"""A task: the object that owns everything one experiment's world is.

It builds its scene (`scene`), sets it up from a seed (`initial_state`: which objects stand on
the table, where, and which one is the episode's target), says how its objects are meant to be
grasped (`grasps`, `classes`), what counts as success and as the intended grasp
(`success_condition`, `grasp_matches`), what the robot is told (`prompt_for`) and which grasp
classes a prompt asks for (`prompted_classes`), and how the privileged expert does it
(`expert`). The defaults here are the pick tasks' behaviour: every object on the table, pick
the fixed target with its annotated grasp, lift it `lift_height` and hold it while the other
objects stay down. A task whose episodes use some of its objects (one cup of five) parks the
others off the table, out of every camera's view (`parked_pose`), since a simulator's scene is
built once and reused for every episode. A task module subclasses `Task`, overrides what
differs and registers itself where it is defined with `@register_task`; `srg.tasks` imports
every module in this package (and those named in `SRG_TASKS`), so adding a task is adding one
module.

A task never imports a physics engine: it reads poses and contacts through the SimBackend
protocol, by body name.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from srg.geometry import invert_transform, make_transform, yaw_quat
from srg.registry import Registry
from srg.sim.base import SimBackend
from srg.sim.scene import BoxObject, CompoundObject, SceneSpec, default_cameras
from srg.tasks.expert import ScriptedExpert
from srg.tasks.grasps import GraspAnnotation, WorldGrasp, turned_to_fit, world_grasp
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
    object_poses: dict[str, tuple[np.ndarray, np.ndarray]]  # every object's, the parked ones' too
    target: str  # the object this episode asks for
    present: tuple[str, ...]  # the objects on the table; the others are parked

    def __post_init__(self):
        if self.target not in self.present:
            raise ValueError(f"the target {self.target!r} is not on the table ({', '.join(self.present)})")


# Demonstrations are recorded from the seeds below this; the evaluation splits start at or above
# it (srg.eval.SPLIT_SEED_BASE). A task may draw its demonstrations' scenes differently from its
# evaluation's (a few-shot object seen in only a few demonstrations).
DEMO_SEED_LIMIT = 1_000_000

# Unused objects rest on the floor behind the front camera, a row of them 0.3 m apart: out of
# both cameras' view and of the arm's reach, and far from each other.
PARKING_X, PARKING_SPACING = 3.0, 0.3


def parked_pose(obj, index: int, floor_z: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([PARKING_X, PARKING_SPACING * index, floor_z + obj.rest_height]), yaw_quat(0.0)


class Task:
    """Base class of the tasks; the defaults are the pick tasks' behaviour (see the module)."""

    name: str
    display_name: str  # as in the paper's tables: PickBig, PickCup, PickGoods
    prompt: str
    objects: tuple[BoxObject | CompoundObject, ...]  # any shape both engines load alike
    target: str  # the object to pick (of a placement asked for by index; an episode's is its state's)
    few_shot: tuple[str, ...] = ()  # objects that training sees in only a few demonstrations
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
    # Where the prompt names one object among others (PickGoods), lifting another one is the
    # episode's end (`wrong_object`); elsewhere the policy may still put it down and go on.
    wrong_object_ends_episode: bool = False
    # A target held upright: its z axis within this of the world's (None: not checked).
    max_tilt: float | None = None

    # ------------------------------------------------------------------------- the world
    def scene(self, width: int, height: int) -> SceneSpec:
        return SceneSpec(objects=self.objects, cameras=default_cameras(width, height))

    def object(self, name: str) -> BoxObject | CompoundObject:
        return next(o for o in self.objects if o.name == name)

    def initial_state(self, seed: int, placement: int | None = None) -> InitialState:
        """Seed -> placement (seed mod the number of placements, unless given) and jitter.
        The same seed gives the same scene in every simulator, variant and exposure."""
        p = self.placements[int(seed) % len(self.placements) if placement is None else placement]
        return self.place(seed, p, {o.name: p.xy[o.name] for o in self.objects}, self.target)

    def place(self, seed: int, placement: Placement, xy: dict[str, tuple[float, float]], target: str) -> InitialState:
        """The state of `seed` with the objects in `xy` on the table at their nominal spots
        (jittered, yawed as the placement says, from the seed's own stream) and every other
        object parked."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7919]))
        poses = {}
        for o in self.objects:
            if o.name in xy:
                x, y = np.asarray(xy[o.name]) + rng.uniform(-self.jitter_xy, self.jitter_xy, 2)
                yaw = placement.yaw.get(o.name, 0.0) + rng.uniform(-self.jitter_yaw, self.jitter_yaw)
                poses[o.name] = (np.array([x, y, o.rest_height]), yaw_quat(yaw))
        floor_z = SceneSpec.floor_z  # the scene's default floor, where parked objects rest
        parked = [o for o in self.objects if o.name not in xy]
        poses.update({o.name: parked_pose(o, i, floor_z) for i, o in enumerate(parked)})
        present = tuple(o.name for o in self.objects if o.name in xy)
        return InitialState(seed=int(seed), placement=placement.name, object_poses=poses, target=target,
                            present=present)

    def prompt_for(self, state: InitialState) -> str:
        """The instruction of an episode (a task whose target varies names it here)."""
        return self.prompt

    def prompted_objects(self, prompt: str) -> tuple[str, ...]:
        """The objects an episode with this prompt may ask for: where the detector looks for the
        grasp. The fixed target here; a task whose prompt names an item says which."""
        return (self.target,)

    # ---------------------------------------------------------------------------- grasps
    @property
    def classes(self) -> tuple[str, ...]:
        """Grasp-box classes: one per (object, strategy), the detector's label set."""
        return tuple(f"{name}/{g.strategy}" for name, g in self.grasps.items())

    def class_id(self, object_name: str) -> int:
        return self.classes.index(f"{object_name}/{self.grasps[object_name].strategy}")

    def prompted_classes(self, prompt: str) -> tuple[int, ...]:
        """The grasp classes the detector may return for this prompt (`prompted_objects`)."""
        return tuple(dict.fromkeys(self.class_id(name) for name in self.prompted_objects(prompt)))

    def grasp(self, backend: SimBackend, object_name: str) -> WorldGrasp:
        return world_grasp(self.grasps[object_name], *backend.body_pose(object_name))

    # ---------------------------------------------------------------------------- checks
    def monitor(self, backend: SimBackend, state: InitialState) -> EpisodeMonitor:
        return EpisodeMonitor(self, backend, state)

    def success_condition(self, monitor: EpisodeMonitor) -> bool:
        """This control step counts towards success: the target lifted `lift_height` and held
        between both fingers (upright, where `max_tilt` says so), every other object still down."""
        target = monitor.target
        others_down = all(monitor.height_above_rest(name) < self.distractor_tolerance
                          for name in monitor.present if name != target)
        lifted = monitor.height_above_rest(target) >= self.lift_height
        upright = self.max_tilt is None or monitor.tilt(target) < self.max_tilt
        return lifted and upright and monitor.held(target) and others_down

    def grasp_matches(self, backend: SimBackend, world_T_tcp: np.ndarray, target: str) -> bool:
        """The target, held with the fingers settled, is held with the task's strategy: the
        closing axis (the TCP's y) within `grasp_axis_tolerance` of the annotated one, and the
        TCP within `grasp_position_tolerance` of the annotated point where that is set, and at the
        annotated height where the annotation says how closely (`height_tolerance`). A round
        object's grasp is judged at the turn about its axis that fits best (`turned_to_fit`)."""
        pos, quat = backend.body_pose(target)
        world_T_obj = make_transform(pos, quat)
        annotation = turned_to_fit(self.grasps[target], invert_transform(world_T_obj) @ world_T_tcp)
        g = world_grasp(annotation, pos, quat)
        cos = abs(float(np.dot(world_T_tcp[:3, 1], g.closing_axis)))
        axis_ok = np.arccos(min(1.0, cos)) <= self.grasp_axis_tolerance
        tol, dz = self.grasp_position_tolerance, annotation.height_tolerance
        return bool(axis_ok and (tol is None or np.linalg.norm(world_T_tcp[:2, 3] - g.position[:2]) <= tol)
                    and (dz is None or abs(world_T_tcp[2, 3] - g.position[2]) <= dz))

    # ---------------------------------------------------------------------------- expert
    def expert(self, rng: np.random.Generator, **kwargs) -> ScriptedExpert:
        """The privileged expert of one demonstration (`rng` draws its style)."""
        return ScriptedExpert(self, rng, **kwargs)


TASKS: Registry[Task] = Registry("task")


def register_task(cls: type[Task]) -> type[Task]:
    """Class decorator: register one instance of the task under its `name`."""
    TASKS.register(cls.name, cls())
    return cls
