"""What every pick task shares: objects with grasp annotations, seeded placements, the success
and grasp-attempt checks read from simulator state, and the privileged scripted expert.

A task never imports a physics engine: it reads poses and contacts through the SimBackend
protocol, by body name. A task file (pickbig.py, ...) only declares its objects, placements,
prompt and tolerances.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from srg.geometry import invert_transform, make_transform, quat_to_matrix, wrap_angle, wrap_half_turn, yaw_quat
from srg.sim.base import SimBackend
from srg.sim.robot import FINGER_LINKS, HAND_LINK, panda_kinematics, top_down_quat
from srg.sim.scene import BoxObject, SceneSpec, default_cameras

# ------------------------------------------------------------------------------------ grasps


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


# -------------------------------------------------------------------------------- placement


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


# ------------------------------------------------------------------------------------- task


class Task:
    """Base class of the pick tasks; subclasses set the class attributes below."""

    name: str
    display_name: str  # as in the paper's tables: PickBig, PickCup, PickGoods
    prompt: str
    objects: tuple[BoxObject, ...]
    target: str  # the object to pick
    grasps: dict[str, GraspAnnotation]
    placements: tuple[Placement, ...]
    jitter_xy: float = 0.015  # metres, uniform in [-j, j]
    jitter_yaw: float = np.radians(20)
    max_steps: int = 100  # 10 s at 10 Hz
    lift_height: float = 0.10  # TSR: the target at least this far above where it rested
    hold_steps: int = 3  # ... held between the fingers for this many consecutive control steps
    distractor_tolerance: float = 0.02  # other objects must stay within this of their rest height
    grasp_lift: float = 0.05  # a grasp attempt succeeds once the object is carried this high
    grasp_position_tolerance: float = 0.02  # TCP within this (horizontally) of the intended grasp
    grasp_axis_tolerance: float = np.radians(20)  # closing axis within this of the intended one
    slip_tolerance: float = 0.015  # the object may move this much in the hand during the lift
    workspace_radius: float = 1.5  # an object beyond this from the base (or below the table) is lost

    @property
    def classes(self) -> tuple[str, ...]:
        """Grasp-box classes: one per (object, strategy), the detector's label set."""
        return tuple(f"{name}/{g.strategy}" for name, g in self.grasps.items())

    def class_id(self, object_name: str) -> int:
        return self.classes.index(f"{object_name}/{self.grasps[object_name].strategy}")

    def scene(self, width: int, height: int) -> SceneSpec:
        return SceneSpec(objects=self.objects, cameras=default_cameras(width, height))

    def object(self, name: str) -> BoxObject:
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
            poses[o.name] = (np.array([x, y, o.size[2] / 2]), yaw_quat(yaw))
        return InitialState(seed=int(seed), placement=p.name, object_poses=poses)

    def grasp(self, backend: SimBackend, object_name: str | None = None) -> WorldGrasp:
        name = object_name or self.target
        return world_grasp(self.grasps[name], *backend.body_pose(name))


# ----------------------------------------------------------------------------------- checks


@dataclass
class _Attempt:
    established: bool = False
    strategy_ok: bool = False
    hand_T_obj: np.ndarray | None = None
    done: bool = False


# Every way an episode ends, in the order a reader asks: succeeded, ran out of time (set by the
# env), lost an object (knocked or thrown off the table), the physics diverged.
END_REASONS = ("success", "time_limit", "object_lost", "sim_unstable")


