"""Which input a trained policy steers by: roll it out with one input held at its first frame.

    python repro/probes/hold_input_probe.py --checkpoint runs/cpu/mujoco/pickbig/depth/checkpoint.pt \
        --variant depth --hold wrist_depth [--exposure raw] [--depth-eval oracle] [--trials 20]

A probe, not a table cell: the trials are the sweep's validation trials (`srg.rollout.trial_seed`), the sensor
model is skipped with `--exposure raw` (the images the policy trained on) and `--depth-eval`
swaps the variant's evaluation depth provider (`oracle`: the renderer's depth, the training
distribution). `--hold X` gives the policy the episode's first frame of X at every step, so a
policy that reads X to decide what to do next loses its way, and one that ignores X does not.
Prints one JSON line: the outcome of every trial (S: success) and the task success count.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

HOLDABLE = ("none", "front_depth", "wrist_depth", "front_rgb", "wrist_rgb")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--variant", required=True, help="the variant file the checkpoint was trained as")
    ap.add_argument("--task", default="pickbig")
    ap.add_argument("--sim", default="mujoco")
    ap.add_argument("--hold", choices=HOLDABLE, default="none")
    ap.add_argument("--exposure", default="raw", help="'raw' (no sensor model) or milliseconds")
    ap.add_argument("--depth-eval", default=None, help="override the variant's evaluation depth provider")
    ap.add_argument("--trials", type=int, default=20)
    args = ap.parse_args()
    torch.set_num_threads(1)

    from srg.context import trial_seed
    from srg.env import make_env
    from srg.rollout import PolicyRunner
    from srg.tasks import TASKS
    from srg.train import load_policy
    from srg.variants import VARIANTS

    config = json.loads((args.checkpoint.parent / "config.json").read_text())
    variant = VARIANTS.get(args.variant)
    if args.depth_eval:
        variant = dataclasses.replace(variant, depth=dataclasses.replace(variant.depth, eval=args.depth_eval))
    exposure = None if args.exposure == "raw" else float(args.exposure)
    runner = PolicyRunner(variant, load_policy(args.checkpoint), TASKS.get(args.task),
                          args.checkpoint.parent.parent / "perception")
    image_size = tuple(config["preset"]["sim"][k] for k in ("image_height", "image_width"))
    env = make_env(args.task, args.sim, image_size=image_size)
    outcomes = []
    for trial in range(args.trials):
        seed = trial_seed(trial, "val")  # a probe chooses: validation seeds
        obs, info = env.reset(seed=seed, options={"exposure_ms": exposure})
        runner.reset(seed * 1000 + 100)
        first = {k: np.copy(v) for k, v in obs.items() if isinstance(v, np.ndarray)}
        done = False
        while not done:
            if args.hold != "none":
                obs[args.hold] = first[args.hold]
            obs, _, terminated, truncated, info = env.step(runner.act(obs, env))
            done = terminated or truncated
        outcomes.append(int(info["tsr"]))
    print(json.dumps({"checkpoint": str(args.checkpoint), "variant": args.variant, "hold": args.hold,
                      "exposure": args.exposure, "depth_eval": variant.depth.eval,
                      "trials": "".join("S" if o else "." for o in outcomes), "tsr": sum(outcomes),
                      "of": args.trials}))


if __name__ == "__main__":
    main()
