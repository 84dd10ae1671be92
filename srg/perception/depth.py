"""Monocular depth: one `DepthEstimator` interface, three providers.

- `oracle`: the renderer's depth (what the paper's ViT-B teacher stands for when the policy's
  training data are preprocessed).
- `student`: a small U-Net that `srg perception train-depth` trains on the harness's own demos,
  from RGB under random camera exposures and AugFusion corruptions to the renderer's depth
  (standing for the ViT-S model the paper runs at evaluation, on the exposed image).
- `depth_anything_v2`: Hugging Face transformers' DepthAnythingForDepthEstimation with a metric
  checkpoint from a local folder or the cache (nothing is downloaded at run time).

All take RGB batches (B, 3, H, W) float in [0, 1] and return metric depth (B, 1, H, W).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol, Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F

from srg.inference import FrozenGraphs
from srg.perception.frames import CAMERAS
from srg.perception.layers import channels_last, conv_block, unet_features

MIN_DEPTH, MAX_DEPTH = 0.02, 8.0  # the student's output range, metres


class DepthEstimator(Protocol):
    name: str

    def estimate(self, rgb: torch.Tensor, cameras: Sequence[str], oracle: torch.Tensor | None = None) -> torch.Tensor:
        """rgb (B, 3, H, W) in [0, 1]; cameras: the camera of each image; -> (B, 1, H, W) metres."""


class OracleDepth:
    name = "oracle"

    def estimate(self, rgb, cameras, oracle=None):
        if oracle is None:
            raise ValueError("the oracle depth provider needs the renderer's depth (oracle=...)")
        return oracle


# ------------------------------------------------------------------------------- the student


def input_planes(rgb: torch.Tensor, cameras: Sequence[str]) -> torch.Tensor:
    """RGB plus a one-hot camera plane per camera and the normalised pixel coordinates: the
    cameras are fixed to the robot, so where a pixel is says much about how far it looks."""
    B, _, H, W = rgb.shape
    cam = torch.zeros(B, len(CAMERAS), H, W, device=rgb.device, dtype=rgb.dtype)
    for i, c in enumerate(cameras):
        cam[i, CAMERAS.index(c)] = 1.0
    yy, xx = torch.meshgrid(torch.linspace(-1, 1, H, device=rgb.device), torch.linspace(-1, 1, W, device=rgb.device),
                            indexing="ij")
    coords = torch.stack([xx, yy]).to(rgb.dtype).expand(B, 2, H, W)
    return torch.cat([rgb, cam, coords], dim=1)


class DepthStudentNet(nn.Module):
    """U-Net on RGB + camera + coordinate planes; predicts log-depth at half resolution and
    upsamples. GroupNorm, so it behaves the same at batch 1 and under EMA."""

    def __init__(self, width: int = 16):
        super().__init__()
        c = [width, width * 2, width * 4, width * 6, width * 8]
        self.enc = nn.ModuleList([conv_block(3 + len(CAMERAS) + 2, c[0], 2)] +
                                 [conv_block(c[i], c[i + 1], 2) for i in range(len(c) - 1)])
        self.dec = nn.ModuleList([conv_block(c[i + 1] + c[i], c[i]) for i in reversed(range(len(c) - 1))])
        self.head = nn.Conv2d(c[0], 1, 3, 1, 1)
        channels_last(self)

    def forward(self, planes: torch.Tensor) -> torch.Tensor:
        H, W = planes.shape[-2:]
        x = unet_features(self.enc, self.dec, planes)
        log_depth = F.interpolate(self.head(x), size=(H, W), mode="bilinear", align_corners=False)
        return log_depth.clamp(torch.log(torch.tensor(MIN_DEPTH)), torch.log(torch.tensor(MAX_DEPTH)))


def depth_loss(log_pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor,
               weight: torch.Tensor | None = None) -> torch.Tensor:
    """Scale-aware log-depth loss: L1 on log depth (absolute scale matters: the grasp prompt is
    metric), optionally weighted per pixel, plus the scale-invariant term of Eigen et al. for
    the shape."""
    d = (log_pred - torch.log(gt.clamp_min(MIN_DEPTH)))[valid]
    if d.numel() == 0:
        return log_pred.sum() * 0
    w = torch.ones_like(d) if weight is None else weight[valid]
    return (w * d.abs()).sum() / w.sum() + torch.sqrt((d ** 2).mean() - 0.85 * d.mean() ** 2 + 1e-8)


class StudentDepth:
    name = "student"

    def __init__(self, checkpoint: Path, device: str = "cpu"):
        from srg.training_kit import load_checkpoint

        state, config = load_checkpoint(checkpoint, "train-depth", device)
        self.net = DepthStudentNet(width=config["width"]).to(device).eval()
        self.net.load_state_dict(state["ema"] if "ema" in state else state["model"])
        self.device = device
        self.graphs = FrozenGraphs()  # at a frame or two, eager is mostly operator dispatch

    @torch.no_grad()
    def estimate(self, rgb, cameras, oracle=None):
        return torch.exp(self.graphs.run("student", self.net, input_planes(rgb.to(self.device), cameras)))


# ----------------------------------------------------------------------- Depth Anything V2

DEFAULT_DEPTH_ANYTHING = "depth-anything/Depth-Anything-V2-Metric-Indoor-Small-hf"
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class DepthAnythingV2:
    """transformers' DepthAnythingForDepthEstimation from a local folder or the Hugging Face
    cache (offline: `local_files_only`). Needs a metric checkpoint: relative-depth ones predict
    disparity up to an unknown scale, which a metric grasp prompt cannot use."""

    name = "depth_anything_v2"

    def __init__(self, model: str | Path = DEFAULT_DEPTH_ANYTHING, input_size: int = 518, device: str = "cpu"):
        try:
            from transformers import DepthAnythingForDepthEstimation
        except ImportError as e:
            raise ImportError("the depth_anything_v2 provider needs transformers: pip install 'srg[depth]'") from e
        model = str(model)
        is_folder = os.path.sep in model or model.startswith(".") or Path(model).exists()
        if is_folder and not Path(model).is_dir():
            raise FileNotFoundError(f"Depth Anything V2 weights folder {model} does not exist")
        try:
            self.net = DepthAnythingForDepthEstimation.from_pretrained(model, local_files_only=True).to(device).eval()
        except OSError as e:
            raise FileNotFoundError(
                f"Depth Anything V2 weights {model!r} are not in a local folder or the Hugging Face cache "
                f"({os.environ.get('HF_HOME', '~/.cache/huggingface')}); download them on a connected machine "
                f"(huggingface-cli download {DEFAULT_DEPTH_ANYTHING}) and pass the folder") from e
        if self.net.config.depth_estimation_type != "metric":
            raise ValueError(f"{model}: a relative-depth checkpoint; the grasp prompt needs a metric one "
                             f"(for example {DEFAULT_DEPTH_ANYTHING})")
        patch = self.net.config.patch_size
        self.input_size = max(patch, int(round(input_size / patch)) * patch)
        self.device = device
        self.mean = torch.tensor(IMAGENET_MEAN, device=device).view(1, 3, 1, 1)
        self.std = torch.tensor(IMAGENET_STD, device=device).view(1, 3, 1, 1)

    @torch.no_grad()
    def estimate(self, rgb, cameras, oracle=None):
        H, W = rgb.shape[-2:]
        # the model wants sides that are multiples of its patch: scale the short side to input_size
        scale = self.input_size / min(H, W)
        patch = self.net.config.patch_size
        size = (max(patch, int(round(H * scale / patch)) * patch), max(patch, int(round(W * scale / patch)) * patch))
        x = F.interpolate(rgb.to(self.device), size=size, mode="bicubic", align_corners=False).clamp(0, 1)
        depth = self.net(pixel_values=(x - self.mean) / self.std).predicted_depth.unsqueeze(1)
        return F.interpolate(depth, size=(H, W), mode="bilinear", align_corners=False).clamp_min(MIN_DEPTH)


# ------------------------------------------------------------------------------- metrics


def depth_metrics(pred: torch.Tensor, gt: torch.Tensor, max_depth: float) -> dict[str, float]:
    """AbsRel and delta < 1.25 over pixels with valid ground truth (nearer than max_depth)."""
    valid = (gt > MIN_DEPTH) & (gt < max_depth)
    p, g = pred[valid].double(), gt[valid].double()
    ratio = torch.maximum(p / g, g / p)
    return {"abs_rel": float(((p - g).abs() / g).mean()), "delta1": float((ratio < 1.25).double().mean()),
            "pixels": int(valid.sum())}
