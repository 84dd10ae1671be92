"""Does a speed-up change what is learned? The first steps of one training, before and after.

    python repro/same_loss_curve.py --before DIR [--after DIR] --demos DIR [--sim mujoco] [--variants dp,full]
        [--steps 60] [--preset cpu] [--threads 2] [--out results/checks/train_speedups_same_loss.json]

`--before` and `--after` are checkouts of two commits (`git worktree add DIR <commit>`; `--after`
defaults to this one). Each trains each variant `--steps` steps from the same seed on the same
demos (`train_policy(..., stop_after=steps)`, the loop `srg train` runs), in its own process on
`--threads` threads. Writes each step's loss from both, their largest difference, and the
seconds per step of each.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SOURCE = Path(__file__).resolve().parents[1]

TRAIN = """
import sys, time, torch
from pathlib import Path
from srg.presets import PRESETS
from srg.train import train_policy
from srg.variants import VARIANTS
torch.set_num_threads(int(sys.argv[5]))
try:
    from srg.context import RunContext
    run = RunContext.of(sys.argv[2])
except ImportError:  # a checkout from before the run context takes the preset itself
    run = PRESETS.get(sys.argv[2])
train_policy("pickbig", sys.argv[7], VARIANTS.get(sys.argv[1]), run, seed=0,
             out=Path(sys.argv[3]), demo_dir=Path(sys.argv[4]), progress=False, stop_after=int(sys.argv[6]))
"""


def _train(tree: Path, variant: str, preset: str, sim: str, demos: Path, threads: int, steps: int, out: Path,
           batch: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    subprocess.run([sys.executable, "-c", TRAIN, variant, preset, str(out), str(demos), str(threads), str(steps), sim],
                   check=True, cwd=tree, env=env)
    rows = list(csv.DictReader(open(out / "train_log.csv")))
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tree, capture_output=True, text=True).stdout.strip()
    return {"commit": commit, "loss": [float(r["loss"]) for r in rows],
            "seconds_per_step": [round(batch / float(r["samples_per_s"]), 3) for r in rows]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", type=Path, required=True)
    ap.add_argument("--after", type=Path, default=SOURCE)
    ap.add_argument("--demos", type=Path, required=True)
    ap.add_argument("--sim", default="mujoco", help="the simulator the demos are from")
    ap.add_argument("--variants", default="dp,full")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=SOURCE / "results" / "checks" / "train_speedups_same_loss.json")
    args = ap.parse_args()

    from srg.files import write_json_atomic
    from srg.presets import PRESETS

    batch = PRESETS.get(args.preset).policy.batch
    result = {"what": __doc__.split("\n")[0], "preset": args.preset, "steps": args.steps, "threads": args.threads,
              "demos": str(args.demos), "variants": {},
              "sim": args.sim,
              "command": f"python repro/same_loss_curve.py --before DIR --demos DIR --sim {args.sim} "
                         f"--variants {args.variants} --steps {args.steps} --preset {args.preset} "
                         f"--threads {args.threads}"}
    with tempfile.TemporaryDirectory() as tmp:
        for variant in [v for v in args.variants.replace(",", " ").split() if v]:
            runs = {side: _train(tree, variant, args.preset, args.sim, args.demos, args.threads, args.steps,
                                 Path(tmp) / f"{variant}_{side}", batch)
                    for side, tree in (("before", args.before), ("after", args.after))}
            diffs = [abs(a - b) for a, b in zip(runs["before"]["loss"], runs["after"]["loss"])]
            median = lambda xs: sorted(xs)[len(xs) // 2]
            result["variants"][variant] = {
                **runs, "largest_loss_difference": round(max(diffs), 5),
                "first_step_loss_difference": round(diffs[0], 6),
                "median_seconds_per_step": {side: median(r["seconds_per_step"][2:]) for side, r in runs.items()}}
            print(variant, result["variants"][variant]["largest_loss_difference"],
                  result["variants"][variant]["median_seconds_per_step"], file=sys.stderr)
    write_json_atomic(args.out, result)


if __name__ == "__main__":
    main()
