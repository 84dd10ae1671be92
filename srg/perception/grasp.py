"""Grasp prompts: an oriented grasp box per frame, turned into the paper's 6-DoF grasp pose.

Boxes are (x, y, w, h, theta) in front-camera pixels (OpenCV, pixel centres at integers), theta
the image angle of the closing axis in [-pi/2, pi/2) (a grasp and its half turn are one grasp),
with a class id (object / strategy, `Task.classes`). Detectors:

- `learned`: a small centre-heatmap detector on RGB-D (CenterNet-style: a heatmap per class,
  and at each centre a sub-pixel offset, log size and (sin 2theta, cos 2theta)), trained by
  `srg perception train-grasp` on the demo labels at the nominal exposure with AugFusion
  (`srg/perception/train.py`: the exposures the sweep tests are never seen in training).
- `oracle`: the label itself, with optional seeded pixel noise and drop-out.
- `yolo_obb`: ultralytics YOLO11-OBB from a weights file, an optional extra.

`grasp_pose_from_box` is the paper's conversion (back-projection with the intrinsics and the
depth at the box centre, R = [x, y, z] with x = (cos theta, sin theta, 0) and z the optical
axis, the gripper width from the box width), then into the robot base frame.
`GraspPromptSmoother` optionally smooths the prompt over an episode with filterpy's Kalman
filter.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, Sequence

import numpy as np
import torch
import torch.nn as nn

from srg.geometry import matrix_to_quat, wrap_half_turn
from srg.inference import FrozenGraphs
from srg.perception.layers import channels_last, conv_block, unet_features

STRIDE = 4  # the learned detector's output grid, in input pixels
SCORE_THRESHOLD = 0.3


@dataclass
class Detection:
    boxes: np.ndarray  # (B, 5) x, y, w, h, theta; NaN where nothing was detected
    classes: np.ndarray  # (B,) int
    scores: np.ndarray  # (B,) in [0, 1]

    @property
    def detected(self) -> np.ndarray:
        return np.isfinite(self.boxes[:, 0]) & (self.scores >= SCORE_THRESHOLD)


class GraspDetector(Protocol):
    name: str

    def detect(self, rgb: torch.Tensor, depth: torch.Tensor | None, prompt_classes: Sequence[int] | None,
               labels: np.ndarray | None = None) -> Detection:
        """rgb (B, 3, H, W) in [0, 1]; depth (B, 1, H, W) metres or None; the best box of the
        classes the prompt asks for (`Task.prompted_classes`: one item's, or any cup's), or of
        any class for None. `labels` (B, n_obj, 6: box + class) feed the oracle only."""


# ------------------------------------------------------------------------------ 6-DoF pose


def sample_depth(depth_map: np.ndarray, x: float, y: float, window: int = 5) -> float:
    """Median depth in a window around (x, y): robust to the box centre falling on an edge or
    a noisy pixel, where a single pixel could read the table behind the object."""
    H, W = depth_map.shape
    u, v = int(round(x)), int(round(y))
    r = window // 2
    patch = depth_map[max(0, v - r):min(H, v + r + 1), max(0, u - r):min(W, u + r + 1)]
    patch = patch[np.isfinite(patch) & (patch > 0)]
    if patch.size == 0:
        raise ValueError(f"no valid depth around pixel ({x:.1f}, {y:.1f})")
    return float(np.median(patch))


def grasp_pose_from_box(box, depth_map: np.ndarray, intrinsics, world_T_cam: np.ndarray | None = None,
                        window: int = 5) -> np.ndarray:
    """The 6-DoF grasp prompt (x, y, z, qx, qy, qz, qw, width) of a grasp box: in the camera
    frame, or in the robot base frame when `world_T_cam` is given."""
    x, y, w, _h, theta = (float(v) for v in box)
    fx, fy, cx, cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    z = sample_depth(depth_map, x, y, window)
    p = np.array([(x - cx) * z / fx, (y - cy) * z / fy, z])
    if world_T_cam is not None:
        p = world_T_cam[:3, :3] @ p + world_T_cam[:3, 3]
    return np.concatenate([p, grasp_quaternion(theta, world_T_cam), [w * z / fx]])


def grasp_quaternion(theta: float, world_T_cam: np.ndarray | None = None) -> np.ndarray:
    """R = [x, y, z]: x the closing direction (cos theta, sin theta, 0) in the image plane, z
    the optical axis; theta folded to [-pi/2, pi/2) so that theta and theta + pi are one grasp.
    In the camera frame, or the base frame when `world_T_cam` is given."""
    theta = float(wrap_half_turn(theta))
    ax = np.array([np.cos(theta), np.sin(theta), 0.0])
    az = np.array([0.0, 0.0, 1.0])
    R = np.stack([ax, np.cross(az, ax), az], axis=1)
    if world_T_cam is not None:
        R = world_T_cam[:3, :3] @ R
    return matrix_to_quat(R)


# -------------------------------------------------------------------------------- smoothing


class GraspPromptSmoother:
    """Constant-velocity Kalman filter (filterpy) over the prompt's position, its in-plane
    angle and its width. The angle has period pi: each measurement is unwrapped to the branch
    nearest the prediction before the update, and the state is wrapped back afterwards, so a
    grasp turning through +-90 degrees does not make the filter swing through 180."""

    def __init__(self, dt: float = 0.1, position_accel: float = 0.3, angle_accel: float = 2.0,
                 width_accel: float = 0.05, position_noise: float = 0.006, angle_noise: float = 0.1,
                 width_noise: float = 0.004):
        """Accelerations (white noise, per second squared) say how fast the prompt may change
        course; noises are the measurement's standard deviations (m, rad, m)."""
        from filterpy.kalman import KalmanFilter

        n = 5  # x, y, z, theta, width; the state is those and their rates
        self.kf = KalmanFilter(dim_x=2 * n, dim_z=n)
        self.kf.F = np.block([[np.eye(n), dt * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
        self.kf.H = np.hstack([np.eye(n), np.zeros((n, n))])
        self.kf.R = np.diag([position_noise ** 2] * 3 + [angle_noise ** 2, width_noise ** 2])
        accel = np.array([position_accel] * 3 + [angle_accel, width_accel]) ** 2
        self.kf.Q = np.block([[np.diag(accel * dt ** 4 / 4), np.diag(accel * dt ** 3 / 2)],
                              [np.diag(accel * dt ** 3 / 2), np.diag(accel * dt ** 2)]])
        self._initial_P = np.diag([1.0] * n + [10.0] * n)
        self.reset()

    def reset(self) -> None:
        self.kf.x = np.zeros(10)
        self.kf.P = self._initial_P.copy()
        self.initialised = False

    def update(self, measurement: np.ndarray | None) -> np.ndarray | None:
        """(x, y, z, theta, width) or None when nothing was detected; returns the estimate."""
        if not self.initialised:
            if measurement is None:
                return None
            self.kf.x[:5] = measurement
            self.kf.x[3] = wrap_half_turn(measurement[3])
            self.initialised = True
            return self.kf.x[:5].copy()
        self.kf.predict()
        if measurement is not None:
            z = np.array(measurement, dtype=float)
            z[3] = self.kf.x[3] + wrap_half_turn(z[3] - self.kf.x[3])
            self.kf.update(z)
        self.kf.x[3] = wrap_half_turn(self.kf.x[3])
        return self.kf.x[:5].copy()


# ------------------------------------------------------------------------------- detectors


class OracleDetector:
    """The label of the prompted class, with optional pixel noise and drop-out (seeded)."""

    name = "oracle"

    def __init__(self, noise_px: float = 0.0, noise_deg: float = 0.0, dropout: float = 0.0, seed: int = 0):
        self.noise_px, self.noise_deg, self.dropout = noise_px, noise_deg, dropout
        self.rng = np.random.default_rng(seed)

    def detect(self, rgb, depth, prompt_classes, labels=None) -> Detection:
        if labels is None:
            raise ValueError("the oracle detector needs the labels (labels=...)")
        B = len(labels)
        boxes = np.full((B, 5), np.nan)
        classes = np.full(B, -1)
        scores = np.zeros(B)
        for i in range(B):
            rows = labels[i][np.isfinite(labels[i][:, 0])]  # objects off the table have no box
            if prompt_classes is not None:
                rows = rows[np.isin(rows[:, 5], list(prompt_classes))]
            if len(rows) == 0 or self.rng.random() < self.dropout:
                continue
            b = rows[0, :5].astype(float).copy()
            b[:2] += self.rng.normal(0, self.noise_px, 2) if self.noise_px else 0
            b[4] = wrap_half_turn(b[4] + (np.radians(self.rng.normal(0, self.noise_deg)) if self.noise_deg else 0))
            boxes[i], classes[i], scores[i] = b, int(rows[0, 5]), 1.0
        return Detection(boxes, classes, scores)


def detector_inputs(rgb: torch.Tensor, depth: torch.Tensor | None) -> torch.Tensor:
    B, _, H, W = rgb.shape
    d = torch.zeros(B, 1, H, W, dtype=rgb.dtype, device=rgb.device) if depth is None else torch.log(depth.clamp_min(0.05))
    yy, xx = torch.meshgrid(torch.linspace(-1, 1, H, device=rgb.device), torch.linspace(-1, 1, W, device=rgb.device),
                            indexing="ij")
    return torch.cat([rgb, d, torch.stack([xx, yy]).expand(B, 2, H, W).to(rgb.dtype)], 1)


class GraspNet(nn.Module):
    """Encoder to stride 16, decoder back to stride 4 with skips; per output cell a heatmap per
    class and the box regression (offset 2, log size 2, sin 2theta and cos 2theta)."""

    def __init__(self, n_classes: int, width: int = 16):
        super().__init__()
        c = [width, width * 2, width * 4, width * 6]
        self.enc = nn.ModuleList([conv_block(6, c[0], 2), conv_block(c[0], c[1], 2), conv_block(c[1], c[2], 2),
                                  conv_block(c[2], c[3], 2)])
        self.dec = nn.ModuleList([conv_block(c[3] + c[2], c[2]), conv_block(c[2] + c[1], c[1])])
        self.heat = nn.Conv2d(c[1], n_classes, 1)
        self.reg = nn.Conv2d(c[1], 6, 1)
        nn.init.constant_(self.heat.bias, -2.2)  # start from a low prior, as CenterNet does
        self.n_classes = n_classes
        channels_last(self)

    def forward(self, x):
        x = unet_features(self.enc, self.dec, x)  # stops at stride 4: two decoder stages
        return self.heat(x), self.reg(x)


def decode(heat: torch.Tensor, reg: torch.Tensor, prompt_classes: Sequence[int] | None) -> Detection:
    """The single best box per image (of the prompted classes when given)."""
    B, C, h, w = heat.shape
    prob = torch.sigmoid(heat)
    ids = torch.arange(C, device=heat.device) if prompt_classes is None else torch.as_tensor(
        list(prompt_classes), dtype=torch.long, device=heat.device)
    if prompt_classes is not None:
        prob = prob[:, ids]
    flat = prob.reshape(B, -1)
    score, idx = flat.max(1)
    cls = ids[idx // (h * w)]
    cell = idx % (h * w)
    gy, gx = (cell // w), (cell % w)
    r = reg.reshape(B, 6, -1).gather(2, cell.view(B, 1, 1).expand(B, 6, 1)).squeeze(2)
    cx = (gx.float() + r[:, 0]) * STRIDE + (STRIDE - 1) / 2
    cy = (gy.float() + r[:, 1]) * STRIDE + (STRIDE - 1) / 2
    bw, bh = torch.exp(r[:, 2]), torch.exp(r[:, 3])
    theta = 0.5 * torch.atan2(r[:, 4], r[:, 5])
    boxes = torch.stack([cx, cy, bw, bh, theta], 1).detach().cpu().numpy().astype(float)
    boxes[:, 4] = wrap_half_turn(boxes[:, 4])
    return Detection(boxes, cls.cpu().numpy(), score.detach().cpu().numpy())


def grasp_targets(boxes: np.ndarray, classes: np.ndarray, visible: np.ndarray, n_classes: int, h: int, w: int,
                  min_visible: float = 0.3):
    """CenterNet targets on the stride-4 grid for a batch of label sets (B, n_obj, 5) with their
    classes ((B, n_obj), or (n_obj,) for all; -1 for a padded slot)."""
    B = len(boxes)
    classes = np.broadcast_to(np.asarray(classes), boxes.shape[:2])
    heat = np.zeros((B, n_classes, h, w), np.float32)
    reg = np.zeros((B, 6, h, w), np.float32)
    mask = np.zeros((B, h, w), np.float32)
    yy, xx = np.mgrid[0:h, 0:w]
    for b in range(B):
        for o in range(boxes.shape[1]):
            c = int(classes[b, o])
            if c < 0 or not np.isfinite(boxes[b, o, 0]) or visible[b, o] < min_visible:
                continue
            x, y, bw, bh, th = boxes[b, o]
            gx, gy = (x - (STRIDE - 1) / 2) / STRIDE, (y - (STRIDE - 1) / 2) / STRIDE
            ix, iy = int(np.floor(gx)), int(np.floor(gy))
            if not (0 <= ix < w and 0 <= iy < h):
                continue
            sigma = max(0.7, 0.25 * max(bw, bh) / STRIDE)
            g = np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * sigma ** 2))
            heat[b, c] = np.maximum(heat[b, c], g)
            heat[b, c, iy, ix] = 1.0
            reg[b, :, iy, ix] = [gx - ix, gy - iy, np.log(max(bw, 0.5)), np.log(max(bh, 0.5)),
                                 np.sin(2 * th), np.cos(2 * th)]
            mask[b, iy, ix] = 1.0
    return torch.from_numpy(heat), torch.from_numpy(reg), torch.from_numpy(mask)


def detector_loss(heat_logits, reg, heat_t, reg_t, mask) -> torch.Tensor:
    """Penalty-reduced focal loss on the heatmaps (Law & Deng) and L1 on the box at centres."""
    p = torch.sigmoid(heat_logits).clamp(1e-4, 1 - 1e-4)
    pos = heat_t.eq(1).float()
    neg = 1 - pos
    pos_loss = (torch.log(p) * (1 - p) ** 2 * pos).sum()
    neg_loss = (torch.log(1 - p) * p ** 2 * (1 - heat_t) ** 4 * neg).sum()
    n = pos.sum().clamp_min(1)
    focal = -(pos_loss + neg_loss) / n
    m = mask.unsqueeze(1)
    weights = torch.tensor([1.0, 1.0, 0.5, 0.5, 1.0, 1.0], device=reg.device).view(1, 6, 1, 1)
    box = ((reg - reg_t).abs() * m * weights).sum() / n
    return focal + box


class LearnedDetector:
    name = "learned"

    def __init__(self, checkpoint: Path, device: str = "cpu"):
        from srg.training_kit import load_checkpoint

        state, cfg = load_checkpoint(checkpoint, "train-grasp", device)
        self.net = GraspNet(cfg["n_classes"], cfg["width"]).to(device).eval()
        # its label set, where it was trained over several tasks' classes (empty: one task's
        # own class ids, as detectors trained before the label set was recorded)
        self.class_names = tuple(cfg.get("class_names") or ())
        self.net.load_state_dict(state["ema"])
        self.device = device
        self.graphs = FrozenGraphs()  # at a frame or two, eager is mostly operator dispatch

    @torch.no_grad()
    def detect(self, rgb, depth, prompt_classes, labels=None) -> Detection:
        inputs = detector_inputs(rgb.to(self.device), None if depth is None else depth.to(self.device))
        heat, reg = self.graphs.run("detector", self.net, inputs)
        return decode(heat, reg, prompt_classes)


def prompted_ids(class_names: Sequence[str], task, prompt: str) -> tuple[int, ...]:
    """The class ids to ask a detector for, for what `prompt` asks of `task`: the task's own
    class ids when the detector has no label set of its own (empty `class_names`: the oracle, a
    detector of one task), else their places in its label set (one trained over several tasks)."""
    local = task.prompted_classes(prompt)
    if not class_names:
        return local
    wanted = [task.classes[c] for c in local]
    missing = [n for n in wanted if n not in class_names]
    if missing:
        raise ValueError(f"the grasp detector was not trained on {', '.join(missing)} ({task.name}); train it over "
                         f"that task's demos too")
    return tuple(class_names.index(n) for n in wanted)


# ------------------------------------------------------------------------------ YOLO11-OBB

YOLO_HINT = ("the yolo_obb detector needs ultralytics: pip install ultralytics. Offline use: set "
             "YOLO_OFFLINE=1 and `yolo settings sync=False`, and pass a local weights file (no hub downloads).")


def box_corners(box) -> np.ndarray:
    """(4, 2) corners of an oriented box, in pixels."""
    x, y, w, h, th = (float(v) for v in box)
    c, s = np.cos(th), np.sin(th)
    along, across = np.array([c, s]) * w / 2, np.array([-s, c]) * h / 2
    return np.array([[x, y] + along + across, [x, y] - along + across, [x, y] - along - across,
                     [x, y] + along - across])


def export_yolo_obb(frames, out_dir: Path, min_visible: float = 0.3) -> int:
    """Write front-camera frames and their boxes in ultralytics' OBB format (images/ and
    labels/ with `class x1 y1 x2 y2 x3 y3 x4 y4`, normalised), for training YOLO11-OBB."""
    import cv2

    out_dir = Path(out_dir)
    (out_dir / "images").mkdir(parents=True, exist_ok=True)
    (out_dir / "labels").mkdir(parents=True, exist_ok=True)
    H, W = frames.rgb.shape[1:3]
    n = 0
    for i in range(len(frames)):
        if frames.camera[i] != 0:
            continue
        name = f"e{int(frames.episode[i]):05d}_s{int(frames.step[i]):04d}"
        cv2.imwrite(str(out_dir / "images" / f"{name}.png"), frames.rgb[i][..., ::-1])
        lines = []
        for o in range(frames.boxes.shape[1]):
            if frames.visible[i, o] >= min_visible:
                corners = box_corners(frames.boxes[i, o]) / [W, H]
                lines.append(" ".join([str(int(frames.classes[i, o]))] + [f"{v:.6f}" for v in corners.reshape(-1)]))
        (out_dir / "labels" / f"{name}.txt").write_text("\n".join(lines) + ("\n" if lines else ""))
        n += 1
    return n


class YoloObbDetector:
    name = "yolo_obb"

    def __init__(self, weights: Path, device: str = "cpu"):
        try:
            from ultralytics import YOLO
        except ImportError as e:
            raise ImportError(YOLO_HINT) from e
        if not Path(weights).exists():
            raise FileNotFoundError(f"YOLO11-OBB weights {weights} not found. {YOLO_HINT}")
        self.model = YOLO(str(weights), task="obb")
        self.device = device

    def detect(self, rgb, depth, prompt_classes, labels=None) -> Detection:
        images = [(im.permute(1, 2, 0).cpu().numpy()[..., ::-1] * 255).astype(np.uint8) for im in rgb]
        B = len(images)
        boxes, classes, scores = np.full((B, 5), np.nan), np.full(B, -1), np.zeros(B)
        for i, r in enumerate(self.model.predict(images, device=self.device, verbose=False)):
            if r.obb is None or len(r.obb) == 0:
                continue
            xywhr = r.obb.xywhr.cpu().numpy()
            cls = r.obb.cls.cpu().numpy().astype(int)
            conf = r.obb.conf.cpu().numpy()
            keep = np.ones(len(cls), bool) if prompt_classes is None else np.isin(cls, list(prompt_classes))
            if keep.any():
                j = np.flatnonzero(keep)[np.argmax(conf[keep])]
                x, y, w, h, th = xywhr[j]
                boxes[i] = [x, y, w, h, wrap_half_turn(th)]
                classes[i], scores[i] = cls[j], conf[j]
        return Detection(boxes, classes, scores)
