"""The gymnasium environment: one task in one simulator, observed through the two cameras.

Observation (a Dict):
  front_rgb, wrist_rgb   (H, W, 3) uint8: what each camera integrates over its exposure window
                         [t − exposure, t] (sub-frame renders between physics chunks, averaged
                         in linear light: srg/shutter.py), through the camera sensor model at
                         `exposure_ms`; when `exposure_ms` is None, the window's noise-free
                         image at the nominal 100 ms (what the demonstrations record)
  front_depth, wrist_depth (H, W) float32 metres, the renderer's depth (the oracle provider)
  ee_pose                (7,) float32: TCP position (m) and quaternion (x, y, z, w), w >= 0
  gripper                (1,) float32: finger opening in metres
  task_prompt            the task's instruction text
Action (10 Hz): (8,) float32 = absolute TCP position (3), orientation quaternion xyzw (4,
normalised here), gripper command (>= 0.5 closes). The shared PoseController turns the pose
into joint targets; the backend's servos track them over the control period.
"""

from __future__ import annotations

import string
import time
from collections import defaultdict

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from srg.camera import expose_linear, linear_to_rgb8
from srg.exposures import NOMINAL_EXPOSURE_MS, check_exposure
from srg.geometry import make_transform, matrix_to_quat
from srg.shutter import Shutter
from srg.sim import make_backend
from srg.sim.base import Frame
from srg.sim.robot import (FINGER_MAX_SPEED, HAND_LINK, HOME_Q, MAX_FINGER_WIDTH, ROBOT_LINKS, PoseController,
                           panda_kinematics, top_down_quat)
from srg.tasks import TASKS

WORKSPACE_LOW = np.array([0.20, -0.45, 0.005], dtype=np.float32)
WORKSPACE_HIGH = np.array([0.85, 0.45, 0.60], dtype=np.float32)
INTERPOLATION_SEGMENTS = 5  # joint targets ramp over the control period in this many pieces
SHUTTER_TICK_STEPS = 5  # physics steps (10 ms) between the shutters' looks at the scene
SETTLE_STEPS = 100  # physics steps after placing the objects, so they rest on the table
DEFAULT_IMAGE_SIZE = (120, 160)  # (H, W): the cpu preset's


class SrgEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: str, sim: str, seed: int | None = None, exposure_ms: float | None = None,
                 image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE, record_segmentation: bool = False,
                 render_mode: str | None = None, render_profile: str = "harness", max_steps: int | None = None):
        self.task = TASKS.get(task)
        self.max_steps = int(max_steps or self.task.max_steps)  # control steps before the time limit
        self.task_name, self.sim_name = task, sim
        self.exposure_ms = None if exposure_ms is None else check_exposure(exposure_ms)
        self.image_size = tuple(int(v) for v in image_size)
        self.record_segmentation = record_segmentation
        self.render_mode = render_mode
        H, W = self.image_size
        self.scene = self.task.scene(W, H)
        self.backend = make_backend(sim, self.scene, render_profile=render_profile)
        ph = self.scene.physics
        self.control_dt = 1.0 / ph.control_hz
        self.controller = PoseController(self.control_dt)
        self._hand_T_tcp = panda_kinematics().hand_T_tcp
        # what moves in the images: the arm's links and the objects (srg/shutter.py)
        self._tracked = ROBOT_LINKS + tuple(o.name for o in self.scene.objects)
        self.shutters = {c.name: Shutter(self.backend, c.name) for c in self.scene.cameras}
        far = max(c.far for c in self.scene.cameras)
        self.observation_space = spaces.Dict({
            "front_rgb": spaces.Box(0, 255, (H, W, 3), np.uint8),
            "wrist_rgb": spaces.Box(0, 255, (H, W, 3), np.uint8),
            "front_depth": spaces.Box(0.0, far, (H, W), np.float32),
            "wrist_depth": spaces.Box(0.0, far, (H, W), np.float32),
            "ee_pose": spaces.Box(np.array([-2, -2, -2, -1, -1, -1, -1], np.float32),
                                  np.array([2, 2, 2, 1, 1, 1, 1], np.float32)),
            "gripper": spaces.Box(0.0, MAX_FINGER_WIDTH + 0.01, (1,), np.float32),
            "task_prompt": spaces.Text(max_length=256, charset=string.printable),
        })
        self.action_space = spaces.Box(
            low=np.concatenate([WORKSPACE_LOW, -np.ones(4), [0.0]]).astype(np.float32),
            high=np.concatenate([WORKSPACE_HIGH, np.ones(4), [1.0]]).astype(np.float32),
        )
        self._initial_seed = seed
        # wall seconds per part of a step (physics, render, sensor, control, checks), for `srg bench`
        self.timings: dict[str, float] = defaultdict(float)
        self.frames: dict[str, Frame] = {}
        self.episode_seed: int | None = None

    # ------------------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is None and self._initial_seed is not None and self.episode_seed is None:
            seed = self._initial_seed
        super().reset(seed=seed)
        options = options or {}
        if "exposure_ms" in options:  # a sweep reuses one env (one renderer) for every exposure
            self.exposure_ms = None if options["exposure_ms"] is None else check_exposure(options["exposure_ms"])
        # An explicit seed names the episode (trial i of a sweep passes the same seed to every
        # variant and exposure); otherwise episodes follow the env's own generator.
        self.episode_seed = int(seed) if seed is not None else int(self.np_random.integers(2 ** 31 - 1))
        self.initial_state = self.task.initial_state(self.episode_seed, options.get("placement"))
        self.prompt = self.task.prompt_for(self.initial_state)
        self.backend.reset(HOME_Q, MAX_FINGER_WIDTH, self.initial_state.object_poses)
        self.backend.step(SETTLE_STEPS)
        self.q_target = HOME_Q.copy()
        self.finger_target = MAX_FINGER_WIDTH
        self.quat_target = top_down_quat(-np.pi / 2)
        self.monitor = self.task.monitor(self.backend, self.initial_state)
        self.sensor_rng = np.random.default_rng(np.random.SeedSequence([self.episode_seed, 2]))
        self.steps = 0
        for shutter in self.shutters.values():
            shutter.reset()
        return self._observe(), self._info(None)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (8,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 8 finite numbers (xyz, quat xyzw, gripper), got {action!r}")
        pos = np.clip(a[:3], WORKSPACE_LOW, WORKSPACE_HIGH)
        n = np.linalg.norm(a[3:7])
        quat = a[3:7] / n if n > 1e-6 else self.quat_target  # a null quaternion keeps the orientation
        self.quat_target = quat
        closed = bool(a[7] >= 0.5)

        t0 = time.perf_counter()
        q_next = self.controller.joint_targets(pos, quat, self.q_target)
        max_dw = 2 * FINGER_MAX_SPEED * self.control_dt
        f_next = self.finger_target + np.clip((0.0 if closed else MAX_FINGER_WIDTH) - self.finger_target, -max_dw, max_dw)
        t1 = time.perf_counter()
        # The physics runs in chunks; between them each camera's shutter may take a sub-frame
        # of the exposure window ending at this step's observation (srg/shutter.py).
        window_ms = self.window_ms
        window_start = self.backend.sim_time + self.control_dt - window_ms / 1000.0
        chunks = self.scene.physics.substeps // INTERPOLATION_SEGMENTS // SHUTTER_TICK_STEPS
        subframe_seconds = 0.0
        for k in range(1, INTERPOLATION_SEGMENTS + 1):
            alpha = k / INTERPOLATION_SEGMENTS
            self.backend.set_joint_targets(self.q_target + alpha * (q_next - self.q_target),
                                           self.finger_target + alpha * (f_next - self.finger_target))
            for c in range(chunks):
                self.backend.step(SHUTTER_TICK_STEPS)
                now = self.backend.sim_time
                if (k < INTERPOLATION_SEGMENTS or c < chunks - 1) and now >= window_start - 1e-9:
                    ts = time.perf_counter()  # (the observation's own render ends the window)
                    points = self._tracked_points()
                    for shutter in self.shutters.values():
                        shutter.tick(now, window_start, window_ms, points)
                    subframe_seconds += time.perf_counter() - ts
        self.q_target, self.finger_target = q_next, f_next
        self.steps += 1
        t2 = time.perf_counter()
        end = self.monitor.update(closed)
        t3 = time.perf_counter()
        self.timings["control"] += t1 - t0
        self.timings["physics"] += t2 - t1 - subframe_seconds
        self.timings["subframes"] += subframe_seconds
        self.timings["checks"] += t3 - t2
        truncated = end is None and self.steps >= self.max_steps
        end_reason = end or ("time_limit" if truncated else None)
        return self._observe(), float(self.monitor.success), end is not None, truncated, self._info(end_reason)

    def render(self):
        if not self.frames:
            return None
        return np.concatenate([self.frames["front"].rgb, self.frames["wrist"].rgb], axis=1)

    def close(self):
        self.backend.close()

    # ------------------------------------------------------------------------------ helpers
    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        T = make_transform(*self.backend.body_pose(HAND_LINK)) @ self._hand_T_tcp
        return T[:3, 3], matrix_to_quat(T[:3, :3])

    def _tracked_points(self) -> np.ndarray:
        return np.array([self.backend.body_pose(name)[0] for name in self._tracked])

    @property
    def window_ms(self) -> float:
        """How long each camera integrates: the exposure, or the nominal one for raw frames."""
        return NOMINAL_EXPOSURE_MS if self.exposure_ms is None else self.exposure_ms

    def _observe(self) -> dict:
        b = self.backend
        t0 = time.perf_counter()
        front = b.render("front", depth=True, seg=self.record_segmentation)
        wrist = b.render("wrist", depth=True)
        t1 = time.perf_counter()
        self.frames = {"front": front, "wrist": wrist}
        images, points = {}, self._tracked_points()
        for name, frame in self.frames.items():
            linear = self.shutters[name].integrate(b.sim_time, frame.rgb, self.window_ms, points)
            images[name] = (linear_to_rgb8(linear) if self.exposure_ms is None
                            else expose_linear(linear, self.exposure_ms, self.sensor_rng))
        front_rgb, wrist_rgb = images["front"], images["wrist"]
        self.timings["render"] += t1 - t0
        self.timings["sensor"] += time.perf_counter() - t1
        pos, quat = self.tcp_pose()
        fingers = b.joint_positions()[7:]
        return {
            "front_rgb": front_rgb, "wrist_rgb": wrist_rgb,
            "front_depth": front.depth, "wrist_depth": wrist.depth,
            "ee_pose": np.concatenate([pos, quat]).astype(np.float32),
            "gripper": np.array([np.clip(fingers.sum(), 0.0, MAX_FINGER_WIDTH + 0.01)], dtype=np.float32),
            "task_prompt": self.prompt,
        }

    def _info(self, end_reason) -> dict:
        m = self.monitor
        return {
            "seed": self.episode_seed, "placement": self.initial_state.placement,
            "target": self.initial_state.target, "steps": self.steps,
            "end_reason": end_reason, "tsr": int(m.success), "grasp_attempts": m.grasp_attempts,
            "grasp_successes": m.grasp_successes, "grasp_failures": dict(m.grasp_failures),
            "air_closes": m.air_closes, "sim_seconds": self.backend.sim_time,
        }


def make_env(task: str, sim: str, seed: int | None = None, exposure_ms: float | None = None, **kwargs) -> SrgEnv:
    """`srg.make_env("pickbig", "mujoco", seed=0, exposure_ms=100)`: a gymnasium.Env."""
    return SrgEnv(task, sim, seed=seed, exposure_ms=exposure_ms, **kwargs)
