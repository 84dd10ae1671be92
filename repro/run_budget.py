"""What a full reproduction costs one 2-core machine of the kind the convergence study measured,
under each design, from unit costs measured and committed:

    python repro/run_budget.py [--json] [--out results/checks/run_budget.json]

The grid: 3 tasks x 5 variants x 2 simulators, every model trained with `--seeds` training
seeds and swept (10 exposures x 20 trials, 200 episodes) in its own simulator and in the other.
Unit costs, each from a committed file:

- a training step, two trainings side by side on one core each (as the pipeline and the study
  train them): the study's plan (`results/checks/convergence/plan.json`), measured per trunk
  for DP and the full model on the machine it started on; every variant but DP is costed as
  the full model, the dearer of the two;
- a 200-episode sweep on two workers: the mean episode seconds of the v2 run's rows per
  simulator, task, variant and own or other simulator (`results/cpu/<sim>/episodes.csv`,
  machines with bfloat16 hardware mostly), times this machine's factor: the study's own
  MuJoCo PickBig validation episodes of DP and full (`results/checks/convergence/episodes.csv`)
  over the v2 rows of the same three, so that the sweep is costed on the study's machine;
- demos, the two perception models side by side and their evaluations: the study's own stages,
  from its pipeline event log (`results/checks/convergence/inputs_pipeline.log`), the same for
  every task and simulator (PyBullet's and the other tasks' were not measured here).

Left out: reports (a minute), the host's other work and steal (a shared host runs 10-50%
slower at times).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
STUDY = ROOT / "results" / "checks" / "convergence"
SIMS = ("mujoco", "pybullet")
TASKS = ("pickbig", "pickcup", "pickgoods")
VARIANTS = ("dp", "depth", "augfusion", "graspprompt", "full")
EPISODES = 200  # 10 exposures x 20 trials
WORKERS = TRAIN_JOBS = 2  # two sweep workers, or two trainings side by side, on the 2 cores


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


def v2_episode_seconds(results: Path = ROOT / "results" / "cpu") -> dict:
    """Mean episode seconds of the v2 rows: {(sim, own, task, variant): s}, own = the model was
    trained in the simulator it is swept in."""
    walls = defaultdict(list)
    for sim in SIMS:
        with open(results / sim / "episodes.csv", newline="") as f:
            for r in csv.DictReader(f):
                walls[(sim, r["train_sim"] == sim, r["task"], r["variant"])].append(float(r["wall_seconds"]))
    return {k: _mean(v) for k, v in walls.items()}


def machine_factor(v2: dict, study: Path = STUDY) -> dict:
    """This machine's episode time over the v2 run's, on the episodes both have (MuJoCo PickBig,
    DP and full, own simulator): None where the study has evaluated nothing yet."""
    path = study / "episodes.csv"
    if not path.exists():
        return {"factor": None, "why": f"{path} does not exist yet"}
    walls = defaultdict(list)
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            walls[r["variant"]].append(float(r["wall_seconds"]))
    here = {v: _mean(w) for v, w in walls.items()}
    there = {v: v2[("mujoco", True, "pickbig", v)] for v in here}
    return {"factor": round(_mean([here[v] for v in here]) / _mean([there[v] for v in here]), 3),
            "episodes_here": sum(len(w) for w in walls.values()),
            "seconds_here": {v: round(s, 2) for v, s in here.items()},
            "seconds_v2": {v: round(s, 2) for v, s in there.items()}}


def stage_seconds(study: Path = STUDY) -> dict:
    """The study's demos, perception and perception-eval stages of one task and simulator, in
    seconds of wall time (the two perception models, and the two evaluations, side by side)."""
    from srg.pipeline.events import read_event_log

    stages = read_event_log(study / "inputs_pipeline.log")["stage_seconds"]

    def longest(kind: str) -> float:
        return max(s for name, s in stages.items() if name.split(" ", 1)[0] == kind)
    return {"demos": longest("demos"), "perception": longest("perception"),
            "perception_eval": longest("perception-eval")}


def unit_costs(study: Path = STUDY) -> dict:
    plan = json.loads((study / "plan.json").read_text())
    v2 = v2_episode_seconds()
    return {"step_seconds": {c["width"]: c["step_seconds"] for c in plan["configs"].values()},
            "study_cpu": plan["cpu"], "study_machine": plan["machine"],
            "episode_seconds_v2": {"|".join(map(str, k)): round(s, 3) for k, s in sorted(v2.items())},
            "machine": machine_factor(v2, study), "stages": stage_seconds(study), "_v2": v2}


def design(name: str, costs: dict, width: float, steps: int, seeds: int, tasks=TASKS, cross: bool = True) -> dict:
    """Hours of one design on the 2-core machine: trainings two at a time, sweeps on two workers,
    the inputs' stages as the study ran them, one task and simulator after another."""
    step = costs["step_seconds"][width]
    train = sum(steps * step["dp" if v == "dp" else "full"] for v in VARIANTS) * seeds * len(tasks) * len(SIMS)
    factor = costs["machine"]["factor"] or 1.0
    sweep = 0.0
    for sim in SIMS:  # the simulator swept in
        for task in tasks:
            for v in VARIANTS:
                for own in (True, False) if cross else (True,):
                    sweep += costs["_v2"][(sim, own, task, v)] * factor * EPISODES / WORKERS * seeds
    inputs = sum(costs["stages"].values()) * len(tasks) * len(SIMS)
    hours = {"training": train / TRAIN_JOBS / 3600, "sweeps": sweep / 3600, "inputs": inputs / 3600}
    return {"design": name, "width": width, "steps": steps, "seeds": seeds, "tasks": list(tasks),
            "cross_sim_sweeps": cross, "trainings": len(VARIANTS) * seeds * len(tasks) * len(SIMS),
            **{f"{k}_hours": round(h, 1) for k, h in hours.items()}, "total_hours": round(sum(hours.values()), 1)}


def designs(costs: dict, study: Path = STUDY) -> list[dict]:
    plan = json.loads((study / "plan.json").read_text())
    out = [design("the cpu preset as it was (resnet18 w1.0, 4000 steps), 3 seeds", costs, 1.0, 4000, 3)]
    for c in plan["configs"].values():
        budget = max(c["steps"].values())
        out.append(design(f"resnet18 w{c['width']:g} at the study's budget ({budget} steps), 3 seeds",
                          costs, c["width"], budget, 3))
        out.append(design(f"resnet18 w{c['width']:g}, {budget} steps, 1 seed", costs, c["width"], budget, 1))
        out.append(design(f"resnet18 w{c['width']:g}, {budget} steps, 3 seeds, own simulator only",
                          costs, c["width"], budget, 3, cross=False))
        out.append(design(f"resnet18 w{c['width']:g}, {budget} steps, 3 seeds, PickBig only",
                          costs, c["width"], budget, 3, tasks=("pickbig",)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--out", type=Path, help="also write the JSON here")
    args = ap.parse_args()
    costs = unit_costs()
    result = {"unit_costs": {k: v for k, v in costs.items() if not k.startswith("_")}, "designs": designs(costs),
              "command": "python repro/run_budget.py --out results/checks/run_budget.json"}
    if args.out:
        from srg.files import write_json_atomic

        write_json_atomic(args.out, result)
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print("| design | trainings | training h | sweeps h | inputs h | total h |\n|---|---:|---:|---:|---:|---:|")
    for d in result["designs"]:
        print(f"| {d['design']} | {d['trainings']} | {d['training_hours']} | {d['sweeps_hours']} | "
              f"{d['inputs_hours']} | **{d['total_hours']}** |")


if __name__ == "__main__":
    main()
