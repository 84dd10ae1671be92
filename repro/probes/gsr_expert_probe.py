"""The grasp metric against known answers: the scripted expert, as recorded and with deliberate
deviations, in each simulator; what the episode monitor counts.

    python repro/probes/gsr_expert_probe.py [--seeds 8] [--sims mujoco,pybullet]

Deviations (srg/tasks/expert.py): grasping 22 mm off centre along the big block's long side
(across the same faces: the task's strategy), the closing axis 25 degrees off at first contact
(the fingers square the block as they close), across the wrong faces (a quarter turn: not the
strategy, though the block may still be lifted), the gripper snapped shut on air twice during
the approach, and a reopen-and-reclose chatter on the block. Expected: GSR 1 for all but the
wrong faces (GSR 0), the snaps counted as closes on air, the chatter one attempt. Seeds are
demo-style expert seeds (0..n-1), not evaluation seeds. Writes results/checks/gsr_expert_probe.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).resolve().parents[2]
DEVIATIONS = {
    "as_recorded": {},
    "off_centre_22mm_long_side": {"grasp_shift": (0.0, 0.022)},
    "axis_25deg_off_at_contact": {"yaw_offset": float(np.radians(25))},
    "wrong_faces": {"yaw_offset": float(np.pi / 2)},
    "two_air_snaps": {"air_snaps": 2},
    "chatter_on_block": {"chatter": True},
}


def run(env, seed: int, **deviation) -> dict:
    env.reset(seed=seed)
    expert = env.task.expert(np.random.default_rng(seed), **deviation)
    expert.reset(env.backend, env.initial_state.target)
    while True:
        _, _, terminated, truncated, info = env.step(expert.act(env.backend))
        if terminated or truncated:
            return info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--sims", default="mujoco,pybullet")
    args = ap.parse_args()
    from srg.env import make_env
    from srg.files import write_json_atomic
    from srg.provenance import provenance

    results = {}
    for sim in args.sims.split(","):
        env = make_env("pickbig", sim, image_size=(48, 64))
        try:
            for name, deviation in DEVIATIONS.items():
                infos = [run(env, seed, **deviation) for seed in range(args.seeds)]
                attempts = sum(i["grasp_attempts"] for i in infos)
                grasped = sum(i["grasp_successes"] for i in infos)
                results[f"{sim}/{name}"] = {
                    "episodes": len(infos), "tsr": sum(i["tsr"] for i in infos), "grasp_attempts": attempts,
                    "grasp_successes": grasped, "gsr": round(grasped / attempts, 4) if attempts else None,
                    "air_closes": sum(i["air_closes"] for i in infos)}
                print(sim, name, json.dumps(results[f"{sim}/{name}"]), file=sys.stderr)
        finally:
            env.close()
    out = SOURCE / "results" / "checks" / "gsr_expert_probe.json"
    write_json_atomic(out, {"command": "python repro/probes/gsr_expert_probe.py " + " ".join(sys.argv[1:]),
                            "task": "pickbig", "seeds": args.seeds, "deviations": DEVIATIONS, "results": results,
                            "provenance": provenance(seeds=args.seeds, sims=args.sims)})
    print(json.dumps({"out": str(out), **{k: v["gsr"] for k, v in results.items()}}))


if __name__ == "__main__":
    main()
