"""Table 1 against the paper's (table1_vs_paper.md): cell by cell, then whether the curves and
the models' ranking follow the paper's (Pearson r and MMRV, with bootstrap intervals over the
trials).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from srg.exposures import EXPOSURES_MS
from srg.layout import SOURCE_ROOT
from srg.report.agreement import (MMRV_TEXT, PEAK_TEXT, R_CORRECTED_TEXT, curve_agreement, measured_peaks, peaks,
                                  peaks_text, r_cells, with_interval)
from srg.report.table import AVG, COLUMNS, METRICS, Table, display_names, ordered_variants, percent
from srg.stats import bootstrap_interval, mmrv, pearson_agreement

PAPER_TABLE = SOURCE_ROOT / "repro" / "paper_table1.csv"


def read_paper_table(path: Path = PAPER_TABLE) -> dict[tuple[str, str, str], dict[str, float]]:
    """(task display name, model display name, metric) -> {column: percent}."""
    with open(path, newline="") as f:
        return {(r["task"], r["model"], r["metric"]): {c: float(r[c]) for c in COLUMNS} for r in csv.DictReader(f)}


def vs_paper_markdown(table: Table, paper: dict) -> str:
    task_name, variant_name, _ = display_names()
    out = [f"# Table 1 against the paper ({table.preset}, {table.sim})", "",
           "Each cell: ours / paper (ours − paper), in %. The paper ran a real robot with 100–150 trials per "
           "exposure; this is a simulated reproduction, so the comparison is of shapes and orderings, not of "
           "exact values.", "",
           "| Task | Model | Metric | " + " | ".join(COLUMNS) + " |", "|" + "---|" * (3 + len(COLUMNS))]
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in METRICS:
                ref = paper.get((task_name(task), variant_name(v), m))
                cells = []
                for col, t in zip(COLUMNS, list(EXPOSURES_MS) + [AVG]):
                    c = table.get(task, v, m, t)
                    ours = None if c is None else c.rate
                    theirs = None if ref is None else ref[col] / 100
                    if ours is None and theirs is None:
                        cells.append("—")
                    elif theirs is None:
                        cells.append(f"{percent(ours)} / —")
                    elif ours is None:
                        cells.append(f"— / {percent(theirs)}")
                    else:
                        cells.append(f"{percent(ours)} / {percent(theirs)} ({percent(ours - theirs, sign=True)})")
                out.append(f"| {task_name(task)} | {variant_name(v)} | {m} | " + " | ".join(cells) + " |")
    return "\n".join(out + [""] + shapes_and_orderings_markdown(table, paper)) + "\n"


def paper_agreement(table: Table, paper: dict) -> dict:
    """How far the models' TSR follows the paper's, beyond the cell-by-cell differences: per model,
    the Pearson r of its ten exposure rates with the paper's (the shape of the curve) and the best
    exposure in each (ours with the share of bootstrap resamples that peak there too); per task,
    the Pearson r and MMRV (the paper as the reference) of the models' AVGs (the ordering). Each
    r observed and corrected for the trials' noise (`srg.stats.pearson_agreement`), the
    corrected r and MMRV with a 95% percentile bootstrap interval over the trials (scenes), which
    every model and exposure share; the paper's numbers are fixed.
    Only models with every exposure of every trial (and a row in the paper) count."""
    task_name, variant_name, _ = display_names()
    out = {"shapes": [], "orderings": []}
    for task in table.tasks:
        models = {}
        for v in ordered_variants(table):
            ref = paper.get((task_name(task), variant_name(v), "TSR"))
            rates = table.trial_rates(task, v)
            if ref is None or rates is None:
                continue
            theirs = np.array([ref[f"{e:g}"] / 100 for e in EXPOSURES_MS])
            models[v] = (rates, theirs, ref[AVG] / 100)
            out["shapes"].append({"task": task, "variant": v, **curve_agreement(rates, theirs),
                                  "peaks": {"here": measured_peaks(rates), "paper": peaks(theirs)}})
        if len(models) < 2 or len({m[0].shape for m in models.values()}) > 1:
            continue
        names = list(models)
        stack = np.stack([models[v][0] for v in names])
        paper_avg = np.array([models[v][2] for v in names])
        avgs = lambda i: stack[:, :, np.asarray(i, int)].mean((1, 2))
        trials = np.arange(stack.shape[2])
        out["orderings"].append({"task": task, "variants": names, "avg": [round(float(a), 4) for a in avgs(trials)],
                                 "paper_avg": paper_avg.tolist(), **pearson_agreement(stack.mean(1), paper_avg),
                                 "mmrv": round(mmrv(paper_avg, avgs(trials)), 3),
                                 "mmrv_ci": bootstrap_interval(lambda i: mmrv(paper_avg, avgs(i)), (trials,))})
    return out


def shapes_and_orderings_markdown(table: Table, paper: dict) -> list[str]:
    task_name, variant_name, _ = display_names()
    agreement = paper_agreement(table, paper)
    out = ["## Shapes and orderings (TSR)", "",
           "Whether the curves and the rankings follow the paper's, whatever the levels. The shape: the Pearson r "
           "of a model's ten exposure rates with the paper's, and the exposure each peaks at. The ordering: per "
           "task, the models by AVG here and in the paper, the Pearson r of the AVGs (with three models or more) "
           "and MMRV (SimplerEnv's mean maximum rank violation, the paper as the reference: per model, the largest "
           "paper AVG gap to a model whose order with it is flipped here, averaged, as a fraction; 0 when the "
           "order agrees). " + R_CORRECTED_TEXT + " " + PEAK_TEXT + " The paper's rates count as exact (its trials are not "
           "published), so its own noise still pulls an r toward 0. " + MMRV_TEXT + " A model of several training "
           "seeds averages them trial by trial, so its intervals leave the seeds' luck out. "
           "Models with every exposure of every trial only.", ""]
    if not agreement["shapes"]:
        return out + ["Not measured yet: no model has every exposure of every trial and a row in the paper."]
    out += ["| Task | Model | r with the paper's curve: corrected [95%] | observed | peak (ms): here / paper |",
            "|---|---|---|---|---|"]
    for x in agreement["shapes"]:
        out.append(f"| {task_name(x['task'])} | {variant_name(x['variant'])} | {r_cells(x)} | "
                   f"{peaks_text(x['peaks'], ('here', 'paper'))} |")
    out += [""]
    if not agreement["orderings"]:
        return out + ["Orderings: not measured yet, no task has two such models."]
    out += ["| Task | here, best first | paper, best first | r of the AVGs: corrected [95%] | observed | MMRV |",
            "|---|---|---|---|---|---|"]
    for x in agreement["orderings"]:
        order = lambda avgs: " > ".join(f"{variant_name(v)} {percent(a)}" for a, v in
                                        sorted(zip(avgs, x["variants"]), key=lambda p: -p[0]))
        out.append(f"| {task_name(x['task'])} | {order(x['avg'])} | {order(x['paper_avg'])} | "
                   f"{r_cells(x)} | {with_interval(x['mmrv'], x['mmrv_ci'], 3)} |")
    return out
