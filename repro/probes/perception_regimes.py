"""Perception trained on nominal frames against the ablation trained on the test exposures.

    python repro/probes/perception_regimes.py --root DIR [--run] [--sims mujoco,pybullet] [--task pickbig]
        [--presets cpu,cpu-exposure-sweep] [--first-camera-at eccb5aa] [--out results/checks/perception_regimes]

With `--run`, first runs `srg pipeline perception` under `--root` for the `cpu` preset (the depth
student and the grasp detector train on the demos' nominal 100 ms frames with AugFusion) and for
`cpu-exposure-sweep` (the same, but every training frame goes through the sensor model at an
exposure drawn from 8-190 ms: the range the sweep tests). Stages already done are skipped.
`--presets` compares other presets the same way (cpu,cpu-perception-bf16: the forward precision;
cpu,cpu-shared-perception: models per task against one of each over all tasks' demos). Each
series carries its models' logged training seconds (the cost).

Then reads both presets' perception results from `--root`, and with `--first-camera-at COMMIT`
the first camera model's as that commit held them in results/cpu/<sim>/<task>/ (PickBig; trained
on the exposure sweep before the shutter and the 12-bit sensor; eccb5aa is the last commit with
them there, and the summaries committed before it read them from the tree, which their
commands leave implicit), and writes to `--out`: copies of the CSVs and JSONs, summary.json
(front and wrist depth AbsRel, detector within-tolerance and centre error per exposure, each
series' training regime and commits) and curves.png.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

SOURCE = Path(__file__).resolve().parents[2]
LABELS = {"cpu": "nominal (100 ms frames)", "cpu-exposure-sweep": "exposure_sweep (8-190 ms frames)",
          "cpu-shared-perception": "nominal, one model over all tasks' demos"}


def _label(preset_name: str) -> str:
    from srg.presets import PRESETS

    p = PRESETS.get(preset_name).perception
    return LABELS.get(preset_name, f"{preset_name} ({p.training_images}, {p.precision} forward)")
AT_MS = (10, 100, 170)


def _files_at(commit: str, folder: Path, out: Path) -> Path:
    """The perception files of `folder` (in this checkout) as `commit` held them, copied to `out`."""
    from srg.provenance import file_at

    out.mkdir(parents=True, exist_ok=True)
    relative = folder.relative_to(SOURCE).as_posix()
    for kind in ("depth", "grasp"):
        for ext in ("csv", "json"):
            name = f"perception_{kind}.{ext}"
            try:
                (out / name).write_bytes(file_at(commit, f"{relative}/{name}", SOURCE))
            except FileNotFoundError as e:
                sys.exit(f"perception_regimes: {e}")
    return out


def _series(results: Path, label: str, runs: Path | None = None, known_regime: str | None = None) -> dict:
    """One preset's perception results of one (sim, task), as curves over exposure. The models'
    training records come from the eval JSON, else from the run folder `runs` (evaluations
    before the JSON carried them), else the regime is `known_regime`."""
    depth_rows = list(csv.DictReader(open(results / "perception_depth.csv")))
    grasp_rows = list(csv.DictReader(open(results / "perception_grasp.csv")))
    meta = {k: json.loads((results / f"perception_{k}.json").read_text()) for k in ("depth", "grasp")}

    def curve(rows, value, **where):
        return {int(r["exposure_ms"]): float(r[value]) for r in rows if all(r[k] == v for k, v in where.items())}

    models, models_from = {**meta["depth"].get("models", {}), **meta["grasp"].get("models", {})}, "the eval JSON"
    if not models and runs is not None and runs.is_dir():
        models = {f.stem: json.loads(f.read_text()) for f in sorted(runs.glob("*.json"))
                  if f.stem in ("depth_student", "grasp_detector")}
        models_from = str(runs)
    preset = depth_rows[0]["preset"]
    if models:
        regime = "/".join(sorted({m.get("training_images", "exposure_sweep") for m in models.values()}))
        regime_from = f"the models' training records ({models_from})"
        train_commits = sorted({m["provenance"]["git_commit"] for m in models.values()})
    else:
        regime, regime_from, train_commits = known_regime, "known: no training records kept", []
    train_seconds = {}
    for model in ("depth_student", "grasp_detector"):
        log = runs / f"{model}_train_log.csv" if runs is not None else None
        if log is not None and log.exists():
            train_seconds[model] = float(list(csv.DictReader(open(log)))[-1]["seconds"])
    return {"label": label, "preset": preset, "training_images": regime, "training_images_from": regime_from,
            "train_seconds": train_seconds,
            "train_commits": train_commits, "eval_commit": meta["depth"]["provenance"]["git_commit"],
            "depth_abs_rel_front": curve(depth_rows, "abs_rel", camera="front"),
            "depth_abs_rel_wrist": curve(depth_rows, "abs_rel", camera="wrist"),
            "grasp_within_tol": curve(grasp_rows, "within_tol"),
            "grasp_centre_err_mm": curve(grasp_rows, "centre_err_mm"),
            "grasp_within_tol_oracle_depth": curve(grasp_rows, "within_tol_oracle_depth")}


PANELS = (("depth_abs_rel_front", "depth AbsRel, front camera"), ("depth_abs_rel_wrist", "depth AbsRel, wrist camera"),
          ("grasp_within_tol", "detector: grasps within tolerance"))
FIRST_CAMERA = "first camera, exposure_sweep"  # the label's start; the commit it was read at follows
STYLE = {"nominal (100 ms frames)": ("C0", "o-"), "exposure_sweep (8-190 ms frames)": ("C3", "s-"),
         FIRST_CAMERA: ("0.5", "x--")}
OTHER_STYLES = (("C2", "^-"), ("C1", "d-"), ("C4", "v-"))


def plot(summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srg.exposures import EXPOSURES_MS
    from srg.files import atomic_path

    sims = list(summary["sims"])
    fig, axes = plt.subplots(len(sims), len(PANELS), figsize=(4.2 * len(PANELS), 3.3 * len(sims)), squeeze=False)
    for row, sim in zip(axes, sims):
        for ax, (key, title) in zip(row, PANELS):
            others = iter(OTHER_STYLES)
            for s in summary["sims"][sim]:
                color, style = STYLE.get(s["label"].split(" (results/cpu")[0]) or next(others)
                xs = sorted(s[key])
                ax.plot(xs, [s[key][t] for t in xs], style, color=color, label=s["label"], lw=1.6, ms=4)
            ax.set_title(f"{sim} {summary['task']}: {title}", fontsize=9)
            ax.set_xticks(list(EXPOSURES_MS), [f"{t:g}" for t in EXPOSURES_MS], rotation=45, fontsize=7)
            ax.axvline(100, color="k", lw=0.6, alpha=0.4)
            ax.grid(alpha=0.3)
            if key == "grasp_within_tol":
                ax.set_ylim(-0.03, 1.03)
        row[0].set_ylabel("AbsRel (lower is better)")
        row[-1].set_ylabel("share of frames (higher is better)")
    for ax in axes[-1]:
        ax.set_xlabel("exposure (ms); the line marks the nominal 100 ms", fontsize=8)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=len(names), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, required=True, help="the root the perception pipelines ran under")
    ap.add_argument("--run", action="store_true", help="run `srg pipeline perception` for both presets first")
    ap.add_argument("--sims", default="mujoco,pybullet")
    ap.add_argument("--task", default="pickbig")
    ap.add_argument("--presets", default="cpu,cpu-exposure-sweep", help="the presets compared")
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--first-camera-at", default=None, metavar="COMMIT",
                    help="add the first camera model's series, as results/cpu held it at COMMIT (eccb5aa; PickBig)")
    ap.add_argument("--out", type=Path, default=SOURCE / "results" / "checks" / "perception_regimes")
    args = ap.parse_args()
    sims = [s for s in args.sims.replace(",", " ").split() if s]
    presets = [p for p in args.presets.replace(",", " ").split() if p]

    from srg.files import write_json_atomic
    from srg.layout import Layout

    if args.run:
        for preset in presets:
            subprocess.run([sys.executable, "-m", "srg", "pipeline", "perception", "--preset", preset, "--sims",
                            ",".join(sims), "--tasks", args.task, "--cores", str(args.cores), "--root",
                            str(args.root)], check=True, cwd=SOURCE)

    from srg.presets import PRESETS

    summary = {"what": __doc__.split("\n")[0], "task": args.task, "presets": presets, "sims": {},
               "command": f"python repro/probes/perception_regimes.py --root DIR --run --sims {','.join(sims)} "
                          f"--task {args.task} --presets {','.join(presets)}"
                          + (f" --first-camera-at {args.first_camera_at}" if args.first_camera_at else "")}
    for sim in sims:
        series = []
        for preset in presets:
            layout = Layout(preset, args.root)
            results = layout.perception_results(sim, args.task, "depth").parent
            runs = layout.perception(sim, PRESETS.get(preset).perception_tasks(args.task))
            series.append(_series(results, _label(preset), runs=runs,
                                  known_regime=PRESETS.get(preset).perception.training_images))
            copy = args.out / preset / sim / args.task
            copy.mkdir(parents=True, exist_ok=True)
            for f in sorted(results.glob("perception_*")):
                shutil.copyfile(f, copy / f.name)
        if args.first_camera_at:
            first = _files_at(args.first_camera_at, Layout("cpu", SOURCE).perception_results(sim, args.task, "depth").parent,
                              args.out / f"first_camera_{sim}")
            series.append(_series(first, f"{FIRST_CAMERA} (results/cpu at {args.first_camera_at})",
                                  known_regime="exposure_sweep"))
        summary["sims"][sim] = series
    summary["at_10_100_170_ms"] = {
        sim: {s["label"]: {k: [round(s[k][t], 4) for t in AT_MS] for k, _ in PANELS + (("grasp_centre_err_mm", ""),)}
              for s in series} for sim, series in summary["sims"].items()}
    keys = [k for k, _ in PANELS] + ["grasp_within_tol_oracle_depth", "grasp_centre_err_mm"]
    summary["mean_over_exposures"] = {
        sim: {s["label"]: {**{k: round(sum(s[k].values()) / len(s[k]), 4) for k in keys if s[k]},
                           "train_seconds": s["train_seconds"], "train_commits": s["train_commits"]}
              for s in series} for sim, series in summary["sims"].items()}
    args.out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(args.out / "summary.json", summary)
    plot(summary, args.out / "curves.png")
    print(json.dumps(summary["at_10_100_170_ms"], indent=1))


if __name__ == "__main__":
    main()
