"""Does running the encoder's convolutions in bfloat16 at inference change what a policy does?

    python repro/probes/inference_precision_check.py --checkpoint runs/cpu/pybullet/pickbig/full/checkpoint.pt \
        --variant full --sim pybullet --trials 20 --out results/checks/inference_precision/full.json

The sweep's own episode (`srg.rollout.run_episode`, `PolicyRunner`) on the validation trials at one
exposure (100 ms unless told), each trial run twice from the same seeds: once with every graph in
float32, once in the precision the policy trained in (`DiffusionPolicy.freeze_for_inference`).
Writes each trial's outcome under both, both TSRs with their Wilson intervals, and the exact
McNemar test on the discordant trials (scipy's binomial test): the change passes where the
bfloat16 TSR lies within the float32 one's interval.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--variant", required=True, help="the variant file the checkpoint was trained as")
    ap.add_argument("--task", default="pickbig")
    ap.add_argument("--sim", default="pybullet")
    ap.add_argument("--exposure", type=float, default=100.0)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)  # as a sweep worker

    from scipy.stats import binomtest

    from srg.context import trial_seed
    from srg.env import make_env
    from srg.files import write_json_atomic
    from srg.provenance import provenance
    from srg.rollout import PolicyRunner, run_episode
    from srg.stats import wilson
    from srg.tasks import TASKS
    from srg.train import load_policy
    from srg.variants import VARIANTS

    config = json.loads((args.checkpoint.parent / "config.json").read_text())
    image_size = tuple(config["preset"]["sim"][k] for k in ("image_height", "image_width"))
    env = make_env(args.task, args.sim, image_size=image_size)
    policy = load_policy(args.checkpoint)
    precisions = ("fp32", policy.trained_precision)
    if precisions[1] == "fp32":
        raise SystemExit(f"{args.checkpoint} trained in float32: nothing to compare")
    runners = {p: PolicyRunner(VARIANTS.get(args.variant), load_policy(args.checkpoint), TASKS.get(args.task),
                               args.checkpoint.parent.parent / "perception", precision=p) for p in precisions}
    trials = []
    for trial in range(args.trials):
        seed = trial_seed(trial, "val")  # a check chooses nothing on test seeds
        row = {"trial": trial, "seed": seed}
        for p, runner in runners.items():
            outcome = run_episode(env, runner, seed, args.exposure)
            row[p] = {k: outcome[k] for k in ("tsr", "grasp_attempts", "grasp_successes", "steps", "end_reason")}
        trials.append(row)
        print(trial, {p: row[p]["tsr"] for p in precisions}, flush=True)
    n = len(trials)
    tsr = {p: sum(int(t[p]["tsr"]) for t in trials) for p in precisions}
    only = {p: sum(int(t[p]["tsr"]) and not int(t[q]["tsr"]) for t in trials) for p, q in (precisions, precisions[::-1])}
    discordant = sum(only.values())
    fp32_interval = wilson(tsr["fp32"], n)
    result = {
        "checkpoint": str(args.checkpoint), "variant": args.variant, "task": args.task, "sim": args.sim,
        "split": "val", "exposure_ms": args.exposure, "trials": n,
        "tsr": {p: tsr[p] / n for p in precisions},
        "tsr_wilson95": {p: [round(x, 4) for x in wilson(tsr[p], n)] for p in precisions},
        "successes_only_under": only,
        "mcnemar_exact_p": binomtest(only["fp32"], discordant).pvalue if discordant else 1.0,
        "within_fp32_interval": fp32_interval[0] <= tsr[precisions[1]] / n <= fp32_interval[1],
        "per_trial": trials,
        "provenance": provenance(checkpoint=str(args.checkpoint), trained_in=config["provenance"]["git_commit"]),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(args.out, result)
    print(json.dumps({k: result[k] for k in ("tsr", "tsr_wilson95", "successes_only_under", "mcnemar_exact_p",
                                             "within_fp32_interval")}))


if __name__ == "__main__":
    main()
