"""A task is one module: a throwaway task defined in a temporary file (one block, its own success
rule), found through SRG_TASKS, goes through demos, a training step and a sweep episode (in a
spawned worker) with nothing changed outside that module."""

import json
import os
import subprocess
import sys
import textwrap

TASK_MODULE = '''
"""A throwaway task: lift one cube 4 cm, held in the hand; no hold time, no other object."""
from srg.sim.scene import BoxObject
from srg.tasks.grasps import GraspAnnotation
from srg.tasks.task import Placement, Task, register_task

SIDE = 0.045


@register_task
class LiftCube(Task):
    name = "throwaway_lift_cube"
    display_name = "LiftCube"
    prompt = "lift the cube a little"
    objects = (BoxObject("cube", (SIDE, SIDE, SIDE), mass=0.08, friction=1.0, rgba=(0.15, 0.35, 0.80, 1.0)),)
    target = "cube"
    grasps = {"cube": GraspAnnotation(position=(0.0, 0.0, 0.0), closing_axis=(1.0, 0.0, 0.0), width=SIDE,
                                      strategy="across")}
    placements = (Placement("centre", {"cube": (0.55, 0.0)}), Placement("left", {"cube": (0.55, 0.08)}))
    max_steps = 60
    hold_steps = 1

    def success_condition(self, monitor):
        return monitor.held("cube") and monitor.height_above_rest("cube") >= 0.04
'''

PIPELINE = '''
import json, sys
from pathlib import Path
import torch
from srg.context import RunContext
from srg.data.demos import load_demos, record_demos
from srg.eval import sweep
from srg.store import read_rows
from srg.tasks import TASKS
from srg.train import train_policy
from srg.variants import VARIANTS

torch.set_num_threads(1)
root, task = Path(sys.argv[1]), "throwaway_lift_cube"
ctx = RunContext.of("smoke", root)
layout = ctx.layout
demos = record_demos(task, "mujoco", 1, layout.demos("mujoco", task), image_size=(60, 80), progress=False)
trained = train_policy(task, "mujoco", VARIANTS.get("dp"), ctx, progress=False, stop_after=1)
swept = sweep(task, "mujoco", "dp", ctx.with_split("test"), exposures=[100], trials=1, workers=1, progress=False,
              allow_partial=True)
rows = read_rows(layout.episodes("mujoco"))
z = load_demos(layout.demos("mujoco", task)).episodes[0]["object_poses"][:, 0, 2]
print(json.dumps({"tasks": TASKS.names(), "demos": demos, "trained": trained, "swept": swept, "rows": rows,
                  "lift": float(z.max() - z[0])}))
'''


def test_a_task_in_its_own_module_runs_through_the_harness(tmp_path):
    module = tmp_path / "lift_cube.py"
    module.write_text(TASK_MODULE)
    env = {**os.environ, "SRG_TASKS": str(module), "SRG_ROOT": str(tmp_path)}
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(PIPELINE), str(tmp_path)], env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert "throwaway_lift_cube" in out["tasks"] and "pickbig" in out["tasks"]
    assert out["demos"]["episodes"] == 1 and out["demos"]["tsr"] == 1.0  # the expert meets the task's own rule
    assert out["demos"]["load_errors"] == []
    assert 0.03 < out["lift"] < 0.10  # it ended on its own rule, short of the pick tasks' 10 cm
    assert out["trained"]["steps"] == 1 and out["trained"]["final_loss"] is not None
    assert out["swept"]["ran"] == 1
    [row] = out["rows"]
    assert row["task"] == "throwaway_lift_cube" and row["variant"] == "dp" and row["tsr"] in ("0", "1")
    assert row["placement"] in ("centre", "left")
