"""The run context: what every step of one command shares, built once from its arguments and
passed on whole.

    run = RunContext.of("cpu")                          # the preset, its files under the default root
    run = RunContext.of("smoke", root=tmp, split="val", device="cpu")
    run.preset.policy.steps, run.layout.episodes("mujoco"), run.split, run.device

A command's stages run in processes of their own; `cli_args()` is the context as the arguments
that rebuild it there. The split (which seeds an evaluation draws) is defined here too, since
every reader of a context checks its split the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from srg.layout import Layout
from srg.presets import PRESETS, Preset
from srg.registry import check_choice
from srg.store import StoreError

# Trial i of a split starts from seed base + i. Both ranges are far from the demo seeds (0, 1,
# ...), so no trial replays a training episode, and from each other. `val` is the range every
# evaluation used before the split existed (presets, defaults and probes were chosen on it);
# `test` is a range no evaluation had used, for the tables alone (tests/test_splits.py).
SPLIT_SEED_BASE = {"val": 1_000_000, "test": 2_000_000}
MAX_TRIALS = 1_000_000  # per split, so the ranges cannot meet


class EvalError(StoreError):
    """An evaluation asked for something it cannot do (a split, a trial, a model not on disk)."""


def check_split(split: str) -> str:
    return check_choice(split, SPLIT_SEED_BASE, "--split", EvalError)


def trial_seed(trial: int, split: str) -> int:
    if not 0 <= int(trial) < MAX_TRIALS:
        raise EvalError(f"trial {trial} is outside 0..{MAX_TRIALS - 1}")
    return SPLIT_SEED_BASE[check_split(split)] + int(trial)


@dataclass(frozen=True)
class RunContext:
    preset: Preset
    layout: Layout  # the preset's files: layout.preset is preset.name
    device: str = "auto"  # where networks run: "auto" (the visible GPUs, else the CPU), "cpu", "cuda:N"
    split: str = "test"  # the seeds an evaluation draws

    def __post_init__(self):
        if self.layout.preset != self.preset.name:
            raise ValueError(f"a run of preset {self.preset.name!r} cannot keep its files under "
                             f"preset {self.layout.preset!r}")
        check_split(self.split)

    @classmethod
    def of(cls, preset: str | Preset, root: Path | str | None = None, device: str = "auto",
           split: str = "test") -> "RunContext":
        """The context of `preset` (a name or a Preset, such as one a bench changed), its files
        under `root` (default: `srg.layout.default_root()`)."""
        preset = PRESETS.get(preset) if isinstance(preset, str) else preset
        layout = Layout(preset.name) if root is None else Layout(preset.name, Path(root))
        return cls(preset, layout, device, split)

    def with_preset(self, preset: Preset) -> "RunContext":
        """The same run with a changed preset of the same name (a bench's precision)."""
        return replace(self, preset=preset)

    def with_split(self, split: str) -> "RunContext":
        return replace(self, split=split)

    def cli_args(self) -> list[str]:
        """The preset and the root as `srg` arguments, for a stage run in its own process (which
        builds its context again from them); the device and split go where a command takes them."""
        return ["--preset", self.preset.name, "--root", str(self.layout.root)]
