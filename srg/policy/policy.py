"""The diffusion policy: one class for every variant; the variant only switches inputs.

Interface (after LeRobot's policies):
- `forward(batch) -> (loss, info)`: batch holds observations (B, To, ...) and "action"
  (B, Tp, Da) in the environment's units; the policy normalises them itself.
- `predict_action_chunk(obs) -> (B, Ta, Da)`: the Ta actions to execute, unnormalised, from
  DDIM sampling with the scheduler's inference steps.
- `select_action(obs) -> (Da,)`: for a rollout; keeps the observation history (To frames) and
  a queue of actions, and runs the denoiser once every Ta steps.
- `reset()`: at the start of an episode.
- `freeze_for_inference(precision)`: before a rollout, once the weights are loaded (see there).
"""

from __future__ import annotations

import copy
from collections import deque
from dataclasses import asdict, dataclass, field

import torch
import torch.nn as nn

from srg.inference import FrozenGraphs
from srg.policy.diffusion import HeadConfig, TransformerDenoiser, make_scheduler
from srg.policy.encoder import STATE_DIM, ConvStream, EncoderConfig, ObservationEncoder
from srg.policy.normalizer import RangeNormalizer
from srg.policy.observations import ObservationAdapter
from srg.training_kit import untimed

INFERENCE_DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16}
OBS_KEYS = ("front_rgb", "wrist_rgb", "front_depth", "wrist_depth", "grasp_prompt", "state")


@dataclass(frozen=True)
class PolicyConfig:
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    head: HeadConfig = field(default_factory=HeadConfig)

    def to_dict(self) -> dict:
        return asdict(self)


