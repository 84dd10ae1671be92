"""The episode monitor: how an episode ends, and its grasp attempts, grasp successes and closes
on air, read from simulator state once per control step. What counts as success and as the intended grasp is
the task's to say (`Task.success_condition`, `Task.grasp_matches`); the monitor does the
bookkeeping that every task shares."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from srg.geometry import invert_transform, make_transform, quat_to_matrix
from srg.sim.base import SimBackend
from srg.sim.robot import FINGER_LINKS, HAND_LINK, panda_kinematics

# Every way an episode ends, in the order a reader asks: succeeded, ran out of time (set by the
# env), lifted an object the prompt did not ask for (where the task says that ends it), lost an
# object (knocked or thrown off the table), the physics diverged.
END_REASONS = ("success", "time_limit", "wrong_object", "object_lost", "sim_unstable")

# How a decided grasp attempt failed: the settled grasp was not the task's strategy, the object
# slipped in the hand during the lift, or the hold was lost before the lift completed. An attempt
# the episode ends on, or that the gripper lets go of by opening, is undecided, none of these.
GRASP_FAILURES = ("strategy", "slip", "dropped")


# How a closing of the gripper is read (control steps of 0.1 s; the fingers close 2 cm a step).
ATTEMPT_DISTANCE = 0.02  # a close with the TCP this near an object (its bounding box) is an attempt
SETTLED_WIDTH = 0.001  # the fingers have settled once their opening changes less than this a step
REGRASP_STEPS = 3  # a reopen this short, the object not leaving the fingers, continues the attempt


@dataclass
class _Close:
    """One closing of the gripper, from the command's open→closed edge to its reopening."""

    attempt: bool = False  # on or near an object; otherwise, once the fingers settle, a close on air
    settled_on_air: bool = False
    on: str | None = None  # the object it was made on (touched, else nearest)
    established: bool = False  # the target between both fingers
    judged: bool = False  # the grasp's strategy judged, once the fingers settled
    strategy_ok: bool = False
    hand_T_obj: np.ndarray | None = None  # the target in the hand when judged (for the slip)
    done: bool = False  # this attempt's outcome is decided
    reopened_at: int | None = None  # control step of a reopening that may still be a chatter
    reopen_hand_T_on: np.ndarray | None = None


