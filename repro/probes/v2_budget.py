"""What the v2 reproduction (three tasks, two simulators, Table 1 and the cross-simulator sweeps)
costs this 2-core machine under each way of training, from unit costs measured and committed:

    python repro/probes/v2_budget.py [--json]

Unit costs, each from a committed file:
- a training step, when two trainings run side by side one thread each (make table1's
  default): `results/bench/train_dp.json` (DP) and `results/bench/train.json` (the full model,
  taken for every variant but DP: the costlier of the two);
- a sweep (ten exposures × the preset's trials, two workers): the v1 sweeps' logged
  wall_seconds per variant and simulator in `results/cpu/<sim>/episodes.csv` as commit
  eccb5aa holds it (PickBig; the v2 results replace that file), scaled
  for PickCup and PickGoods by their episodes' mean wall time against PickBig's in
  `results/checks/multitask/cpu-multitask/mujoco/episodes.csv` (the same model on the three);
- the two perception models side by side: `results/bench/perception.json`.

Every model is swept in its own simulator and in the other (the cross-simulator report). Left
out: demos (a few minutes per task and simulator), perception evaluations and reports
(minutes), and the host's variance (a shared host runs 10-50% slower at times).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SIMS = ("mujoco", "pybullet")
TASKS = ("pickbig", "pickcup", "pickgoods")
VARIANTS = ("dp", "depth", "augfusion", "graspprompt", "full")
SEEDED = ("dp", "full")  # the variants issue 23 trains with three seeds on PickBig
EXTRA_SEEDS = 2
V1_COMMIT = "eccb5aa"  # the last commit whose results/cpu holds the v1 sweeps


def _load(name: str) -> dict:
    return json.loads((ROOT / name).read_text())


def _rows(name: str, commit: str | None = None) -> list[dict]:
    """A committed CSV's rows, as the tree has it or as `commit` held it."""
    if commit is None:
        with (ROOT / name).open(newline="") as f:
            return list(csv.DictReader(f))
    from srg.provenance import file_at

    return list(csv.DictReader(io.StringIO(file_at(commit, name, ROOT).decode())))


def unit_costs() -> dict:
    paired = {"dp": _load("results/bench/train_dp.json")["steps_per_s"]["one_per_core"] / 2,
              "other": _load("results/bench/train.json")["steps_per_s"]["one_per_core"] / 2}
    sweep_minutes = {}
    for sim in SIMS:
        per_variant = defaultdict(float)
        for r in _rows(f"results/cpu/{sim}/episodes.csv", commit=V1_COMMIT):
            per_variant[r["variant"]] += float(r["wall_seconds"]) / 2 / 60  # two workers
        sweep_minutes[sim] = dict(per_variant)
    walls = defaultdict(list)
    for r in _rows("results/checks/multitask/cpu-multitask/mujoco/episodes.csv"):
        if r["variant"] == "dp":
            walls[r["task"]].append(float(r["wall_seconds"]))
    mean = {t: sum(v) / len(v) for t, v in walls.items()}
    task_factor = {t: mean[t] / mean["pickbig"] for t in TASKS}
    perception = _load("results/bench/perception.json")["training"]["minutes_side_by_side"]
    return {"train_steps_per_s_per_job": paired, "sweep_minutes_pickbig": sweep_minutes,
            "task_sweep_factor": task_factor, "perception_pair_minutes": perception}


def plan(name: str, costs: dict, multitask: bool, steps: int, shared_perception: bool) -> dict:
    rate = costs["train_steps_per_s_per_job"]
    trainings = []  # (variant, sim) per training job
    for sim in SIMS:
        for v in VARIANTS:
            trainings += [(v, sim)] * (1 if multitask else len(TASKS))
        trainings += [(v, sim) for v in SEEDED for _ in range(EXTRA_SEEDS)]
    job_hours = sum(steps / rate["dp" if v == "dp" else "other"] / 3600 for v, _ in trainings)
    train_hours = job_hours / 2  # two side by side
    sweeps = 0.0  # minutes; each model in its own simulator and in the other
    for sim in SIMS:
        for v in VARIANTS:
            for task in TASKS:
                sweeps += sum(costs["sweep_minutes_pickbig"][s][v] for s in SIMS) * costs["task_sweep_factor"][task]
        for v in SEEDED:  # the extra seeds are swept on PickBig only
            sweeps += EXTRA_SEEDS * sum(costs["sweep_minutes_pickbig"][s][v] for s in SIMS)
    perception_hours = costs["perception_pair_minutes"] * (1 if shared_perception else len(TASKS)) * len(SIMS) / 60
    total = train_hours + sweeps / 60 + perception_hours
    return {"plan": name, "trainings": len(trainings), "steps_per_training": steps,
            "train_hours": round(train_hours, 1), "sweep_hours": round(sweeps / 60, 1),
            "perception_hours": round(perception_hours, 1), "total_hours": round(total, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    costs = unit_costs()
    plans = [plan("per task, 4000 steps, perception per task", costs, False, 4000, False),
             plan("multi-task, 8000 steps, perception per task", costs, True, 8000, False),
             plan("multi-task, 4000 steps, perception per task", costs, True, 4000, False),
             plan("per task, 4000 steps, shared perception", costs, False, 4000, True),
             plan("multi-task, 4000 steps, shared perception", costs, True, 4000, True)]
    if args.json:
        print(json.dumps({"unit_costs": costs, "plans": plans}, indent=1))
        return
    print("| plan | trainings | training h | sweeps h | perception h | total h |\n|---|---:|---:|---:|---:|---:|")
    for p in plans:
        print(f"| {p['plan']} | {p['trainings']} | {p['train_hours']} | {p['sweep_hours']} | "
              f"{p['perception_hours']} | **{p['total_hours']}** |")


if __name__ == "__main__":
    main()
