"""repro/run_budget.py: a design's hours follow from the unit costs it reads (the study's step
times, its episodes and its stages, the v2 rows' episode times)."""

import csv
import json

import pytest
from conftest import load_repro_script

rb = load_repro_script("run_budget")


@pytest.fixture()
def study(tmp_path):
    configs = {"conv-resnet18-w100": {"width": 1.0, "steps": {"dp": 6000, "full": 4000},
                                      "step_seconds": {"dp": 4.0, "full": 6.0}},
               "conv-resnet18-w025": {"width": 0.25, "steps": {"dp": 30000, "full": 20000},
                                      "step_seconds": {"dp": 0.8, "full": 1.2}}}
    (tmp_path / "plan.json").write_text(json.dumps({"configs": configs, "cpu": {"capability": "AVX2"},
                                                     "machine": "test"}))
    v2 = rb.seconds_per_step(rb.ROOT / "results" / "cpu" / "mujoco" / "episodes.csv",
                             lambda r: r["train_sim"] == "mujoco" and r["task"] == "pickbig")
    with open(tmp_path / "rung_rows.csv", "w", newline="") as f:  # twice the v2 run's seconds a step
        w = csv.DictWriter(f, ["variant", "wall_seconds", "steps"])
        w.writeheader()
        w.writerows([{"variant": v, "wall_seconds": 2 * v2[v] * 150, "steps": 150} for v in ("dp", "full")])
    (tmp_path / "inputs_pipeline.log").write_text(
        "2026-12-22T09:00:00 plan     3 to run, 0 done: -\n"
        "2026-12-22T09:00:00 start    demos mujoco/pickbig on 1 core(s): x\n"
        "2026-12-22T09:03:00 done     demos mujoco/pickbig (3m00s)\n"
        "2026-12-22T09:03:00 start    perception mujoco/pickbig/depth on 1 core(s): x\n"
        "2026-12-22T09:03:00 start    perception mujoco/pickbig/grasp on 1 core(s): x\n"
        "2026-12-22T09:40:00 done     perception mujoco/pickbig/grasp (37m00s)\n"
        "2026-12-22T10:03:00 done     perception mujoco/pickbig/depth (60m00s)\n"
        "2026-12-22T10:03:00 start    perception-eval mujoco/pickbig/depth on 1 core(s): x\n"
        "2026-12-22T10:05:00 done     perception-eval mujoco/pickbig/depth (2m00s)\n"
        "2026-12-22T10:05:00 end      -\n")
    return tmp_path


def test_a_designs_hours_follow_from_the_unit_costs(study):
    costs = rb.unit_costs(study)
    assert costs["machine"]["factor"] == pytest.approx(2.0, abs=1e-3)
    assert costs["stages"] == {"demos": 180.0, "perception": 3600.0, "perception_eval": 120.0}  # the longer of two
    one = rb.design("w1 1 seed", costs, 1.0, 4000, 1)
    # 3 tasks x 2 sims x (DP's 4000 x 4 s + four others at the full model's 6 s), two at a time
    assert one["training_hours"] == pytest.approx(round(6 * 4000 * (4 + 4 * 6) / 2 / 3600, 1))
    assert one["inputs_hours"] == pytest.approx(round(6 * 3900 / 3600, 1)) and one["trainings"] == 30
    three = rb.design("w1 3 seeds", costs, 1.0, 4000, 3)
    assert three["trainings"] == 90 and three["training_hours"] == pytest.approx(3 * one["training_hours"], abs=0.2)
    own = rb.design("own only", costs, 1.0, 4000, 3, cross=False)
    assert own["sweeps_hours"] < three["sweeps_hours"] and own["training_hours"] == three["training_hours"]
    assert rb.design("narrow", costs, 0.25, 4000, 3)["training_hours"] == pytest.approx(three["training_hours"] / 5,
                                                                                        abs=0.2)
    budget = rb.design("budget", costs, 0.25, {"dp": 30000, "full": 20000}, 1)  # the same core-hours each
    assert budget["training_hours"] == pytest.approx(round(6 * (30000 * 0.8 + 4 * 20000 * 1.2) / 2 / 3600, 1))
    names = [d["design"] for d in rb.designs(costs, study)]
    assert len(names) == 1 + 4 * 2 and any("w0.25 at the study's budget (DP 30000, the others 20000" in n
                                           for n in names)
