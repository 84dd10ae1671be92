"""Ablation variants: one TOML file per variant in ablations/, found without code changes.

A variant says which inputs the policy sees, which augmentation its training batches get,
which depth provider preprocesses its training data and which runs at evaluation, and which
grasp prompt source it uses at training and evaluation. A file may name one parent with
`extends = "dp"` and then changes fields, nothing more: tables are merged key by key over the
parent's. Unknown keys, wrong types and unknown provider names are errors naming the file, the
key and the valid choices.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from srg.config import ConfigError, from_table, read_toml
from srg.layout import SOURCE_ROOT
from srg.registry import Registry

ABLATIONS_DIR = SOURCE_ROOT / "ablations"


@dataclass(frozen=True)
class Inputs:
    rgb: bool = True
    depth: bool = False
    # The depth stream reads the front camera only unless this is set: a policy given the wrist
    # camera's depth can use it as a clock (the hand's height says which phase of the grasp comes
    # next) instead of locating the object (results/checks/policy_probes/README.md).
    wrist_depth: bool = False
    grasp_prompt: bool = False


@dataclass(frozen=True)
class Augmentation:
    name: str = "none"  # srg.perception.AUGMENTATIONS
    # Share of training windows augmented; the rest stay at the nominal exposure the demos were
    # recorded at, so the policy still sees the images it meets at 100 ms.
    prob: float = 0.5


# As in the paper, a policy trains on the teacher's depth (the renderer's, standing in for its
# ViT-B) and on the grasp prompts of the demos' annotated boxes; what a variant chooses is the
# provider that runs on the exposed image at evaluation.
@dataclass(frozen=True)
class DepthChoice:
    eval: str = "student"  # the paper's ViT-S, distilled from the teacher (srg/perception/depth.py)


@dataclass(frozen=True)
class GraspChoice:
    eval: str = "learned"  # the detector run on the exposed image at evaluation
    smooth: bool = False  # Kalman-smooth the prompt over each episode


# The providers `srg perception` trains (a depth student, a grasp detector): a variant that
# evaluates with one of them needs that model trained first.
TRAINED_PROVIDERS = {"depth": "student", "grasp": "learned"}


@dataclass(frozen=True)
class Reads:
    """What a variant reads, declared once and derived from its file: the policy's streams (the
    encoder's config is built from them), the providers its evaluation runs on the exposed
    images, and so the perception models it needs trained (the pipeline's dependencies) and the
    weights its rows' model hash covers."""

    rgb: bool
    depth_stream: tuple[str, ...]  # the cameras the policy's depth stream reads; () without one
    grasp_prompt: bool
    depth_provider: str | None  # the evaluation's depth (srg.perception.DEPTH_PROVIDERS); None: none
    prompt_provider: str | None  # the evaluation's grasp detector (GRASP_DETECTORS); None: none
    smooth_prompt: bool

    @property
    def estimated_cameras(self) -> tuple[str, ...]:
        """The cameras whose depth the evaluation estimates: the depth stream's, and the front
        camera's whenever a grasp prompt is back-projected through it."""
        return tuple(dict.fromkeys(self.depth_stream + (("front",) if self.grasp_prompt else ())))

    @property
    def trained_perception(self) -> tuple[str, ...]:
        """The perception models ("depth", "grasp") that `srg perception` must train for it."""
        used = {"depth": self.depth_provider, "grasp": self.prompt_provider}
        return tuple(kind for kind, provider in TRAINED_PROVIDERS.items() if used[kind] == provider)


@dataclass(frozen=True)
class Variant:
    name: str
    display_name: str  # as in the paper's table: DP, +Depth, +AugFusion, +GraspPrompt, Ours
    description: str = ""
    extends: str = ""
    inputs: Inputs = field(default_factory=Inputs)
    augmentation: Augmentation = field(default_factory=Augmentation)
    depth: DepthChoice = field(default_factory=DepthChoice)
    grasp: GraspChoice = field(default_factory=GraspChoice)

    @property
    def reads(self) -> Reads:
        uses = self.inputs
        stream = (("front", "wrist") if uses.wrist_depth else ("front",)) if uses.depth else ()
        # a grasp prompt needs depth under its box even when the policy takes no depth stream
        return Reads(rgb=uses.rgb, depth_stream=stream, grasp_prompt=uses.grasp_prompt,
                     depth_provider=self.depth.eval if uses.depth or uses.grasp_prompt else None,
                     prompt_provider=self.grasp.eval if uses.grasp_prompt else None,
                     smooth_prompt=uses.grasp_prompt and self.grasp.smooth)


def _merge(parent: dict, child: dict) -> dict:
    out = dict(parent)
    for k, v in child.items():
        out[k] = _merge(parent[k], v) if isinstance(v, dict) and isinstance(parent.get(k), dict) else v
    return out


def _resolved_table(path: Path, seen: tuple[str, ...] = ()) -> dict:
    table = read_toml(path)
    parent = table.get("extends", "")
    if not isinstance(parent, str):
        raise ConfigError(f"{path}: key 'extends' must be the name of one variant, got {parent!r}")
    if parent:
        if parent in seen + (path.stem,):
            raise ConfigError(f"{path}: 'extends' makes a cycle: {' -> '.join(seen + (path.stem, parent))}")
        parent_path = path.parent / f"{parent}.toml"
        if not parent_path.exists():
            valid = ", ".join(sorted(p.stem for p in path.parent.glob("*.toml")))
            raise ConfigError(f"{path}: extends unknown variant {parent!r}; variants: {valid}")
        base = _resolved_table(parent_path, seen + (path.stem,))
        base.pop("name", None)
        base.pop("display_name", None)
        base.pop("description", None)
        table = _merge(base, table)
    return table


def load_variant(path: Path) -> Variant:
    from srg.perception import AUGMENTATIONS, DEPTH_PROVIDERS, GRASP_DETECTORS

    path = Path(path)
    v = from_table(Variant, _resolved_table(path), str(path))
    if v.name != path.stem:
        raise ConfigError(f"{path}: name {v.name!r} must match the file name {path.stem!r}")
    for key, value, registry in (("augmentation.name", v.augmentation.name, AUGMENTATIONS),
                                 ("depth.eval", v.depth.eval, DEPTH_PROVIDERS),
                                 ("grasp.eval", v.grasp.eval, GRASP_DETECTORS)):
        if value not in registry:
            raise ConfigError(f"{path}: {key} = {value!r} is not a {registry.kind}; "
                              f"valid: {', '.join(registry.names())}")
    if not (v.inputs.rgb or v.inputs.depth or v.inputs.grasp_prompt):
        raise ConfigError(f"{path}: [inputs] turns every input off")
    if v.inputs.wrist_depth and not v.inputs.depth:
        raise ConfigError(f"{path}: inputs.wrist_depth = true needs inputs.depth = true")
    if not 0.0 <= v.augmentation.prob <= 1.0:
        raise ConfigError(f"{path}: augmentation.prob = {v.augmentation.prob!r} must lie in [0, 1]")
    return v


def variant_registry(directory: Path = ABLATIONS_DIR) -> Registry[Variant]:
    """Every *.toml in `directory`, by file name, loaded on first use."""
    reg: Registry[Variant] = Registry("variant")
    for p in sorted(Path(directory).glob("*.toml")):
        reg.register_lazy(p.stem, lambda p=p: load_variant(p))
    return reg


VARIANTS = variant_registry()
PAPER_ORDER = ("dp", "depth", "augfusion", "graspprompt", "full")  # the order of the paper's table


def in_paper_order(names) -> list[str]:
    """The paper's five (those among `names`) in its order, then the others by name."""
    names = set(names)
    return [v for v in PAPER_ORDER if v in names] + sorted(names - set(PAPER_ORDER))


