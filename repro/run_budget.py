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
  MuJoCo PickBig validation episodes of DP and full (`results/checks/convergence/rung_rows.csv`)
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


def seconds_per_step(path: Path, keep=lambda r: True) -> dict:
    """{variant: wall seconds per control step} of an episodes file's rows: per step, since a
    failing episode runs to its time limit and a young model's episodes fail."""
    wall, steps = defaultdict(float), defaultdict(int)
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if keep(r):
                wall[r["variant"]] += float(r["wall_seconds"])
                steps[r["variant"]] += int(r["steps"])
    return {v: wall[v] / steps[v] for v in wall if steps[v]}


def machine_factor(study: Path = STUDY, results: Path = ROOT / "results" / "cpu") -> dict:
    """This machine's seconds per control step over the v2 run's, on the episodes both have
    (MuJoCo PickBig, DP and full, own simulator); None where the study has evaluated nothing."""
    path = study / "rung_rows.csv"
    if not path.exists():
        return {"factor": None, "why": f"{path} does not exist yet"}
    here = seconds_per_step(path)
    there = seconds_per_step(results / "mujoco" / "episodes.csv",
                             lambda r: r["train_sim"] == "mujoco" and r["task"] == "pickbig" and r["variant"] in here)
    return {"factor": round(_mean([here[v] / there[v] for v in here]), 3),
            "seconds_per_step_here": {v: round(s, 4) for v, s in here.items()},
            "seconds_per_step_v2": {v: round(s, 4) for v, s in there.items()}}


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
            "machine": machine_factor(study), "stages": stage_seconds(study), "_v2": v2}


def design(name: str, costs: dict, width: float, steps: int | dict, seeds: int, tasks=TASKS,
           cross: bool = True) -> dict:
    """Hours of one design on the 2-core machine: trainings two at a time, sweeps on two workers,
    the inputs' stages as the study ran them, one task and simulator after another. `steps`:
    every training's, or {"dp": n, "full": m} (every variant but DP trains as long as full)."""
    step = costs["step_seconds"][width]
    steps_of = steps if isinstance(steps, dict) else {"dp": steps, "full": steps}
    train = sum(steps_of[k] * step[k] for k in ("dp" if v == "dp" else "full" for v in VARIANTS))
    train *= seeds * len(tasks) * len(SIMS)
    factor = costs["machine"]["factor"] or 1.0
    sweep = 0.0
    for sim in SIMS:  # the simulator swept in
        for task in tasks:
            for v in VARIANTS:
                for own in (True, False) if cross else (True,):
                    sweep += costs["_v2"][(sim, own, task, v)] * factor * EPISODES / WORKERS * seeds
    inputs = sum(costs["stages"].values()) * len(tasks) * len(SIMS)
    hours = {"training": train / TRAIN_JOBS / 3600, "sweeps": sweep / 3600, "inputs": inputs / 3600}
    return {"design": name, "width": width, "steps": steps_of, "seeds": seeds, "tasks": list(tasks),
            "cross_sim_sweeps": cross, "trainings": len(VARIANTS) * seeds * len(tasks) * len(SIMS),
            **{f"{k}_hours": round(h, 1) for k, h in hours.items()}, "total_hours": round(sum(hours.values()), 1)}


def designs(costs: dict, study: Path = STUDY) -> list[dict]:
    plan = json.loads((study / "plan.json").read_text())
    out = [design("the cpu preset as it was (resnet18 w1.0, 4000 steps), 3 seeds", costs, 1.0, 4000, 3)]
    for c in plan["configs"].values():  # the study's budget: the same core-hours for every training
        budget, w = c["steps"], f"resnet18 w{c['width']:g}"
        at = f"the study's budget (DP {budget['dp']}, the others {budget['full']} steps)"
        out.append(design(f"{w} at {at}, 3 seeds", costs, c["width"], budget, 3))
        out.append(design(f"{w} at {at}, 1 seed", costs, c["width"], budget, 1))
        out.append(design(f"{w} at {at}, 3 seeds, own simulator only", costs, c["width"], budget, 3, cross=False))
        out.append(design(f"{w} at {at}, 3 seeds, PickBig only", costs, c["width"], budget, 3, tasks=("pickbig",)))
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