class EpisodeMonitor:
    """Success, grasp attempts, grasp successes and closes on air of one episode, from
    simulator state.

    Success: the task's `success_condition` holds for `task.hold_steps` consecutive control
    steps. A grasp attempt is a closing of the gripper on or near an object: while the fingers
    close, a finger touches an object or the TCP is within ATTEMPT_DISTANCE of one. A close that
    touches nothing before the fingers settle is a close on air (`air_closes`), not an attempt.
    A reopening that recloses within REGRASP_STEPS with the object still where it was in the hand
    (the object never left the fingers) is the same attempt. An attempt succeeds when the target
    is held between both fingers, the grasp judged once the fingers have settled is the task's
    strategy (`task.grasp_matches`), and the object is then carried `grasp_lift` above its rest
    height without slipping in the hand by more than `slip_tolerance`. Losing the hold, slipping
    or a wrong strategy ends it as a failure.
    """

    def __init__(self, task, backend: SimBackend, state):
        self.task = task
        self.backend = backend
        self.target, self.present = state.target, state.present  # the parked objects take no part
        self.rest_z = {name: backend.body_pose(name)[0][2] for name in self.present}
        self.grasp_attempts = 0
        self.grasp_successes = 0
        self.grasp_failures = dict.fromkeys(GRASP_FAILURES, 0)
        self.air_closes = 0
        self.success = False
        self.end_reason: str | None = None
        self.steps = 0
        self._closed = False
        self._close: _Close | None = None
        self._width = self._finger_width()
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

    def tilt(self, name: str) -> float:
        """The angle (radians) between the object's z axis and the world's."""
        up = quat_to_matrix(self.backend.body_pose(name)[1])[2, 2]
        return float(np.arccos(np.clip(up, -1.0, 1.0)))

    def hand_transform(self) -> np.ndarray:
        return make_transform(*self.backend.body_pose(HAND_LINK))

    def tcp_transform(self) -> np.ndarray:
        return self.hand_transform() @ self._tcp_offset

    def in_hand(self, name: str) -> np.ndarray:
        """The object's pose in the hand frame."""
        return invert_transform(self.hand_transform()) @ make_transform(*self.backend.body_pose(name))

    def _finger_width(self) -> float:
        return float(self.backend.joint_positions()[7:].sum())

    def _object_near_fingers(self) -> str | None:
        """The object a finger touches, else the nearest one within ATTEMPT_DISTANCE of the TCP."""
        b = self.backend
        for name in self.present:
            if any(b.in_contact(f, name) for f in FINGER_LINKS):
                return name
        tcp = self.tcp_transform()[:3, 3]
        best, best_d = None, ATTEMPT_DISTANCE
        for name in self.present:
            p = (invert_transform(make_transform(*b.body_pose(name))) @ np.append(tcp, 1.0))[:3]
            lo, hi = self.task.object(name).bounds
            d = float(np.linalg.norm(p - np.clip(p, lo, hi)))
            if d <= best_d:
                best, best_d = name, d
        return best

    def update(self, gripper_closed: bool) -> str | None:
        """Call once per control step after the physics; returns the end reason, if any."""
        b, task = self.backend, self.task
        self.steps += 1
        positions = [b.body_pose(name)[0] for name in self.present]
        if not b.is_finite() or not all(np.all(np.isfinite(p)) for p in positions):
            self.end_reason = "sim_unstable"  # the physics diverged
            return self.end_reason
        if any(np.linalg.norm(p[:2]) > task.workspace_radius or p[2] < -0.5 for p in positions):
            # Off the table or out of reach: knocked or thrown off by the arm (a policy's failure,
            # seen in PyBullet rollouts), or flung by the contact solver; the state is still finite.
            self.end_reason = "object_lost"
            return self.end_reason

        width = self._finger_width()
        settled = abs(width - self._width) < SETTLED_WIDTH
        self._width = width
        if gripper_closed and not self._closed:
            self._on_close()
        elif not gripper_closed and self._closed:
            self._on_open()
        self._closed = gripper_closed
        c = self._close
        if gripper_closed and c is not None:
            if not c.attempt and not c.settled_on_air:
                c.on = self._object_near_fingers()
                if c.on is not None:
                    c.attempt = True
                    self.grasp_attempts += 1
                elif settled:
                    c.settled_on_air = True
                    self.air_closes += 1
            if c.attempt and not c.done:
                self._track(c, self.held(self.target), settled)
        if task.wrong_object_ends_episode and any(
                name != self.target and self.height_above_rest(name) >= task.grasp_lift and self.held(name)
                for name in self.present):
            self.end_reason = "wrong_object"
            return self.end_reason

        self._condition_steps = self._condition_steps + 1 if task.success_condition(self) else 0
        if self._condition_steps >= task.hold_steps:
            self.success = True
            self.end_reason = "success"
        return self.end_reason

    def _on_close(self) -> None:
        c = self._close
        if (c is not None and c.attempt and c.reopened_at is not None
                and self.steps - c.reopened_at <= REGRASP_STEPS
                and np.linalg.norm(self.in_hand(c.on)[:3, 3] - c.reopen_hand_T_on[:3, 3]) <= self.task.slip_tolerance):
            c.reopened_at, c.reopen_hand_T_on = None, None  # a chatter: the same attempt goes on
            c.established = c.judged = False  # the grasp is judged again once the fingers settle
            return
        self._close = _Close()

    def _on_open(self) -> None:
        c = self._close
        if c is None:
            return
        if not c.attempt:
            if not c.settled_on_air:
                self.air_closes += 1  # reopened before the fingers settled, having touched nothing
            self._close = None
            return
        c.reopened_at, c.reopen_hand_T_on = self.steps, self.in_hand(c.on)

    def _track(self, c: _Close, held: bool, settled: bool) -> None:
        task = self.task
        if not held:
            if c.established:
                c.done = True  # dropped, or never squared in the hand, before the lift completed
                self.grasp_failures["dropped"] += 1
            return
        c.established = True
        if not c.judged:
            if not settled:
                return
            c.judged = True
            c.strategy_ok = task.grasp_matches(self.backend, self.tcp_transform(), self.target)
            c.hand_T_obj = self.in_hand(self.target)
            if not c.strategy_ok:
                c.done = True
                self.grasp_failures["strategy"] += 1
            return
        slip = np.linalg.norm(self.in_hand(self.target)[:3, 3] - c.hand_T_obj[:3, 3])
        if slip > task.slip_tolerance:
            c.done = True
            self.grasp_failures["slip"] += 1
        elif self.height_above_rest(self.target) >= task.grasp_lift:
            c.done = True
            self.grasp_successes += 1
