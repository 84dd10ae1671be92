"""Two commits' training step, measured alternately on the same demos, so that the shared host's
drift reaches both (a speed-up's figure from two runs minutes apart carries that drift).

    python repro/probes/train_step_ab.py --before DIR --after DIR --demos DIR [--variants dp,full]
        [--rounds 3] [--steps 8] [--threads 2] [--out results/checks/train_layout/alternating.json]

`--before` and `--after` are checkouts (`git worktree add DIR <commit>`). Each round runs, per
variant, a fresh process of each checkout: `setup_training` at the cpu preset, two untimed
steps, then `--steps` timed steps of `PolicyTraining.step` with its phase clock. Writes every
round's median step and phases, and per variant the median over rounds of after / before.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

STEP = """
import json, statistics, sys, time, torch
import srg
assert srg.__file__.startswith(sys.argv[5]), srg.__file__
from pathlib import Path
from srg.presets import PRESETS
from srg.train import setup_training
from srg.training_kit import PhaseClock
from srg.variants import VARIANTS
variant, demos, steps, threads = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
run = setup_training(VARIANTS.get(variant), PRESETS.get("cpu"), demos)
torch.set_num_threads(threads)
for i in range(2):
    run.step(i)
clock, times = PhaseClock(), []
for i in range(steps):
    t0 = time.perf_counter()
    run.step(2 + i, clock)
    times.append(time.perf_counter() - t0)
print(json.dumps({"step_s": statistics.median(times), "phases_s": {k: v / steps for k, v in clock.seconds.items()}}))
"""


def _commit(tree: Path) -> str:
    return subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=True)
    ap.add_argument("--after", type=Path, required=True)
    ap.add_argument("--demos", type=Path, required=True)
    ap.add_argument("--variants", default="dp,full")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/checks/train_layout/alternating.json"))
    args = ap.parse_args()
    trees = {"before": args.before.resolve(), "after": args.after.resolve()}
    variants = args.variants.split(",")
    rounds = []
    for r in range(args.rounds):
        record = {}
        for v in variants:
            for name, tree in trees.items():
                env = {**os.environ, "PYTHONPATH": str(tree)}
                # cwd: `python -c` puts the working directory first on sys.path
                out = subprocess.run([sys.executable, "-c", STEP, v, str(args.demos), str(args.steps), str(args.threads), str(tree)],
                                     env=env, cwd=tree, capture_output=True, text=True, check=True).stdout
                record.setdefault(v, {})[name] = json.loads(out.strip().splitlines()[-1])
                print(r, v, name, round(record[v][name]["step_s"], 3), flush=True)
        rounds.append(record)
    summary = {}
    for v in variants:
        ratios = sorted(rd[v]["after"]["step_s"] / rd[v]["before"]["step_s"] for rd in rounds)
        summary[v] = {"after_over_before": round(ratios[len(ratios) // 2], 3),
                      "before_step_s": [round(rd[v]["before"]["step_s"], 4) for rd in rounds],
                      "after_step_s": [round(rd[v]["after"]["step_s"], 4) for rd in rounds]}
    result = {"what": __doc__.splitlines()[0], "command": " ".join(["python", "repro/probes/train_step_ab.py", *sys.argv[1:]]),
              "commits": {k: _commit(t) for k, t in trees.items()}, "threads": args.threads, "steps": args.steps,
              "summary": summary, "rounds": rounds}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
