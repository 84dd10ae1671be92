"""Training windows for the policy, from recorded demonstrations.

A sample at step t of an episode holds the To observations t-To+1..t (the first frame repeated
before the episode starts) and the Tp actions from t-To+1 on (the last action repeated after
the episode ends), as Diffusion Policy trains. Images are the raw renders at the nominal
exposure (the paper's demos were recorded at one exposure; the sensor model is not applied in
training). Depth comes from the variant's training provider (the teacher: the renderer's
depth); grasp prompts from its training source (the demos' labels, converted to 6-DoF with
the teacher depth), held over the frames where the target's box is hidden. Images and depth
are brought to the policy's input size once, at load, with the encoder's own resize.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from srg.data.demos import load_demos
from srg.perception.grasp import grasp_pose_from_box
from srg.policy.encoder import resize_to
from srg.policy.observations import ObservationAdapter
from srg.sim.scene import Intrinsics

MIN_VISIBLE = 0.5


def episode_prompts(ep: dict) -> np.ndarray:
    """(T, 8) 6-DoF prompts of the target from the labels, forward- then backward-filled."""
    H, W = ep["front_rgb"].shape[1:3]
    fx, fy, cx, cy = ep["intrinsics"][0]
    K = Intrinsics(fx, fy, cx, cy, W, H)
    target = ep["object_names"].index(ep["target"])
    T = len(ep["action"])
    out = np.full((T, 8), np.nan, np.float32)
    for t in range(T):
        if ep["grasp_visible"][t, target] >= MIN_VISIBLE:
            out[t] = grasp_pose_from_box(ep["grasp_boxes"][t, target], ep["front_depth"][t], K, ep["front_extrinsics"])
    valid = np.flatnonzero(np.isfinite(out[:, 0]))
    if len(valid) == 0:
        return np.zeros((T, 8), np.float32)
    for t in range(T):
        before = valid[valid <= t]
        out[t] = out[before[-1]] if len(before) else out[valid[0]]
    return out


def _resized(frames: np.ndarray, size: tuple[int, int] | None) -> np.ndarray:
    """(T, H, W, 3) uint8 or (T, H, W) float depth at `size`, as the encoder would resize them."""
    if size is None or tuple(frames.shape[1:3]) == tuple(size):
        return frames
    x = torch.from_numpy(frames).float()
    x = x.permute(0, 3, 1, 2) if x.ndim == 4 else x.unsqueeze(1)
    x = resize_to(x, size)
    if frames.dtype == np.uint8:
        return x.round_().clamp_(0, 255).byte().permute(0, 2, 3, 1).contiguous().numpy()
    return x[:, 0].numpy().astype(frames.dtype)


class DemoWindows:
    """Every (episode, step) window of one or more demo sets' training episodes (the first
    `train_fraction` of each), in memory; several sets (tasks) are told apart by their prompts."""

    def __init__(self, demo_dirs: Path | Sequence[Path], n_obs_steps: int, horizon: int, train_fraction: float = 1.0,
                 use_depth: bool = False, use_prompt: bool = False, image_size: tuple[int, int] | None = None):
        self.episodes = []
        for demo_dir in [demo_dirs] if isinstance(demo_dirs, (str, Path)) else demo_dirs:
            demos = load_demos(demo_dir)
            if not demos.episodes:
                raise FileNotFoundError(f"no demonstrations under {demo_dir}; record them with `srg demos`")
            n = max(1, int(round(len(demos.episodes) * train_fraction)))
            self.episodes += demos.episodes[:n]
        self.To, self.Tp = n_obs_steps, horizon
        self.use_depth, self.use_prompt = use_depth, use_prompt
        self.prompts = sorted({ep["prompt"] for ep in self.episodes})
        self.grasp_prompts = [episode_prompts(ep) for ep in self.episodes] if use_prompt else None
        # the prompts above are computed at full resolution; the encoder's inputs are resized
        self.images = [{k: _resized(ep[k], image_size) for k in ("front_rgb", "wrist_rgb")
                        + (("front_depth", "wrist_depth") if use_depth else ())} for ep in self.episodes]
        self.index = [(e, t) for e, ep in enumerate(self.episodes) for t in range(len(ep["action"]))]

    def __len__(self) -> int:
        return len(self.index)

    def all_actions(self) -> torch.Tensor:
        return torch.from_numpy(np.concatenate([ep["action"] for ep in self.episodes]))

    def all_states(self) -> torch.Tensor:
        return torch.from_numpy(np.concatenate([np.concatenate([ep["ee_pose"], ep["gripper"]], 1)
                                                for ep in self.episodes]))

    def batch(self, rows: np.ndarray, adapter: ObservationAdapter) -> dict:
        """The windows at `rows` as the policy reads them (`adapter`), with their "action"
        (B, Tp, Da)."""
        cams = ("front", "wrist")
        rgb, depth = {c: [] for c in cams}, {c: [] for c in adapter.depth_cameras}
        ee_pose, gripper, actions, prompts, grasp_prompts = [], [], [], [], []
        for r in rows:
            e, t = self.index[r]
            ep, images = self.episodes[e], self.images[e]
            T = len(ep["action"])
            obs_t = np.clip(np.arange(t - self.To + 1, t + 1), 0, T - 1)
            act_t = np.clip(np.arange(t - self.To + 1, t - self.To + 1 + self.Tp), 0, T - 1)
            for c in cams:
                rgb[c].append(images[f"{c}_rgb"][obs_t])
            for c in adapter.depth_cameras:
                depth[c].append(images[f"{c}_depth"][obs_t])
            ee_pose.append(ep["ee_pose"][obs_t])
            gripper.append(ep["gripper"][obs_t])
            actions.append(ep["action"][act_t])
            prompts.append(ep["prompt"])
            if adapter.grasp_prompt:
                grasp_prompts.append(self.grasp_prompts[e][obs_t])
        batch = adapter(rgb={c: np.stack(v) for c, v in rgb.items()}, ee_pose=np.stack(ee_pose),
                        gripper=np.stack(gripper), prompt=prompts,
                        depth={c: np.stack(v) for c, v in depth.items()},
                        grasp_prompt=np.stack(grasp_prompts) if adapter.grasp_prompt else None)
        batch["action"] = torch.from_numpy(np.stack(actions)).float()
        return batch
