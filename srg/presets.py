"""Presets (repro/presets/*.toml): the scale of a run, as typed, validated dataclasses.

`smoke` proves the pipeline in minutes, `cpu` is a real reproduction on a 2-core machine,
`paper` follows the paper's choices for GPUs. Sections are added as the harness grows; an
unknown section or key, or a value of the wrong type, is an error naming the file and key.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, is_dataclass
from pathlib import Path
from typing import get_type_hints

from srg.registry import Registry

PRESET_DIR = Path(__file__).resolve().parent.parent / "repro" / "presets"


class ConfigError(ValueError):
    pass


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


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    sim: SimSection
    data: DataSection
    perception: PerceptionSection

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.sim.image_height, self.sim.image_width)


def _build(cls, table: dict, where: str):
    """A dataclass from a TOML table: every key known, present and of its declared type."""
    hints = get_type_hints(cls)
    unknown = set(table) - set(hints)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; valid keys: {sorted(hints)}")
    missing = [k for k in hints if k not in table]
    if missing:
        raise ConfigError(f"{where}: missing key(s) {missing}")
    values = {}
    for name, typ in hints.items():
        v = table[name]
        if is_dataclass(typ):
            if not isinstance(v, dict):
                raise ConfigError(f"{where}: [{name}] must be a table")
            values[name] = _build(typ, v, f"{where} [{name}]")
            continue
        if typ is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, typ) or (isinstance(v, bool) and typ is not bool):
            raise ConfigError(f"{where}: key {name!r} must be {typ.__name__}, got {type(v).__name__} {v!r}")
        values[name] = v
    return cls(**values)


def load_preset(path: Path) -> Preset:
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from e
    preset = _build(Preset, table, str(path))
    if preset.name != path.stem:
        raise ConfigError(f"{path}: name {preset.name!r} must match the file name {path.stem!r}")
    return preset


PRESETS: Registry[Preset] = Registry("preset")
for _p in sorted(PRESET_DIR.glob("*.toml")):
    PRESETS.register_lazy(_p.stem, lambda p=_p: load_preset(p))