class DiffusionPolicy(nn.Module):
    def __init__(self, cfg: PolicyConfig):
        super().__init__()
        if cfg.encoder.d_model != cfg.head.d_model:
            raise ValueError("encoder and head must share d_model")
        self.cfg = cfg
        self.encoder = ObservationEncoder(cfg.encoder)
        self.denoiser = TransformerDenoiser(cfg.head)
        self.scheduler = make_scheduler(cfg.head)
        self.action_norm = RangeNormalizer(cfg.head.action_dim)
        self.state_norm = RangeNormalizer(STATE_DIM)
        self._frozen: FrozenGraphs | None = None  # see freeze_for_inference
        # the task prompts of the training demos (id = index + 1; 0 is a prompt never seen),
        # saved in the checkpoint with the config so that inference needs nothing else
        self.prompts: tuple[str, ...] = ()
        # the precision it trained in (the preset's), saved beside them: inference follows it
        self.trained_precision = "fp32"
        self.reset()

    def adapter(self) -> ObservationAdapter:
        """What this policy reads from an observation, and how (srg/policy/observations.py)."""
        return ObservationAdapter.for_policy(self.cfg.encoder, self.prompts)

    # ---------------------------------------------------------------------------- training
    def _encode(self, obs: dict) -> torch.Tensor:
        obs = dict(obs)
        obs["state"] = self.state_norm.normalize(obs["state"])
        return self.encoder(obs, run=self._frozen.run if self._frozen is not None else None)

    def forward(self, batch: dict, generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict]:
        tokens = self._encode(batch)
        actions = self.action_norm.normalize(batch["action"])
        B = actions.shape[0]
        noise = torch.randn(actions.shape, generator=generator, device=actions.device)
        t = torch.randint(0, self.cfg.head.train_timesteps, (B,), generator=generator, device=actions.device)
        noisy = self.scheduler.add_noise(actions, noise, t)
        pred = self.denoiser(noisy, t, tokens)
        loss = torch.sqrt(nn.functional.mse_loss(pred, noise) + 1e-12)  # RMSE, as the paper
        return loss, {"loss": float(loss.detach())}

    # --------------------------------------------------------------------------- inference
    def freeze_for_inference(self, precision: str = "fp32") -> "DiffusionPolicy":
        """Sample with the denoiser and the encoder's convolutional streams traced into frozen
        TorchScript graphs (one per module and input shape, traced on first use). The denoiser
        runs 16 times a chunk on a batch of one, where PyTorch's per-operator Python dispatch,
        not arithmetic, is the cost, and its frozen graph cuts it with the same outputs
        (tested). `precision` is the one the policy trained in: "bf16" runs the streams'
        convolutions in bfloat16 (`ConvStream.for_inference`), as autocast ran them in
        training; the denoiser, whose 16 steps compound, stays float32. The graphs hold a copy
        of the weights as they are now, so call this after loading them; `train()` and
        `load_state_dict` drop them."""
        if precision not in INFERENCE_DTYPES:
            raise ValueError(f"precision must be one of {', '.join(INFERENCE_DTYPES)}, got {precision!r}")
        self.eval()
        self._frozen = FrozenGraphs(prepare=self._inference_copy)
        self._stream_dtype = INFERENCE_DTYPES[precision]
        return self

    def train(self, mode: bool = True):
        if mode:
            self._frozen = None
        return super().train(mode)

    def load_state_dict(self, *args, **kwargs):
        self._frozen = None
        return super().load_state_dict(*args, **kwargs)

    def _inference_copy(self, module: nn.Module) -> nn.Module:
        module = copy.deepcopy(module).eval()
        if isinstance(module, ConvStream):
            module.for_inference(self._stream_dtype)
        return module

    @torch.no_grad()
    def predict_action_chunk(self, obs: dict, generator: torch.Generator | None = None,
                             clock=untimed) -> torch.Tensor:
        """`clock` times the encoder and the denoising loop (`srg bench policy`)."""
        with clock("encoder"):
            tokens = self._encode(obs)
        B = tokens.shape[0]
        h = self.cfg.head
        with clock("denoiser"):
            # drawn on the CPU, where the rollout's generator lives: the same chunk on any device
            x = torch.randn((B, h.horizon, h.action_dim), generator=generator).to(tokens.device)
            self.scheduler.set_timesteps(h.inference_steps)
            timesteps = self.scheduler.timesteps
            # the shapes are fixed over the loop: one frozen graph serves every step
            denoise = self.denoiser if self._frozen is None else (
                lambda *inputs: self._frozen.run("denoiser", self.denoiser, *inputs))
            for t in timesteps:
                eps = denoise(x, t.expand(B).to(tokens.device), tokens)
                x = self.scheduler.step(eps, t, x, generator=generator).prev_sample
        actions = self.action_norm.unnormalize(x)
        # the chunk is aligned with the observation window: its first action belongs to the
        # oldest observed step, so execution starts at the current one (index To - 1)
        start = self.cfg.encoder.n_obs_steps - 1
        return actions[:, start:start + h.n_action_steps]

    def reset(self) -> None:
        self._obs: deque = deque(maxlen=self.cfg.encoder.n_obs_steps)
        self._actions: deque = deque()
        self.last_chunk: torch.Tensor | None = None  # (n_action_steps, Da), for recordings
        self.chunks_predicted = 0

    @torch.no_grad()
    def select_action(self, obs: dict, generator: torch.Generator | None = None) -> torch.Tensor:
        """obs: one timestep, each value (1, ...) (prompt_id (1,)); returns (Da,)."""
        self._obs.append(obs)
        while len(self._obs) < self._obs.maxlen:  # the first frame stands in for the missing history
            self._obs.appendleft(obs)
        if not self._actions:
            stacked = {k: torch.stack([o[k] for o in self._obs], dim=1) for k in obs if k != "prompt_id"}
            stacked["prompt_id"] = obs["prompt_id"]
            chunk = self.predict_action_chunk(stacked, generator)
            self.last_chunk = chunk[0]
            self.chunks_predicted += 1
            self._actions.extend(chunk[0])
        return self._actions.popleft()


def config_for_variant(variant, encoder: dict | None = None, head: dict | None = None) -> PolicyConfig:
    """The policy a variant asks for: what it reads (`Variant.reads`) switches the encoder's
    streams; sizes come from the preset (passed as keyword dicts)."""
    reads = variant.reads  # `depth_cameras` stays ("front",) where there is no depth stream, as it always has
    enc = EncoderConfig(**{**(encoder or {}), "use_rgb": reads.rgb, "use_depth": bool(reads.depth_stream),
                           "depth_cameras": reads.depth_stream or ("front",), "use_grasp_prompt": reads.grasp_prompt})
    hd = HeadConfig(**{**(head or {}), "d_model": enc.d_model})
    return PolicyConfig(encoder=enc, head=hd)
