"""Open-loop action error of trained policies on training and on held-out demonstrations.

    python repro/probes/heldout_action_error.py --preset cpu --sim mujoco --task pickbig \
        --heldout /tmp/heldout/demos [--variants dp depth ...] [--windows 256]

A probe, not a metric of the table: for each variant's checkpoint it samples the Ta executed
actions of windows drawn from the training demos and from a held-out demo set (record one with
`srg demos --seed 500000 --out ...`), with the training inputs (raw renders, the teacher's
depth, the labels' grasp prompts), and prints one JSON object per variant: the mean distance
between the sampled and the expert's TCP positions (mm) and the mean gripper-command error, on
each set. A variant whose held-out error grows much more than DP's memorises its training
episodes through the extra input instead of reading the scene.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from srg.policy.data import DemoWindows
from srg.layout import Layout
from srg.train import load_policy


def action_errors(policy, windows: DemoWindows, n: int, seed: int, batch: int = 32) -> dict:
    rng = np.random.default_rng(seed)
    rows = rng.choice(len(windows), size=min(n, len(windows)), replace=False)
    gen = torch.Generator().manual_seed(seed)
    start = policy.cfg.encoder.n_obs_steps - 1
    Ta = policy.cfg.head.n_action_steps
    pos, grip = [], []
    for i in range(0, len(rows), batch):
        b = windows.batch(rows[i:i + batch], policy.adapter())  # the checkpoint's streams and prompts
        expert = b.pop("action")[:, start:start + Ta]
        pred = policy.predict_action_chunk(b, gen)
        pos.append((pred[..., :3] - expert[..., :3]).norm(dim=-1).mean(dim=1))
        grip.append((pred[..., -1] - expert[..., -1]).abs().mean(dim=1))
    pos, grip = torch.cat(pos), torch.cat(grip)
    return {"pos_mm": round(1000 * float(pos.mean()), 2), "pos_mm_median": round(1000 * float(pos.median()), 2),
            "gripper": round(float(grip.mean()), 4), "windows": len(rows)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--sim", default="mujoco")
    ap.add_argument("--task", default="pickbig")
    ap.add_argument("--heldout", type=Path, required=True)
    ap.add_argument("--variants", nargs="+", default=["dp", "depth", "augfusion", "graspprompt", "full"])
    ap.add_argument("--windows", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    layout = Layout(args.preset)
    train_dir = layout.demos(args.sim, args.task)
    for name in args.variants:
        ckpt = layout.checkpoint(args.sim, args.task, name)
        policy = load_policy(ckpt).freeze_for_inference()
        enc = policy.cfg.encoder
        kw = dict(n_obs_steps=enc.n_obs_steps, horizon=policy.cfg.head.horizon, use_depth=enc.use_depth,
                  use_prompt=enc.use_grasp_prompt, image_size=enc.image_size)
        out = {"variant": name}
        for label, d in (("train", train_dir), ("heldout", args.heldout)):
            out[label] = action_errors(policy, DemoWindows(d, **kw), args.windows, seed=0)
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
