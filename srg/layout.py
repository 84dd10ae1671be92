"""Every path of a run, named in one place.

    layout = Layout("cpu")                     # under the default root
    layout.demos("mujoco", "pickbig")          # <root>/data/cpu/mujoco/pickbig/demos
    layout.perception("mujoco", "pickbig")     # <root>/runs/cpu/mujoco/pickbig/perception
    layout.policy_run("mujoco", "pickbig", "full")           # <root>/runs/cpu/mujoco/pickbig/full
    layout.policy_run("mujoco", "pickbig", "full", seed=1)   # .../full/seed-1
    layout.policy_run("mujoco", ("pickbig", "pickcup"), "dp")  # .../mujoco/pickbig+pickcup/dp: one policy, two tasks
    layout.episodes("mujoco")                  # <root>/results/cpu/mujoco/episodes.csv
    layout.perception_results("mujoco", "pickbig", "depth")  # .../results/cpu/mujoco/pickbig/perception_depth.csv
    layout.crosssim()                          # <root>/results/cpu/crosssim(.md, .csv, /): both simulators

The root holds `data/` and `runs/` (working files, not in git) and `results/` (what the harness
reports, committed). It is `--root` or `$SRG_ROOT` when given; otherwise the checkout the code
runs from (so a command works from any directory), or the working directory for an installed
package. What belongs to the code rather than to a run (presets, ablations, the paper's
table, the claims) is found beside the source, whatever the root.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

ROOT_ENV = "SRG_ROOT"
SOURCE_ROOT = Path(__file__).resolve().parent.parent


def default_root() -> Path:
    if os.environ.get(ROOT_ENV):
        return Path(os.environ[ROOT_ENV]).expanduser().resolve()
    if (SOURCE_ROOT / "pyproject.toml").exists() and (SOURCE_ROOT / "srg").is_dir():
        return SOURCE_ROOT
    return Path.cwd().resolve()


def set_root(root: Path) -> Path:
    """Make `root` the default for this process and every process it starts."""
    root = Path(root).expanduser().resolve()
    os.environ[ROOT_ENV] = str(root)
    return root


def tasks_key(tasks: str | Sequence[str]) -> str:
    """The name of a training's task set: the task itself, or the sorted names joined by "+"."""
    if isinstance(tasks, str):
        return tasks
    return "+".join(sorted(tasks))


@dataclass(frozen=True)
class Layout:
    preset: str
    root: Path = field(default_factory=default_root)

    def __post_init__(self):
        object.__setattr__(self, "root", Path(self.root))

    # ------------------------------------------------------------------- working files
    def demos(self, sim: str, task: str) -> Path:
        return self.root / "data" / self.preset / sim / task / "demos"

    def task_runs(self, sim: str, task: str) -> Path:
        return self.root / "runs" / self.preset / sim / task

    def perception(self, sim: str, tasks: str | Sequence[str]) -> Path:
        """The depth student and the grasp detector of one task in one simulator, or of the
        tasks they were trained over together (`Preset.perception_tasks`), under their joined
        names."""
        return self.task_runs(sim, tasks_key(tasks)) / "perception"

    def policy_run(self, sim: str, tasks: str | Sequence[str], variant: str, seed: int = 0) -> Path:
        """One trained policy: checkpoint.pt, config.json, train_log.csv, under the task it
        trained on, or for a policy trained over several tasks (`Preset.training_tasks`) under
        their names joined by "+". Training seed 0, the default, is the variant's folder itself;
        seed N > 0 is its seed-N/ beside those files."""
        run = self.task_runs(sim, tasks_key(tasks)) / variant
        return run if int(seed) == 0 else run / f"seed-{int(seed)}"

    def checkpoint(self, sim: str, tasks: str | Sequence[str], variant: str, seed: int = 0) -> Path:
        return self.policy_run(sim, tasks, variant, seed) / "checkpoint.pt"

    def pipeline_logs(self) -> Path:
        return self.root / "runs" / self.preset / "pipeline"

    # ------------------------------------------------------------------------- results
    def preset_results(self) -> Path:
        """Everything this preset's reproduction reports: a folder per simulator and crosssim."""
        return self.root / "results" / self.preset

    def results(self, sim: str) -> Path:
        """The report of one simulator: table1.*, plots/, claims.md and episodes.csv."""
        return self.preset_results() / sim

    def episodes(self, sim: str) -> Path:
        return self.results(sim) / "episodes.csv"

    def report(self, sim: str, split: str = "test") -> Path:
        """Where a report of one split goes: the test split's beside episodes.csv, val's in val/."""
        return self.results(sim) / ("val" if split == "val" else "")

    def perception_results(self, sim: str, task: str, kind: str) -> Path:
        return self.results(sim) / task / f"perception_{kind}.csv"

    def bounds(self, sim: str) -> Path:
        """The floor and ceiling episodes evaluated in `sim` (`srg bounds`)."""
        return self.results(sim) / "bounds.csv"

    def crosssim(self) -> Path:
        """The cross-simulator report, by stem: crosssim.md and crosssim.csv, and beside them
        the folder crosssim/ with its claims, plots and the simulators' pixel comparison of each
        task (pixels_<task>.csv)."""
        return self.preset_results() / "crosssim"

    def pixels(self, task: str) -> Path:
        return self.crosssim() / f"pixels_{task}.csv"

    def bench(self, what: str) -> Path:
        return self.root / "results" / "bench" / f"{what}.json"

    def strip(self, sim: str, task: str) -> Path:
        return self.root / "results" / "exposure_strips" / f"{task}_{sim}.png"
