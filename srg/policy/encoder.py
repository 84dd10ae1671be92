"""The observation encoder of the paper's method section.

Per camera a ResNet (torchvision, BatchNorm replaced by GroupNorm so that EMA weights behave)
with a Feature Pyramid Network over its four stages; each pyramid level is pooled twice, by
its average (what is in view) and by a spatial softmax (where it is: each channel's expected
image coordinates, as Diffusion Policy and robomimic pool their ResNets, because an average
alone discards the positions a grasp needs), and the levels concatenated, per camera, then
across cameras. When the variant uses them: a depth
stream (the depth map of each camera in `depth_cameras` through its own small convolutional
encoder) and the 6-DoF
grasp prompt (x, y, z, qx, qy, qz, qw, width) through an MLP. Always: the end-effector pose and
gripper state, and a learned embedding of the task prompt. Everything is concatenated and
linearly projected to one token per timestep; a small transformer self-attends over the To
timesteps.

Images and depth maps are first brought to the policy's input size (`image_size`) by area
averaging (`resize_to`), the one resize that both the training windows and a rollout use; the
perception models keep the camera's full resolution.

Shapes: images (B, To, 3, H, W) in [0, 1]; depth (B, To, 1, H, W) metres (only the cameras in
`depth_cameras` are read); grasp prompt and
state (B, To, 8); prompt ids (B,). Output: tokens (B, To, d_model).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision
from torchvision.ops import FeaturePyramidNetwork

CAMERAS = ("front", "wrist")
STATE_DIM = 8  # TCP position (3), quaternion (4), finger opening (1)
PROMPT_DIM = 8  # the 6-DoF grasp prompt as observed: position (3), quaternion xyzw (4), width (1)
PROMPT_FEATURES = 13  # what the encoder reads of it (`grasp_prompt_features`)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def grasp_prompt_features(prompt: torch.Tensor) -> torch.Tensor:
    """(..., 8) grasp prompts -> (..., 13) features in which physically identical grasps are
    identical inputs: position (3), the approach axis (3), the closing axis as the upper
    triangle of its outer product c cᵀ (6; the off-diagonal entries times √2, so its norm is
    the matrix's), width (1). A parallel gripper turned half a turn about its approach axis
    makes the same grasp, and its closing axis only changes sign, which c cᵀ does not see: the
    quaternion's jump where the box angle folds at ±90° is gone, the same in training and
    evaluation. A null prompt (zeros: nothing detected yet) stays all zeros."""
    pos, q, width = prompt[..., :3], prompt[..., 3:7], prompt[..., 7:8]
    norm = q.norm(dim=-1, keepdim=True)
    present = (norm > 1e-6).to(prompt.dtype)
    x, y, z, w = (q / norm.clamp_min(1e-6)).unbind(-1)
    closing = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], -1)  # R[:, 0]
    approach = torch.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)  # R[:, 2]
    cx, cy, cz = closing.unbind(-1)
    r2 = 2 ** 0.5
    outer = torch.stack([cx * cx, cy * cy, cz * cz, r2 * cx * cy, r2 * cx * cz, r2 * cy * cz], -1)
    return torch.cat([pos, approach * present, outer * present, width], -1)


@dataclass(frozen=True)
class EncoderConfig:
    backbone: str = "resnet18"  # a name of BACKBONES
    backbone_width: float = 1.0  # its stages' channels as a share of the ResNet's (BACKBONE_WIDTHS)
    fpn_channels: int = 64
    d_model: int = 256
    image_size: tuple[int, int] = (120, 160)  # (H, W) the encoder sees; inputs are resized to it
    n_obs_steps: int = 2  # To
    transformer_layers: int = 2
    n_heads: int = 4
    use_rgb: bool = True
    use_depth: bool = False
    # cameras whose depth maps the depth stream reads; variants choose (srg.variants.Inputs),
    # and the default keeps checkpoints saved before the choice existed loading as they trained
    depth_cameras: tuple[str, ...] = CAMERAS
    use_grasp_prompt: bool = False
    n_prompts: int = 16  # size of the task-prompt vocabulary (index 0: unknown prompt)
    weights: str | None = None  # torchvision weights name (e.g. "IMAGENET1K_V1") when a user has them


def resize_to(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """(N, C, H, W) -> (N, C, *size) by area averaging (exact box filter for integer factors);
    a no-op at the target size."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=tuple(size), mode="area")


def _group_norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(max(1, channels // 16), channels)


# The cameras' trunks: torchvision's ResNets, and for the smoke preset one with a single
# BasicBlock a stage (the same stages and widths, ~44% of resnet18's weights, no pretrained
# weights): its checkpoints are under half the size, and writing them is most of what a smoke
# training costs.
BACKBONES = ("resnet18", "resnet34", "resnet10")
BLOCKS = {"resnet10": (1, 1, 1, 1), "resnet18": (2, 2, 2, 2), "resnet34": (3, 4, 6, 3)}  # BasicBlocks a stage
STAGE_CHANNELS = (64, 128, 256, 512)
# A narrower trunk: every stage's channels times the width (0.25: 16-128), the same depth and
# strides. Its convolutions cost about width² of the full one's, so a preset can buy steps with
# cheaper images; no pretrained weights exist for it.
BACKBONE_WIDTHS = (1.0, 0.5, 0.25)


def stage_channels(width: float = 1.0) -> tuple[int, ...]:
    if width not in BACKBONE_WIDTHS:
        raise ValueError(f"backbone_width must be one of {', '.join(map(str, BACKBONE_WIDTHS))}, got {width!r}")
    return tuple(int(c * width) for c in STAGE_CHANNELS)


def resnet_backbone(name: str, weights: str | None = None, width: float = 1.0):
    """A GroupNorm ResNet of BACKBONES, its stages `width` of the ResNet's channels (with
    torchvision's `weights`, where it has them: at full width)."""
    if name not in BACKBONES:
        raise ValueError(f"backbone must be one of {', '.join(BACKBONES)}, got {name!r}")
    channels = stage_channels(width)
    if weights and (name == "resnet10" or width != 1.0):
        raise ValueError(f"{name} at width {width:g} has no pretrained weights; use resnet18 or resnet34 at width 1.0 "
                         "with them")
    if width != 1.0:
        return NarrowResNet(BLOCKS[name], channels)
    if name == "resnet10":
        from torchvision.models.resnet import BasicBlock, ResNet

        return ResNet(BasicBlock, list(BLOCKS[name]), norm_layer=_group_norm)
    return getattr(torchvision.models, name)(weights=weights, norm_layer=_group_norm)


class NarrowResNet(nn.Module):
    """torchvision's ResNet of BasicBlocks (its stem, its stages' strides, its initialisation) with
    the stages' channels given: the module names the encoder reads (conv1, bn1, relu, maxpool,
    layer1-4) are torchvision's."""

    def __init__(self, blocks: tuple[int, ...], channels: tuple[int, ...]):
        super().__init__()
        from torchvision.models.resnet import BasicBlock, conv1x1

        self.conv1 = nn.Conv2d(3, channels[0], kernel_size=7, stride=2, padding=3, bias=False)
        self.bn1 = _group_norm(channels[0])
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        inplanes = channels[0]
        for i, (n, planes) in enumerate(zip(blocks, channels)):
            stride = 1 if i == 0 else 2
            layers = []
            for j in range(n):
                down = None
                if j == 0 and (stride != 1 or inplanes != planes):
                    down = nn.Sequential(conv1x1(inplanes, planes, stride), _group_norm(planes))
                layers.append(BasicBlock(inplanes, planes, stride if j == 0 else 1, down, norm_layer=_group_norm))
                inplanes = planes
            setattr(self, f"layer{i + 1}", nn.Sequential(*layers))
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.GroupNorm):
                nn.init.constant_(m.weight, 1)
                nn.init.constant_(m.bias, 0)


class SpatialPool(nn.Module):
    """(N, C, h, w) -> (N, 3C): the channel averages and each channel's softmax-weighted mean
    (x, y) in [-1, 1], with a learned temperature."""

    def __init__(self):
        super().__init__()
        self.log_temperature = nn.Parameter(torch.zeros(()))

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        N, C, h, w = f.shape
        weights = torch.softmax(f.flatten(2) / self.log_temperature.exp(), dim=2).view(N, C, h, w)
        ys = torch.linspace(-1.0, 1.0, h, device=f.device, dtype=f.dtype)
        xs = torch.linspace(-1.0, 1.0, w, device=f.device, dtype=f.dtype)
        x = (weights.sum(dim=2) * xs).sum(dim=2)
        y = (weights.sum(dim=3) * ys).sum(dim=2)
        return torch.cat([f.mean(dim=(2, 3)), x, y], dim=1)


class ConvStream(nn.Module):
    """A convolutional stream of the encoder (a camera's RGB, a camera's depth). Its layers run
    in channels-last layout, oneDNN's faster one on this CPU for a training batch (DP's step ~18%
    faster, repro/probes/train_step_ab.py), the same arithmetic. For a rollout, `for_inference` sets
    the layout and dtype its frozen copy runs in (`DiffusionPolicy.freeze_for_inference`)."""

    memory_format = torch.channels_last  # of the activations
    conv_dtype = torch.float32  # of the convolutional layers' weights and activations

    def convolutions(self) -> list[nn.Module]:
        raise NotImplementedError

    def for_inference(self, dtype: torch.dtype) -> "ConvStream":
        """float32: the default layout, the faster one at a batch of one frame pair. bfloat16 (a
        policy trained under bf16 autocast): the convolutional layers cast to it, in channels-last,
        the layout of oneDNN's AMX kernels, the faster one in bfloat16 (`srg bench policy` times
        the chunk both ways). The input normalisation and the pools stay float32 either way (as
        autocast ran the pools' softmax in training)."""
        self.conv_dtype = dtype
        self.memory_format = torch.channels_last if dtype == torch.bfloat16 else torch.contiguous_format
        for m in self.convolutions():
            m.to(dtype=dtype, memory_format=self.memory_format)
        return self

    def conv_input(self, x: torch.Tensor) -> torch.Tensor:
        return x.to(dtype=self.conv_dtype, memory_format=self.memory_format)

    def pool_input(self, f: torch.Tensor) -> torch.Tensor:
        # a no-op in training (float32 layers, autocast or not)
        return f if self.conv_dtype == torch.float32 else f.float()


class CameraEncoder(ConvStream):
    """ResNet stages 1-4 -> FPN -> each level spatially pooled, concatenated: (N, 12 * fpn_channels)."""

    def __init__(self, cfg: EncoderConfig):
        super().__init__()
        resnet = resnet_backbone(cfg.backbone, cfg.weights, cfg.backbone_width)
        self.stem = nn.Sequential(resnet.conv1, resnet.bn1, resnet.relu, resnet.maxpool)
        self.stages = nn.ModuleList([resnet.layer1, resnet.layer2, resnet.layer3, resnet.layer4])
        self.fpn = FeaturePyramidNetwork(list(stage_channels(cfg.backbone_width)), cfg.fpn_channels)
        self.pools = nn.ModuleList([SpatialPool() for _ in range(4)])
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1))
        self.out_dim = 4 * 3 * cfg.fpn_channels

    def convolutions(self) -> list[nn.Module]:
        return [self.stem, self.stages, self.fpn]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.stem(self.conv_input((x - self.mean) / self.std))
        feats = OrderedDict()
        for i, stage in enumerate(self.stages):
            x = stage(x)
            feats[f"c{i + 2}"] = x
        return torch.cat([pool(self.pool_input(f)) for pool, f in zip(self.pools, self.fpn(feats).values())], dim=1)


