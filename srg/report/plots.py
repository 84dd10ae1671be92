"""The report's figures: plots/<task>.png (a panel per model and metric, against the paper's)
and plots/perception_<task>.png (the perception models' held-out curves).
"""

from __future__ import annotations

from pathlib import Path

from srg.exposures import EXPOSURES_MS
from srg.files import read_csv, save_figure
from srg.report.table import AVG, METRICS, Table, _pct, display_names, ordered_variants, percent


def plot_task(table: Table, task: str, paper: dict, path: Path) -> None:
    """Small multiples: a column per model and a row per metric, each panel with two curves
    (this simulation with its per-exposure interval, and the paper's) and this AVG, so that no
    panel holds more lines than a reader follows; the caption says what the bands are."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task_name, variant_name, _ = display_names()
    variants = [v for v in ordered_variants(table) if (task, v) in table.outcomes]
    fig, axes = plt.subplots(len(METRICS), len(variants), figsize=(2.9 * len(variants) + 0.8, 6.4),
                             sharex=True, sharey=True, squeeze=False)
    for col, v in enumerate(variants):
        for row, m in enumerate(METRICS):
            ax = axes[row][col]
            pts = [(t, c) for t in EXPOSURES_MS if (c := table.get(task, v, m, t)) is not None]
            if pts:
                xs = [t for t, _ in pts]
                ax.fill_between(xs, [100 * c.interval[0] for _, c in pts], [100 * c.interval[1] for _, c in pts],
                                color="C0", alpha=0.18, lw=0)
                ax.plot(xs, [100 * c.rate for _, c in pts], "o-", color="C0", lw=1.8, ms=3.5,
                        label=f"{table.sim} (95% band)")
            avg = table.get(task, v, m, AVG)
            if avg is not None:
                ax.axhline(100 * avg.rate, color="C0", ls=":", lw=1.2, label=f"{table.sim} AVG")
            ref = paper.get((task_name(task), variant_name(v), m))
            if ref is not None:
                ax.plot(list(EXPOSURES_MS), [ref[f"{t:g}"] for t in EXPOSURES_MS], "--", color="0.35", lw=1.2,
                        label="paper")
            title = f"{variant_name(v)} {m}: AVG {_pct(avg)}"
            if ref is not None and AVG in ref:
                title += f" (paper {percent(ref['AVG'] / 100)})"
            ax.set_title(title, fontsize=9)
            ax.set_ylim(-3, 103)
            ax.grid(alpha=0.3)
            # 160 and 170 ms sit 10 ms apart on a 10-170 axis: rotated labels keep them apart
            ax.set_xticks(list(EXPOSURES_MS), [f"{t:g}" for t in EXPOSURES_MS], rotation=90, fontsize=7)
            if row == len(METRICS) - 1:
                ax.set_xlabel("exposure (ms)", fontsize=8)
            if col == 0:
                ax.set_ylabel(f"{m} (%)")
    band = ("Wilson, TSR at the episodes, GSR at its attempts' effective size with an episode's attempts as one "
            "cluster")
    if any(table.seeds(task, v) > 1 for v in variants):
        band += ("; for a model of several training seeds, its seeds pooled with the seed as the outer level, as in "
                 "the AVG, so the band includes how much one training run's luck moves the rate")
    save_figure(fig, path, f"{task_name(task)}, {table.sim}, preset {table.preset}",
                f"Solid: this simulation; band: its 95% interval at each exposure ({band}); dotted: its AVG, the "
                "mean of the ten exposures; dashed: the paper's Table 1. Missing points: no episodes (or, for GSR, "
                "no attempt) at that exposure.", legend=axes[0][0].get_legend_handles_labels())


def plot_perception(sim: str, preset: str, task: str, depth_csv: Path | None, grasp_csv: Path | None,
                    path: Path) -> None:
    """The perception models' held-out curves across exposure (`srg perception eval`): the
    depth student's AbsRel per camera, and the detector's detection rate and prompts within
    tolerance (with the student's depth and with the oracle's)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srg.perception.evaluate import ANGLE_TOLERANCE_DEG, POSITION_TOLERANCE_M

    task_name, _, _ = display_names()
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    if depth_csv is not None:
        rows = read_csv(depth_csv)
        for i, camera in enumerate(sorted({r["camera"] for r in rows})):
            pts = sorted((float(r["exposure_ms"]), float(r["abs_rel"])) for r in rows if r["camera"] == camera)
            left.plot(*zip(*pts), "o-", color=f"C{i}", ms=3.5, label=f"{camera} camera")
        left.legend(fontsize=8)
    left.set_title("depth student: AbsRel (lower is better)", fontsize=9)
    if grasp_csv is not None:
        rows = sorted(read_csv(grasp_csv), key=lambda r: float(r["exposure_ms"]))
        xs = [float(r["exposure_ms"]) for r in rows]
        for i, (key, label) in enumerate((("detection_rate", "detected"),
                                          ("within_tol", "prompt within tolerance"),
                                          ("within_tol_oracle_depth", "within tolerance, oracle depth"))):
            if rows and key in rows[0]:
                right.plot(xs, [100 * float(r[key]) for r in rows], "o-", color=f"C{i + 2}", ms=3.5, label=label)
        right.set_ylim(-3, 103)
        right.legend(fontsize=8)
    right.set_title("grasp detector on held-out demo frames (%)", fontsize=9)
    left.set_ylim(bottom=0)
    for ax in (left, right):
        ax.set_xticks(list(EXPOSURES_MS), [f"{t:g}" for t in EXPOSURES_MS], rotation=90, fontsize=7)
        ax.set_xlabel("exposure (ms)")
        ax.grid(alpha=0.3)
    save_figure(fig, path, f"{task_name(task)} perception, {sim}, preset {preset}",
                "Held-out demonstration frames (the episodes after the training fraction) through the sensor model "
                "at each exposure (`srg perception eval`). AbsRel: mean |estimate − true| / true depth. Within "
                f"tolerance: the prompt's grasp point within {100 * POSITION_TOLERANCE_M:g} cm of the labelled box's (at true depth) and its "
                f"angle within {ANGLE_TOLERANCE_DEG:g}°, lifted to 3D with the student's depth (or the renderer's).")
