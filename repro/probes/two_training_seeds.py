"""Two training seeds of one variant, swept and reported as one pooled model.

    python repro/probes/two_training_seeds.py [--preset smoke] [--variant dp] [--trials 2] [--root DIR]

Records the demos, trains the variant with training seeds 0 and 1, sweeps both on the
validation seeds (`--split val`: a check, not a table) at the ten exposures, and reports.
Copies the episodes, table and claims to results/checks/<preset>_two_training_seeds/ with a
summary.json: the seed count the report shows, each seed's AVG TSR and the pooled one with
its interval and variance parts (the seed part is the spread between the two trainings beyond
what the trials' noise explains). Every step is an `srg` command, as a user would type it.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

SOURCE = Path(__file__).resolve().parents[2]


def srg(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "srg", *args], check=True, cwd=SOURCE)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="smoke")
    ap.add_argument("--variant", default="dp")
    ap.add_argument("--task", default="pickbig")
    ap.add_argument("--sim", default="mujoco")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--root", type=Path, default=None, help="scratch root (default: a temporary folder)")
    args = ap.parse_args()

    from srg.files import write_json_atomic
    from srg.layout import Layout
    from srg.provenance import provenance
    from srg.report.table import Table
    from srg.store import read_rows

    root = args.root or Path(tempfile.mkdtemp(prefix="srg-two-seeds-"))
    at = ["--task", args.task, "--sim", args.sim, "--preset", args.preset, "--root", str(root)]
    srg("demos", *at)
    for seed in ("0", "1"):
        srg("train", *at, "--variant", args.variant, "--train-seed", seed)
        srg("eval", *at, "--variant", args.variant, "--train-seed", seed, "--split", "val", "--trials",
            str(args.trials), "--workers", "2")
    srg("report", "--preset", args.preset, "--sim", args.sim, "--split", "val", "--root", str(root))

    layout = Layout(args.preset, root)
    rows = read_rows(layout.episodes(args.sim))
    table = Table([r for r in rows if r["split"] == "val"], args.preset, args.sim)
    pooled = table.get(args.task, args.variant, "TSR", "AVG")
    per_seed = {}
    for seed in (0, 1):
        alone = Table([r for r in rows if r["train_seed"] == str(seed)], args.preset, args.sim)
        per_seed[seed] = round(alone.get(args.task, args.variant, "TSR", "AVG").rate, 4)
    out = SOURCE / "results" / "checks" / f"{args.preset}_two_training_seeds"
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(layout.episodes(args.sim), out / "episodes.csv")
    for name in ("table1.md", "claims.md", "table1_cells.csv"):
        shutil.copy(layout.report(args.sim, "val") / name, out / name)
    summary = {"preset": args.preset, "task": args.task, "sim": args.sim, "variant": args.variant, "split": "val",
               "trials": args.trials, "seeds_shown": table.seeds(args.task, args.variant),
               "avg_tsr_by_seed": per_seed, "avg_tsr_pooled": round(pooled.rate, 4),
               "interval": [round(v, 4) for v in pooled.interval], "var_trial": pooled.estimate.var_trial,
               "var_seed": pooled.estimate.var_seed, "df": round(pooled.estimate.df, 2),
               "checkpoints": sorted({r["checkpoint"] for r in rows}),
               "command": "python repro/probes/two_training_seeds.py " + " ".join(sys.argv[1:]),
               "provenance": provenance(preset=args.preset, variant=args.variant)}
    write_json_atomic(out / "summary.json", summary)
    print(json.dumps({k: v for k, v in summary.items() if k != "provenance"}))


if __name__ == "__main__":
    main()