class EpisodeMonitor:
    """Success, grasp attempts and grasp successes of one episode, from simulator state.

    An attempt starts each time the gripper command closes. It succeeds when the target is held
    between both fingers, the grasp matched the intended one (TCP position and closing axis
    within the task's tolerances) when the hold began, and the object is then carried
    `grasp_lift` above its rest height without slipping in the hand by more than
    `slip_tolerance`. Losing the hold, slipping or a wrong strategy ends it as a failure.
    """

    def __init__(self, task: Task, backend: SimBackend):
        self.task = task
        self.backend = backend
        self.rest_z = {o.name: backend.body_pose(o.name)[0][2] for o in task.objects}
        self.grasp_attempts = 0
        self.grasp_successes = 0
        self.success = False
        self.end_reason: str | None = None
        self._closed = False
        self._attempt: _Attempt | None = None
        self._held_steps = 0
        self._tcp_offset = panda_kinematics().hand_T_tcp

    def held(self, name: str) -> bool:
        return all(self.backend.in_contact(f, name) for f in FINGER_LINKS)

    def update(self, gripper_closed: bool) -> str | None:
        """Call once per control step after the physics; returns the end reason, if any."""
        b, task = self.backend, self.task
        positions = [b.body_pose(o.name)[0] for o in task.objects]
        if not b.is_finite() or not all(np.all(np.isfinite(p)) for p in positions):
            self.end_reason = "sim_unstable"  # the physics diverged
            return self.end_reason
        if any(np.linalg.norm(p[:2]) > task.workspace_radius or p[2] < -0.5 for p in positions):
            # Off the table or out of reach: knocked or thrown off by the arm (a policy's failure,
            # seen in PyBullet rollouts), or flung by the contact solver; the state is still finite.
            self.end_reason = "object_lost"
            return self.end_reason

        if gripper_closed and not self._closed:
            self.grasp_attempts += 1
            self._attempt = _Attempt()
        elif not gripper_closed:
            self._attempt = None
        self._closed = gripper_closed

        target_held = self.held(task.target)
        if self._attempt is not None and not self._attempt.done:
            self._track_attempt(self._attempt, target_held)

        target_z = b.body_pose(task.target)[0][2]
        others_down = all(b.body_pose(o.name)[0][2] - self.rest_z[o.name] < task.distractor_tolerance
                          for o in task.objects if o.name != task.target)
        lifted = target_z - self.rest_z[task.target] >= task.lift_height
        self._held_steps = self._held_steps + 1 if (lifted and target_held and others_down) else 0
        if self._held_steps >= task.hold_steps:
            self.success = True
            self.end_reason = "success"
        return self.end_reason

    def _track_attempt(self, a: _Attempt, held: bool) -> None:
        task, b = self.task, self.backend
        hand_T = make_transform(*b.body_pose(HAND_LINK))
        obj_T = make_transform(*b.body_pose(task.target))
        if not a.established:
            if held:
                a.established = True
                a.hand_T_obj = invert_transform(hand_T) @ obj_T
                tcp = hand_T @ self._tcp_offset
                g = task.grasp(b)
                pos_err = np.linalg.norm(tcp[:2, 3] - g.position[:2])
                cos = abs(float(np.dot(tcp[:3, 1], g.closing_axis)))
                a.strategy_ok = (pos_err <= task.grasp_position_tolerance
                                 and np.arccos(min(1.0, cos)) <= task.grasp_axis_tolerance)
            return
        if not held:
            a.done = True  # dropped before the lift completed
            return
        slip = np.linalg.norm((invert_transform(hand_T) @ obj_T)[:3, 3] - a.hand_T_obj[:3, 3])
        if slip > task.slip_tolerance or not a.strategy_ok:
            a.done = True
        elif obj_T[2, 3] - self.rest_z[task.target] >= task.grasp_lift:
            a.done = True
            self.grasp_successes += 1


# ----------------------------------------------------------------------------------- expert


@dataclass
class ExpertStyle:
    """The seeded variation of one demonstration: waypoints, speeds and timing."""

    approach_height: float
    pregrasp_height: float
    grasp_offset: np.ndarray  # (3,) metres, in the world frame, added to the intended grasp
    lift_height: float
    fast_speed: float  # m/s
    descend_speed: float
    lift_speed: float
    yaw_speed: float  # rad/s
    close_steps: int
    start_delay: int

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "ExpertStyle":
        return cls(
            approach_height=rng.uniform(0.10, 0.18), pregrasp_height=rng.uniform(0.03, 0.06),
            grasp_offset=np.array([*rng.uniform(-0.004, 0.004, 2), rng.uniform(-0.004, 0.004)]),
            lift_height=rng.uniform(0.16, 0.22), fast_speed=rng.uniform(0.22, 0.38),
            descend_speed=rng.uniform(0.08, 0.14), lift_speed=rng.uniform(0.12, 0.22),
            yaw_speed=rng.uniform(1.2, 2.0), close_steps=int(rng.integers(3, 6)),
            start_delay=int(rng.integers(0, 3)),
        )


