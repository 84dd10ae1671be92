"""Presets (repro/presets/*.toml): the scale of a run, as typed, validated dataclasses.

`smoke` proves the pipeline in minutes, `cpu` is a real reproduction on a 2-core machine,
`paper` follows the paper's choices for GPUs. Sections are added as the harness grows; an
unknown section or key, or a value of the wrong type, is an error naming the file and key
(srg/config.py).

An ablation preset names the preset it changes, `extends = "cpu"`, and sets only the keys that
differ; its runs and results live under its own name, beside the preset it extends.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from srg.config import ConfigError, from_table, read_toml
from srg.layout import SOURCE_ROOT
from srg.registry import Registry

PRESET_DIR = SOURCE_ROOT / "repro" / "presets"


@dataclass(frozen=True)
class SimSection:
    image_height: int
    image_width: int


@dataclass(frozen=True)
class DataSection:
    demos_per_task: int


@dataclass(frozen=True)
class PerceptionSection:
    train_fraction: float  # of each demo set's episodes; the rest are held out for evaluation
    depth_steps: int
    depth_batch: int
    depth_width: int  # channels of the student's first stage
    grasp_steps: int
    grasp_batch: int
    grasp_width: int
    lr: float
    augment_prob: float  # share of each training batch that also goes through AugFusion
    eval_every: int  # evaluate every n-th step of the held-out episodes
    # "nominal": the demos' 100 ms frames and photometric augmentation; "exposure_sweep": the
    # first regime, through the sensor model at 8-190 ms (the test range): an ablation only
    training_images: str = "nominal"
    # "bf16" runs the models' forward passes under torch.autocast in bfloat16 (losses, weights,
    # optimiser and EMA stay float32), "auto" picks it where the device runs bfloat16 natively,
    # as [policy] precision does
    precision: str = "fp32"
    # Empty: a depth student and a detector per (simulator, task). A list of tasks: one of each
    # per simulator over all their demos (the detector's classes: every listed task's
    # strategies and items), which each of those tasks then reads.
    train_tasks: tuple[str, ...] = ()


@dataclass(frozen=True)
class PolicySection:
    image_height: int  # the encoder's input size; the cameras render at [sim] size and
    image_width: int  # perception runs there, the policy sees an area-averaged copy
    backbone: str  # srg.policy.encoder.BACKBONES: resnet18 | resnet34 | resnet10 (smoke)
    fpn_channels: int
    d_model: int
    encoder_layers: int  # the temporal transformer over the To observation steps
    head_layers: int
    n_heads: int
    batch: int
    steps: int  # training length is a fixed number of steps, as the paper trains for a fixed time
    lr: float
    warmup_steps: int
    ema_decay: float
    checkpoint_every: int
    # "bf16" runs the training forward pass under torch.autocast in bfloat16 (the weights, the
    # optimiser and the EMA stay float32): on CPUs with AMX/AVX-512 BF16 a step is ~1.7x faster,
    # on one without, emulated, many times slower. "auto" is bfloat16 where the device runs it
    # natively and float32 elsewhere, resolved once when a training starts and recorded in its
    # config (srg.device.resolve_precision). A rollout runs the encoder's convolutions in the
    # precision the policy trained in where the device runs it natively, else float32, and the
    # denoiser float32 (srg.device.inference_precision; results/checks/inference_precision).
    precision: str = "fp32"
    # the channels of the backbone's stages as a share of the ResNet's (64-512): 1.0, 0.5 or 0.25
    # (srg.policy.encoder.BACKBONE_WIDTHS); a narrower trunk buys more steps for the same time
    backbone_width: float = 1.0
    # Independent trainings of each variant (training seeds 0..N-1), each its own model and rows;
    # the report averages over them with the seed as the outer level of its intervals.
    train_seeds: int = 1
    # Models trained with another number of seeds than train_seeds: "task/variant" (one task's
    # model) or "variant" (every task's) -> seeds, e.g. {"pickbig/dp" = 3} to see how much a
    # training run's luck moves PickBig's DP without paying for three of every model.
    train_seeds_of: dict[str, int] = field(default_factory=dict)
    # Empty: one policy per (variant, task). A list of tasks: one policy per variant over all
    # their demonstrations in each simulator, told apart by the task prompt (as the paper's
    # policy is conditioned on one), which is then the model of each of those tasks.
    train_tasks: tuple[str, ...] = ()


@dataclass(frozen=True)
class EvalSection:
    trials: int  # episodes per (task, variant, exposure) cell
    workers: int  # spawn processes of the sweep, one simulator and renderer each
    # An episode's length in control steps: 0 for each task's own (`Task.max_steps`). The
    # smoke preset cuts its episodes short: its policies never finish a pick, and a shorter
    # episode proves the same pipeline.
    max_steps: int = 0


@dataclass(frozen=True)
class PipelineSection:
    # A stage whose log and progress have not changed for this long is reported as stalled
    # (every stage writes a progress line at least each episode or training step).
    stall_minutes: float = 30.0
    stage_hours: float = 0.0  # a stage running longer is stopped as failed; 0: no limit


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    sim: SimSection
    data: DataSection
    perception: PerceptionSection
    policy: PolicySection
    eval: EvalSection
    pipeline: PipelineSection = field(default_factory=PipelineSection)
    extends: str = ""  # the preset this one changes ("" for a preset of its own)

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.sim.image_height, self.sim.image_width)

    def training_tasks(self, task: str) -> tuple[str, ...]:
        """The tasks whose demonstrations train the policy that `task` is evaluated with."""
        return _served_by(self.name, "policy", self.policy.train_tasks, task)

    def perception_tasks(self, task: str) -> tuple[str, ...]:
        """The tasks whose demonstrations train the perception models `task` reads."""
        return _served_by(self.name, "perception", self.perception.train_tasks, task)

    def swept_seeds(self, task: str, variant: str) -> int:
        """How many trainings of `variant` are swept on `task` (seeds 0..n-1)."""
        seeds = self.policy.train_seeds_of
        return seeds.get(f"{task}/{variant}", seeds.get(variant, self.policy.train_seeds))



def _served_by(preset: str, section: str, shared: tuple[str, ...], task: str) -> tuple[str, ...]:
    if not shared:
        return (task,)
    if task not in shared:
        raise ConfigError(f"preset {preset!r} trains one {section} model over {', '.join(shared)}; {task!r} is not "
                          f"among them: add it to [{section}] train_tasks, or use a preset that trains per task")
    return shared


def _preset_table(path: Path, children: tuple[str, ...] = ()) -> dict:
    """The TOML table of `path` laid over the table of the preset it extends, section by section."""
    table = read_toml(path)
    parent = table.get("extends")
    if parent is None:
        return table
    if not isinstance(parent, str) or not parent:
        raise ConfigError(f"{path}: extends must name a preset, got {parent!r}")
    if parent == path.stem or parent in children:
        raise ConfigError(f"{path}: extends {parent!r} makes a cycle ({' -> '.join(children + (path.stem, parent))})")
    parent_path = path.parent / f"{parent}.toml"
    if not parent_path.exists():
        raise ConfigError(f"{path}: extends {parent!r}, but there is no {parent_path}")
    merged = _preset_table(parent_path, children + (path.stem,))
    for key, value in table.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


# the counts and sizes a preset sets that mean nothing below 1 (a step count of 0 would divide by
# zero, a batch of 0 train on nothing, an image of 0 pixels stop the renderer)
AT_LEAST_ONE = (("sim", "image_height"), ("sim", "image_width"), ("data", "demos_per_task"),
                ("perception", "depth_steps"), ("perception", "depth_batch"), ("perception", "depth_width"),
                ("perception", "grasp_steps"), ("perception", "grasp_batch"), ("perception", "grasp_width"),
                ("perception", "eval_every"), ("policy", "image_height"), ("policy", "image_width"),
                ("policy", "batch"), ("policy", "steps"), ("policy", "checkpoint_every"), ("policy", "d_model"),
                ("policy", "n_heads"), ("eval", "trials"), ("eval", "workers"))


def load_preset(path: Path) -> Preset:
    path = Path(path)
    from srg.device import PRECISIONS

    preset = from_table(Preset, _preset_table(path), str(path))
    for section in ("perception", "policy"):
        precision = getattr(preset, section).precision
        if precision not in PRECISIONS:
            raise ConfigError(f"{path}: [{section}] precision must be one of {', '.join(PRECISIONS)}, "
                              f"got {precision!r}")
    from srg.perception.train import TRAINING_IMAGES

    if preset.perception.training_images not in TRAINING_IMAGES:
        raise ConfigError(f"{path}: [perception] training_images must be one of {', '.join(TRAINING_IMAGES)}, "
                          f"got {preset.perception.training_images!r}")
    from srg.tasks import TASKS

    for section in ("perception", "policy"):
        shared = getattr(preset, section).train_tasks
        if any(t not in TASKS for t in shared) or len(set(shared)) != len(shared):
            raise ConfigError(f"{path}: [{section}] train_tasks must name registered tasks once each "
                              f"({', '.join(TASKS.names())}), got {list(shared)}")
    for section, key in AT_LEAST_ONE:
        value = getattr(getattr(preset, section), key)
        if value < 1:
            raise ConfigError(f"{path}: [{section}] {key} must be at least 1, got {value}")
    if not 0 < preset.perception.train_fraction < 1:
        raise ConfigError(f"{path}: [perception] train_fraction must be between 0 and 1 (the rest is held out), "
                          f"got {preset.perception.train_fraction}")
    if not preset.pipeline.stall_minutes > 0 or preset.pipeline.stage_hours < 0:
        raise ConfigError(f"{path}: [pipeline] stall_minutes must be positive and stage_hours 0 (no limit) or "
                          f"positive, got {preset.pipeline.stall_minutes} and {preset.pipeline.stage_hours}")
    if preset.eval.max_steps < 0:
        raise ConfigError(f"{path}: [eval] max_steps must be 0 (each task's own) or a number of control steps, "
                          f"got {preset.eval.max_steps}")
    from srg.policy.encoder import BACKBONE_WIDTHS, BACKBONES

    if preset.policy.backbone not in BACKBONES or preset.policy.backbone_width not in BACKBONE_WIDTHS:
        raise ConfigError(f"{path}: [policy] backbone must be one of {', '.join(BACKBONES)} and backbone_width one of "
                          f"{', '.join(map(str, BACKBONE_WIDTHS))}, got {preset.policy.backbone!r} at "
                          f"{preset.policy.backbone_width!r}")
    if preset.policy.train_seeds < 1:
        raise ConfigError(f"{path}: [policy] train_seeds must be at least 1, got {preset.policy.train_seeds}")
    from srg.variants import VARIANTS

    for key, seeds in preset.policy.train_seeds_of.items():
        task, _, variant = key.rpartition("/")
        if (task and task not in TASKS) or variant not in VARIANTS or seeds < 1:
            raise ConfigError(f"{path}: [policy] train_seeds_of takes \"task/variant\" or \"variant\" keys of "
                              f"registered tasks ({', '.join(TASKS.names())}) and variants "
                              f"({', '.join(VARIANTS.names())}) with at least 1 seed, got {key!r} = {seeds}")
    if preset.name != path.stem:
        raise ConfigError(f"{path}: name {preset.name!r} must match the file name {path.stem!r}")
    return preset


PRESETS: Registry[Preset] = Registry("preset")
for _p in sorted(PRESET_DIR.glob("*.toml")):
    PRESETS.register_lazy(_p.stem, lambda p=_p: load_preset(p))