class DepthEncoder(ConvStream):
    """Log-depth through a small strided CNN, spatially pooled: (N, 3 * channels)."""

    def __init__(self, channels: int = 64):
        super().__init__()
        layers, c = [], 1
        for cout in (16, 32, 64, channels):
            layers += [nn.Conv2d(c, cout, 3, 2, 1, bias=False), _group_norm(cout), nn.ReLU(inplace=True)]
            c = cout
        self.net = nn.Sequential(*layers)
        self.pool = SpatialPool()
        self.out_dim = 3 * channels

    def convolutions(self) -> list[nn.Module]:
        return [self.net]

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        return self.pool(self.pool_input(self.net(self.conv_input(torch.log(depth.clamp(0.05, 10.0))))))


class ObservationEncoder(nn.Module):
    def __init__(self, cfg: EncoderConfig):
        super().__init__()
        self.cfg = cfg
        dims = 0
        if cfg.use_rgb:
            self.rgb = nn.ModuleDict({c: CameraEncoder(cfg) for c in CAMERAS})
            dims += sum(m.out_dim for m in self.rgb.values())
        if cfg.use_depth:
            unknown = [c for c in cfg.depth_cameras if c not in CAMERAS]
            if unknown or not cfg.depth_cameras:
                raise ValueError(f"depth_cameras must be a non-empty subset of {CAMERAS}, got {cfg.depth_cameras!r}")
            self.depth = nn.ModuleDict({c: DepthEncoder() for c in cfg.depth_cameras})
            dims += sum(m.out_dim for m in self.depth.values())
        if cfg.use_grasp_prompt:
            self.grasp = nn.Sequential(nn.Linear(PROMPT_FEATURES, 64), nn.Mish(), nn.Linear(64, 64))
            dims += 64
        self.state = nn.Sequential(nn.Linear(STATE_DIM, 64), nn.Mish(), nn.Linear(64, 64))
        self.prompt = nn.Embedding(cfg.n_prompts, 32)
        dims += 64 + 32
        self.project = nn.Linear(dims, cfg.d_model)
        self.time = nn.Parameter(torch.zeros(1, cfg.n_obs_steps, cfg.d_model))
        layer = nn.TransformerEncoderLayer(cfg.d_model, cfg.n_heads, 4 * cfg.d_model, dropout=0.0,
                                           batch_first=True, norm_first=True)
        self.temporal = nn.TransformerEncoder(layer, cfg.transformer_layers, enable_nested_tensor=False)
        # the streams' layout (ConvStream); weights loaded later keep it (load_state_dict
        # copies into it)
        self.to(memory_format=torch.channels_last)

    def forward(self, obs: dict, run=None) -> torch.Tensor:
        """`run(name, module, x)` runs each convolutional stream (default: the module itself;
        inference passes frozen graphs of them)."""
        run = run or (lambda name, module, x: module(x))
        B, To = obs["state"].shape[:2]
        parts = []
        flat = lambda x: x.reshape(B * To, *x.shape[2:])
        image = lambda x: resize_to(flat(x), self.cfg.image_size)
        if self.cfg.use_rgb:
            parts += [run(f"rgb.{c}", self.rgb[c], image(obs[f"{c}_rgb"])) for c in CAMERAS]
        if self.cfg.use_depth:
            parts += [run(f"depth.{c}", self.depth[c], image(obs[f"{c}_depth"])) for c in self.cfg.depth_cameras]
        if self.cfg.use_grasp_prompt:
            parts.append(self.grasp(grasp_prompt_features(flat(obs["grasp_prompt"]))))
        parts.append(self.state(flat(obs["state"])))
        parts.append(self.prompt(obs["prompt_id"]).repeat_interleave(To, dim=0))
        tokens = self.project(torch.cat(parts, dim=1)).reshape(B, To, -1) + self.time[:, :To]
        return self.temporal(tokens)
