"""The one adapter from what the robot observes to what the policy reads.

A demo window in training, a rollout step in evaluation and the benches all go through
`ObservationAdapter`: it picks the streams the policy's checkpoint says it reads (RGB of both
cameras, the depth stream's cameras, the 6-DoF grasp prompt), converts images and depth to the
encoder's layout and maps the task prompt to its vocabulary id.

Layout (leading dims are kept: (B, To) for a training window, (1,) for one rollout step):
  <camera>_rgb    (..., 3, H, W) float in [0, 1]   from (..., H, W, 3) uint8 or passed as float
  <camera>_depth  (..., 1, H, W) float metres      from (..., H, W) or passed as (..., 1, H, W)
  grasp_prompt    (..., 8) float                   (x, y, z, quaternion xyzw, width)
  state           (..., 8) float                   TCP pose (7) and finger opening (1)
  prompt_id       (B,) long                        0 for a prompt training never saw
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

CAMERAS = ("front", "wrist")


def rgb_tensor(frames) -> torch.Tensor:
    """(..., H, W, 3) uint8 -> (..., 3, H, W) float in [0, 1]; a float tensor is taken as is."""
    if isinstance(frames, torch.Tensor) and frames.is_floating_point():
        return frames
    x = torch.from_numpy(np.asarray(frames)) if not isinstance(frames, torch.Tensor) else frames
    return x.movedim(-1, -3).float().div_(255)


def depth_tensor(depth) -> torch.Tensor:
    """(..., H, W) metres -> (..., 1, H, W) float; a tensor with its channel is taken as is."""
    if isinstance(depth, torch.Tensor):
        return depth.float()
    return torch.from_numpy(np.asarray(depth)).unsqueeze(-3).float()


def state_tensor(ee_pose, gripper) -> torch.Tensor:
    return torch.from_numpy(np.concatenate([np.asarray(ee_pose), np.asarray(gripper)], -1)).float()


@dataclass(frozen=True)
class ObservationAdapter:
    prompts: tuple[str, ...]  # the task-prompt vocabulary of the training demos; id = index + 1
    rgb: bool = True
    depth_cameras: tuple[str, ...] = ()
    grasp_prompt: bool = False

    @classmethod
    def for_policy(cls, encoder_cfg, prompts: Sequence[str]) -> "ObservationAdapter":
        """The streams a trained policy reads, from its encoder config."""
        return cls(prompts=tuple(prompts), rgb=encoder_cfg.use_rgb,
                   depth_cameras=tuple(encoder_cfg.depth_cameras) if encoder_cfg.use_depth else (),
                   grasp_prompt=encoder_cfg.use_grasp_prompt)

    def prompt_id(self, prompt: str) -> int:
        return self.prompts.index(prompt) + 1 if prompt in self.prompts else 0

    def __call__(self, *, rgb: dict, ee_pose, gripper, prompt: str | Sequence[str], depth: dict | None = None,
                 grasp_prompt=None) -> dict:
        texts = [prompt] if isinstance(prompt, str) else list(prompt)
        obs = {"state": state_tensor(ee_pose, gripper),
               "prompt_id": torch.tensor([self.prompt_id(t) for t in texts], dtype=torch.long)}
        if self.rgb:
            obs.update({f"{c}_rgb": rgb_tensor(rgb[c]) for c in CAMERAS})
        for c in self.depth_cameras:
            obs[f"{c}_depth"] = depth_tensor(depth[c])
        if self.grasp_prompt:
            gp = grasp_prompt if isinstance(grasp_prompt, torch.Tensor) else torch.from_numpy(np.asarray(grasp_prompt))
            obs["grasp_prompt"] = gp.float()
        return obs
