"""The episode monitor: how an episode ends, and its grasp attempts and successes, read from
simulator state once per control step. What counts as success and as the intended grasp is
the task's to say (`Task.success_condition`, `Task.grasp_matches`); the monitor does the
bookkeeping that every task shares."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from srg.geometry import invert_transform, make_transform
from srg.sim.base import SimBackend
from srg.sim.robot import FINGER_LINKS, HAND_LINK, panda_kinematics

# Every way an episode ends, in the order a reader asks: succeeded, ran out of time (set by the
# env), lost an object (knocked or thrown off the table), the physics diverged.
END_REASONS = ("success", "time_limit", "object_lost", "sim_unstable")


@dataclass
class _Attempt:
    established: bool = False
    strategy_ok: bool = False
    hand_T_obj: np.ndarray | None = None
    done: bool = False


class EpisodeMonitor:
    """Success, grasp attempts and grasp successes of one episode, from simulator state.

    Success: the task's `success_condition` holds for `task.hold_steps` consecutive control
    steps. An attempt starts each time the gripper command closes. It succeeds when the target
    is held between both fingers, the grasp was the intended one (`task.grasp_matches`) when
    the hold began, and the object is then carried `grasp_lift` above its rest height without
    slipping in the hand by more than `slip_tolerance`. Losing the hold, slipping or a wrong
    strategy ends it as a failure.
    """

    def __init__(self, task, backend: SimBackend):
        self.task = task
        self.backend = backend
        self.rest_z = {o.name: backend.body_pose(o.name)[0][2] for o in task.objects}
        self.grasp_attempts = 0
        self.grasp_successes = 0
        self.success = False
        self.end_reason: str | None = None
        self._closed = False
        self._attempt: _Attempt | None = None
        self._condition_steps = 0
        self._tcp_offset = panda_kinematics().hand_T_tcp
        # the grasp check and the task's success check both ask, once per control step
        self._held: dict[str, bool] = {}
        self._held_at: float | None = None

    def held(self, name: str) -> bool:
        if self._held_at != self.backend.sim_time:  # the physics moved on: ask the contacts again
            self._held, self._held_at = {}, self.backend.sim_time
        if name not in self._held:
            self._held[name] = all(self.backend.in_contact(f, name) for f in FINGER_LINKS)
        return self._held[name]

    def height_above_rest(self, name: str) -> float:
        return float(self.backend.body_pose(name)[0][2] - self.rest_z[name])

    def tcp_transform(self) -> np.ndarray:
        return make_transform(*self.backend.body_pose(HAND_LINK)) @ self._tcp_offset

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

        if self._attempt is not None and not self._attempt.done:
            self._track_attempt(self._attempt, self.held(task.target))

        self._condition_steps = self._condition_steps + 1 if task.success_condition(self) else 0
        if self._condition_steps >= task.hold_steps:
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
                a.strategy_ok = task.grasp_matches(b, hand_T @ self._tcp_offset)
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