class ScriptedExpert:
    """Privileged pick expert: approach -> pre-grasp -> descend -> close -> lift -> hold.

    It reads the target's pose (privileged) and plans the task's intended grasp. Each phase
    moves the commanded TCP toward a waypoint at the phase's speed and hands over to the next
    once the command has arrived and the measured TCP is within `arrive_tol`, or after a
    timeout, so it also copes with servo lag. Outputs the environment's action: position (3),
    quaternion xyzw (4), gripper (0 open, 1 closed).
    """

    arrive_tol = 0.01
    phase_timeout = 25

    def __init__(self, task: Task, rng: np.random.Generator, control_dt: float = 0.1,
                 object_name: str | None = None, yaw_offset: float = 0.0):
        self.task = task
        # Deliberately wrong demonstrations, for checking the metrics: another object, or the
        # intended object grasped about another axis.
        self.object_name = object_name or task.target
        self.yaw_offset = yaw_offset
        self.style = ExpertStyle.sample(rng)
        self.dt = control_dt
        self.kin = panda_kinematics()

    def reset(self, backend: SimBackend) -> None:
        T = self.kin.tcp_pose(backend.joint_positions()[:7])
        self.cmd_pos = T[:3, 3].copy()
        self.cmd_yaw = float(np.arctan2(T[1, 1], T[0, 1]))  # direction of the closing axis (TCP y)
        self.phase, self.phase_steps = "wait", 0
        self.lift_from = self.cmd_pos.copy()

    def _waypoint(self, backend: SimBackend):
        """(waypoint, speed, gripper, next phase) of the current phase, and the grasp yaw."""
        s = self.style
        g = self.task.grasp(backend, self.object_name)
        grasp_pos = g.position + s.grasp_offset
        # the grasp is symmetric under a half turn: take the yaw nearest the current one
        yaw = self.cmd_yaw + float(wrap_half_turn(g.yaw + self.yaw_offset - self.cmd_yaw))
        up = lambda h: np.array([0.0, 0.0, h])
        return {
            "wait": (self.cmd_pos, 0.0, 0.0, "approach"),
            "approach": (grasp_pos + up(s.approach_height), s.fast_speed, 0.0, "pregrasp"),
            "pregrasp": (grasp_pos + up(s.pregrasp_height), s.fast_speed, 0.0, "descend"),
            "descend": (grasp_pos, s.descend_speed, 0.0, "close"),
            "close": (self.cmd_pos, 0.0, 1.0, "lift"),
            "lift": (self.lift_from + up(s.lift_height), s.lift_speed, 1.0, "hold"),
            "hold": (self.cmd_pos, 0.0, 1.0, "hold"),
        }[self.phase], yaw

    def act(self, backend: SimBackend) -> np.ndarray:
        s = self.style
        (waypoint, speed, gripper, nxt), yaw = self._waypoint(backend)
        if self.phase in ("approach", "pregrasp", "descend"):  # orient on the way down only
            step = s.yaw_speed * self.dt
            self.cmd_yaw += float(np.clip(yaw - self.cmd_yaw, -step, step))
        delta = waypoint - self.cmd_pos
        dist = float(np.linalg.norm(delta))
        if speed > 0 and dist > 0:
            self.cmd_pos = self.cmd_pos + delta * min(1.0, speed * self.dt / dist)
        self.phase_steps += 1
        if self.phase == "wait":
            arrived = self.phase_steps > s.start_delay
        elif self.phase == "close":
            arrived = self.phase_steps >= s.close_steps
        else:
            tcp = self.kin.tcp_pose(backend.joint_positions()[:7])[:3, 3]
            arrived = (np.linalg.norm(self.cmd_pos - waypoint) < 1e-6
                       and np.linalg.norm(tcp - waypoint) < self.arrive_tol)
        if (arrived or self.phase_steps >= self.phase_timeout) and nxt != self.phase:
            if nxt == "lift":
                self.lift_from = self.cmd_pos.copy()
            self.phase, self.phase_steps = nxt, 0
        return np.concatenate([self.cmd_pos, top_down_quat(self.cmd_yaw), [gripper]]).astype(np.float32)

