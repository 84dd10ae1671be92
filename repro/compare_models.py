"""Two evaluated models side by side on the trials they share: which of two presets' choices to keep.

    python repro/compare_models.py --a cpu/mujoco/pickbig/dp --b cpu-multitask/mujoco/pickbig/dp \
        --split val --exposures 100 --out results/checks/multitask/pickbig_dp.json

A model is preset/sim/task/variant[/train_seed]: its rows of one split in that preset's
episodes file (`srg eval --split val --exposures 100 --preset ...`), and the training log of its
run folder (`Layout.policy_run`, through `Preset.training_tasks`). Writes, over the exposures
asked for: each model's TSR and GSR with Wilson 95% intervals, the paired TSR difference on the
shared trials (`srg.stats.paired_difference`) and the exact McNemar test on the trials where
exactly one succeeded (scipy's binomial test), each model's TSR per target object where the task's
trials ask for several, and what each training cost (`srg.train.logged_training`). Nothing here
chooses: the choice and its reasons go in the issue note, made on validation rows only.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def model_rows(spec: str, split: str, exposures: list[float], layout_root: Path | None = None) -> tuple[dict, list]:
    """(the model's key and run folder, its rows of `split` at `exposures`) for `spec`."""
    from srg.exposures import canonical_exposures
    from srg.layout import Layout
    from srg.presets import PRESETS
    from srg.store import model_key, read_rows
    from srg.store import model_rows as rows_of
    from srg.train import logged_training

    parts = spec.split("/")
    if len(parts) not in (4, 5):
        raise SystemExit(f"a model is preset/sim/task/variant[/train_seed], got {spec!r}")
    preset_name, sim, task, variant = parts[:4]
    seed = int(parts[4]) if len(parts) == 5 else 0
    preset = PRESETS.get(preset_name)
    layout = Layout(preset_name, layout_root) if layout_root else Layout(preset_name)
    wanted = set(canonical_exposures(exposures))
    rows = [r for r in rows_of(read_rows(layout.episodes(sim)), model_key(task, sim, variant, preset_name,
                                                                          train_seed=seed))
            if r["split"] == split and float(r["exposure_ms"]) in wanted]
    run = layout.policy_run(sim, preset.training_tasks(task), variant, seed)
    return {"model": spec, "run": str(run), "training": logged_training(run)}, rows


def compare(a_rows: list[dict], b_rows: list[dict]) -> dict:
    """Both models' rates on their shared (exposure, trial) cells, and the paired difference."""
    from scipy.stats import binomtest

    from srg.report.table import Table
    from srg.stats import estimate, paired_difference, wilson

    key = lambda r: (float(r["exposure_ms"]), int(r["trial"]))
    a, b = {key(r): r for r in a_rows}, {key(r): r for r in b_rows}
    shared = sorted(set(a) & set(b))
    if not shared:
        raise SystemExit("the two models share no (exposure, trial) cell: sweep both on the same split and exposures")
    out = {"cells": len(shared)}
    exposures = sorted({e for e, _ in shared})
    estimates = {}
    for name, rows in (("a", a), ("b", b)):
        tsr = sum(int(rows[c]["tsr"]) for c in shared)
        attempts = sum(int(rows[c]["grasp_attempts"]) for c in shared)
        grasps = sum(int(rows[c]["grasp_successes"]) for c in shared)
        out[name] = {"tsr": tsr / len(shared), "tsr_k": tsr, "tsr_wilson95": wilson(tsr, len(shared)),
                     "gsr": grasps / attempts if attempts else None, "grasp_attempts": attempts,
                     "grasp_successes": grasps}
        cells = {c: (int(rows[c]["tsr"]), 1) for c in shared}
        estimates[name] = estimate({0: cells}, exposures)
        table = Table([rows[c] for c in shared], rows[shared[0]]["preset"], rows[shared[0]]["sim"])
        task, variant = rows[shared[0]]["task"], rows[shared[0]]["variant"]
        targets = sorted(set(table.targets.get(task, {}).values()))
        if len(targets) > 1:
            out[name]["tsr_by_target"] = {t: round(table.by_target(task, variant, "TSR", t).rate, 4) for t in targets}
    d, lo, hi = paired_difference(estimates["a"], estimates["b"])
    only_a = sum(int(a[c]["tsr"]) > int(b[c]["tsr"]) for c in shared)
    only_b = sum(int(b[c]["tsr"]) > int(a[c]["tsr"]) for c in shared)
    out["tsr_difference_a_minus_b"] = {"value": d, "interval95": [lo, hi]}
    out["successes_only_under"] = {"a": only_a, "b": only_b}
    out["mcnemar_exact_p"] = binomtest(only_a, only_a + only_b).pvalue if only_a + only_b else 1.0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--a", required=True, help="preset/sim/task/variant[/train_seed]")
    ap.add_argument("--b", required=True, help="preset/sim/task/variant[/train_seed]")
    ap.add_argument("--split", default="val", choices=("val", "test"))
    ap.add_argument("--exposures", default="100", help="comma-separated milliseconds")
    ap.add_argument("--root", type=Path, default=None, help="the layout root (default: SRG_ROOT or the checkout)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()

    from srg.files import write_json_atomic
    from srg.provenance import provenance

    exposures = [float(v) for v in args.exposures.split(",")]
    (info_a, rows_a), (info_b, rows_b) = (model_rows(m, args.split, exposures, args.root) for m in (args.a, args.b))
    result = {"a": info_a, "b": info_b, "split": args.split, "exposures_ms": exposures,
              "comparison": compare(rows_a, rows_b), "provenance": provenance(a=args.a, b=args.b, split=args.split)}
    write_json_atomic(args.out, result)
    print(json.dumps(result["comparison"]))


if __name__ == "__main__":
    main()
