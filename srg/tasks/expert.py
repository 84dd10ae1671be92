"""The privileged scripted expert of the pick tasks: the demonstrations' source, and the
reference a task's checks are tested against."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from srg.geometry import wrap_half_turn
from srg.sim.base import SimBackend
from srg.sim.robot import panda_kinematics, top_down_quat

SNAP_STEPS = 6  # control steps of one snap of the gripper in the air (`air_snaps`)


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

    def __init__(self, task, rng: np.random.Generator, control_dt: float = 0.1,
                 object_name: str | None = None, yaw_offset: float = 0.0, grasp_shift=(0.0, 0.0),
                 air_snaps: int = 0, chatter: bool = False):
        self.task = task
        # Deliberate deviations, for checking the metrics against known answers: another object;
        # the intended object grasped about another axis, or off its annotated point (metres in
        # the object's frame, x and y); the gripper snapped shut and open in the air during the
        # approach; a reopen-and-reclose of the gripper on the object.
        self.object_name = object_name
        self.yaw_offset = yaw_offset
        self.grasp_shift = np.array([*grasp_shift, 0.0], dtype=float)
        self.air_snaps, self.chatter = int(air_snaps), bool(chatter)
        self.style = ExpertStyle.sample(rng)
        self.dt = control_dt
        self.kin = panda_kinematics()

    def reset(self, backend: SimBackend, target: str) -> None:
        """A new episode that asks for `target` (the object it grasps, unless `object_name` said
        another)."""
        self.grasped = self.object_name or target
        T = self.kin.tcp_pose(backend.joint_positions()[:7])
        self.cmd_pos = T[:3, 3].copy()
        self.cmd_yaw = float(np.arctan2(T[1, 1], T[0, 1]))  # direction of the closing axis (TCP y)
        self.phase, self.phase_steps = "wait", 0
        self.lift_from = self.cmd_pos.copy()

    def _waypoint(self, backend: SimBackend):
        """(waypoint, speed, gripper, next phase) of the current phase, and the grasp yaw."""
        s = self.style
        g = self.task.grasp(backend, self.grasped)
        grasp_pos = g.position + s.grasp_offset
        if self.grasp_shift.any():
            from srg.geometry import quat_to_matrix

            grasp_pos = grasp_pos + quat_to_matrix(backend.body_pose(self.grasped)[1]) @ self.grasp_shift
        # the grasp is symmetric under a half turn: take the yaw nearest the current one
        yaw = self.cmd_yaw + float(wrap_half_turn(g.yaw + self.yaw_offset - self.cmd_yaw))
        up = lambda h: np.array([0.0, 0.0, h])
        return {
            "wait": (self.cmd_pos, 0.0, 0.0, "approach"),
            "approach": (grasp_pos + up(s.approach_height), s.fast_speed, 0.0, "pregrasp"),
            "pregrasp": (grasp_pos + up(s.pregrasp_height), s.fast_speed, 0.0, "descend"),
            "descend": (grasp_pos, s.descend_speed, 0.0, "close"),
            "close": (self.cmd_pos, 0.0, 1.0, "lift"),  # a chatter reopens it for a step (`act`)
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
        snapping = self.phase == "approach" and self.phase_steps <= SNAP_STEPS * self.air_snaps
        if snapping:  # shut for two steps, open for four (time for the fingers to open again)
            gripper = 1.0 if (self.phase_steps - 1) % SNAP_STEPS < 2 else 0.0
        if self.phase == "close" and self.chatter and self.phase_steps == 3:
            gripper = 0.0
        if self.phase == "wait":
            arrived = self.phase_steps > s.start_delay
        elif self.phase == "close":
            arrived = self.phase_steps >= s.close_steps + (3 if self.chatter else 0)
        elif snapping:
            arrived = False
        else:
            tcp = self.kin.tcp_pose(backend.joint_positions()[:7])[:3, 3]
            arrived = (np.linalg.norm(self.cmd_pos - waypoint) < 1e-6
                       and np.linalg.norm(tcp - waypoint) < self.arrive_tol)
        if (arrived or self.phase_steps >= self.phase_timeout) and nxt != self.phase:
            if nxt == "lift":
                self.lift_from = self.cmd_pos.copy()
            self.phase, self.phase_steps = nxt, 0
        return np.concatenate([self.cmd_pos, top_down_quat(self.cmd_yaw), [gripper]]).astype(np.float32)

