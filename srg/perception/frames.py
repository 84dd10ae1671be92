"""Frames for perception training and evaluation, drawn from recorded demonstrations.

Each frame is one camera's raw render at the nominal exposure, its renderer depth, and (front
camera) the grasp boxes of every object. Episodes are split by index: the first
`train_fraction` of each demo set trains, the rest is held out for evaluation, so no evaluated
frame comes from an episode the model saw. Frames may come from several demo sets (the tasks a
simulator's perception models serve, `[perception] train_tasks`): their objects' classes are
then ids into one label set (`class_names`, the tasks' `Task.classes` in turn), and a set with
fewer objects is padded (NaN boxes, class -1).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from srg.data.demos import load_demos

CAMERAS = ("front", "wrist")


@dataclass
class FrameSet:
    rgb: np.ndarray  # (N, H, W, 3) uint8, raw renders at the nominal exposure
    depth: np.ndarray  # (N, H, W) float32 metres
    camera: np.ndarray  # (N,) int: index into CAMERAS
    boxes: np.ndarray  # (N, n_obj, 5) front-camera grasp boxes (NaN for wrist frames)
    visible: np.ndarray  # (N, n_obj)
    classes: np.ndarray  # (N, n_obj) each object's grasp class, an index into class_names (-1: padding)
    class_names: tuple[str, ...]  # the label set: "object/strategy" of every task the frames are of
    target: np.ndarray  # (N,) index of the frame's episode's target among the objects
    prompt: np.ndarray  # (N,) str: the frame's episode's instruction
    intrinsics: np.ndarray  # (2, 4): fx fy cx cy per camera
    front_extrinsics: np.ndarray  # (4, 4) world-from-front-camera
    episode: np.ndarray  # (N,) episode index within the demo set
    step: np.ndarray  # (N,) step index within the episode
    motion_px: np.ndarray  # (N, 2) image motion over one nominal exposure (wrist; zero for front)
    task: np.ndarray  # (N,) str: the frame's task, whose `prompted_classes` say what a detector is asked for

    def __len__(self) -> int:
        return len(self.rgb)

    def subset(self, idx) -> "FrameSet":
        idx = np.asarray(idx)
        return FrameSet(self.rgb[idx], self.depth[idx], self.camera[idx], self.boxes[idx], self.visible[idx],
                        self.classes[idx], self.class_names, self.target[idx], self.prompt[idx], self.intrinsics,
                        self.front_extrinsics, self.episode[idx], self.step[idx], self.motion_px[idx], self.task[idx])

    def target_boxes(self) -> np.ndarray:
        """(N, 5) each frame's box of its episode's target."""
        return self.boxes[np.arange(len(self)), self.target]

    def target_visible(self) -> np.ndarray:
        return self.visible[np.arange(len(self)), self.target]


def wrist_motion_px(ep: dict, steps: np.ndarray) -> np.ndarray:
    """The wrist camera's image motion at each step, from the recorded TCP poses: what the
    camera sensor model needs for its motion blur."""
    from srg.camera import image_motion_px
    from srg.geometry import invert_transform, make_transform
    from srg.sim.robot import panda_kinematics
    from srg.sim.scene import Intrinsics, default_cameras

    H, W = ep["wrist_rgb"].shape[1:3]
    wrist = default_cameras(W, H)[1]
    fx, fy, cx, cy = ep["intrinsics"][1]
    K = Intrinsics(fx, fy, cx, cy, W, H)
    tcp_T_cam = invert_transform(panda_kinematics().hand_T_tcp) @ wrist.mount_T_cam
    poses = [make_transform(p[:3], p[3:]) @ tcp_T_cam for p in ep["ee_pose"].astype(np.float64)]
    out = np.zeros((len(steps), 2), np.float32)
    for i, t in enumerate(steps):
        if t > 0:
            out[i] = image_motion_px(K, poses[t - 1], poses[t], float(np.median(ep["wrist_depth"][t])))
    return out


def load_frames(demo_dirs: Path | Sequence[Path], split: str, train_fraction: float = 0.8, cameras=CAMERAS,
                every: int = 1, class_names: Sequence[str] | None = None) -> FrameSet:
    """Frames of the `split` ("train" or "eval") episodes of each demo set, every `every`-th
    step; their classes index `class_names` (default: the classes of the sets' tasks, in turn)."""
    from srg.tasks import TASKS, class_names_of

    if split not in ("train", "eval"):
        raise ValueError(f"split must be 'train' or 'eval', got {split!r}")
    demo_dirs = [demo_dirs] if isinstance(demo_dirs, (str, Path)) else list(demo_dirs)
    sets = []
    for demo_dir in demo_dirs:
        demos = load_demos(demo_dir)
        if not demos.episodes:
            raise FileNotFoundError(f"no demonstrations under {demo_dir}; record them with `srg demos`")
        n_train = int(round(len(demos.episodes) * train_fraction))
        episodes = demos.episodes[:n_train] if split == "train" else demos.episodes[n_train:]
        if not episodes:
            raise ValueError(f"{demo_dir}: no {split} episodes with train_fraction={train_fraction}")
        sets.append((episodes, 0 if split == "train" else n_train))
    tasks = list(dict.fromkeys(episodes[0]["task"] for episodes, _ in sets))
    class_names = tuple(class_names) if class_names is not None else class_names_of(tasks)
    n_obj = max(len(episodes[0]["object_names"]) for episodes, _ in sets)
    parts = {k: [] for k in ("rgb", "depth", "camera", "boxes", "visible", "classes", "episode", "step", "motion_px",
                             "target", "prompt", "task")}
    first = sets[0][0][0]
    episode_offset = 0
    for episodes, first_index in sets:
        task = TASKS.get(episodes[0]["task"])
        missing = [c for c in task.classes if c not in class_names]
        if missing:
            raise ValueError(f"the label set {list(class_names)} lacks {task.name}'s classes {missing}")
        ids = np.array([class_names.index(task.classes[c]) for c in episodes[0]["grasp_classes"]])
        pad = n_obj - len(ids)
        for e_idx, ep in enumerate(episodes):
            steps = np.arange(0, len(ep["action"]), every)
            for cam in cameras:
                boxes = ep["grasp_boxes"][steps] if cam == "front" else np.full_like(ep["grasp_boxes"][steps], np.nan)
                vis = ep["grasp_visible"][steps] if cam == "front" else np.zeros_like(ep["grasp_visible"][steps])
                parts["rgb"].append(ep[f"{cam}_rgb"][steps])
                parts["depth"].append(ep[f"{cam}_depth"][steps])
                parts["camera"].append(np.full(len(steps), CAMERAS.index(cam)))
                parts["boxes"].append(np.pad(boxes, ((0, 0), (0, pad), (0, 0)), constant_values=np.nan))
                parts["visible"].append(np.pad(vis, ((0, 0), (0, pad))))
                parts["classes"].append(np.tile(np.pad(ids, (0, pad), constant_values=-1), (len(steps), 1)))
                parts["episode"].append(np.full(len(steps), episode_offset + first_index + e_idx))
                parts["step"].append(steps)
                parts["target"].append(np.full(len(steps), ep["object_names"].index(ep["target"])))
                parts["prompt"].append(np.full(len(steps), ep["prompt"]))
                parts["task"].append(np.full(len(steps), task.name))
                parts["motion_px"].append(wrist_motion_px(ep, steps) if cam == "wrist"
                                          else np.zeros((len(steps), 2), np.float32))
        episode_offset += 1_000_000  # episode ids stay apart between demo sets
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return FrameSet(
        rgb=cat["rgb"], depth=cat["depth"], camera=cat["camera"], boxes=cat["boxes"], visible=cat["visible"],
        classes=cat["classes"], class_names=class_names, target=cat["target"], prompt=cat["prompt"],
        intrinsics=first["intrinsics"], front_extrinsics=first["front_extrinsics"], episode=cat["episode"],
        step=cat["step"], motion_px=cat["motion_px"], task=cat["task"],
    )
