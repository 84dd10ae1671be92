"""`srg report --crosssim`: results/<preset>/crosssim.{md,csv} and crosssim/ (claims.md,
plots/<task>.png), from the simulators' episodes.csv, bounds.csv and pixel files.

What the evidence is and how it is measured: `srg.crosssim`, which runs the simulations. Here:
each model's drop from its own simulator to the other (paired over the trials and training
seeds), whether the simulators rank the variants alike and keep each exposure curve's shape
(Pearson r, MMRV, peaks), how the episodes ended in each, the floors and ceilings, the pixel
differences, the claim that the full model drops least, and Table 1's claims in both simulators
side by side. An undefined statistic is a mark with its reason (`srg.undefined`).
"""

from __future__ import annotations

import csv
import io
import itertools
from fractions import Fraction
from pathlib import Path

import numpy as np

from srg.claims import CLAIMS, NOT_EVALUATED, combine_verdicts
from srg.context import RunContext
from srg.crosssim import PIXEL_EXPOSURE_MS
from srg.files import read_csv, save_figure, write_text_atomic
from srg.layout import Layout
from srg.report.agreement import (MMRV_TEXT, PEAK_TEXT, R_CORRECTED_TEXT, curve_agreement, measured_peaks, peaks_text,
                                  r_cells, with_interval)
from srg.report.render import end_reason_columns, per_episode_text
from srg.report.table import AVG, Table, display_names, ordered_variants, percent, round_half_away
from srg.sim import SIMULATORS
from srg.stats import bootstrap_interval, mmrv, paired_contrast, paired_difference, pearson_agreement
from srg.store import read_rows
from srg.undefined import ONE_TRIAL, finite_or_none, is_defined, mark, with_footnotes


def ranking_agreement(tables: dict[str, object], tasks: list[str], variants: list[str]) -> dict:
    """Pearson r and MMRV between the simulators' same-simulator AVG TSR of the variants, per task
    (r: of three variants or more) and over all (r: every (task, variant, exposure) cell; MMRV:
    the tasks' mean). Each r observed and corrected for the trials' noise
    (`srg.stats.pearson_agreement`), the corrected r and MMRV with a 95% percentile bootstrap
    interval over the trials (scenes) of each task, the same trials in both simulators."""
    a, b = sorted(tables)
    data, used = {}, {}
    for task in tasks:
        mats = {v: (tables[a].trial_rates(task, v), tables[b].trial_rates(task, v)) for v in variants}
        ok = [v for v, (x, y) in mats.items() if x is not None and y is not None and x.shape == y.shape]
        if len(ok) >= 2:
            data[task] = (np.stack([mats[v][0] for v in ok]), np.stack([mats[v][1] for v in ok]))
            used[task] = ok
    if not data:
        return {"reference": a, "other": b, "tasks": {}, "all": None}

    def task_mmrv(xa, xb, idx):
        return mmrv(xa[:, :, idx].mean((1, 2)), xb[:, :, idx].mean((1, 2)))

    out = {"reference": a, "other": b, "tasks": {}}
    for task, (xa, xb) in data.items():  # (variants, exposures, trials)
        full = np.arange(xa.shape[2])
        out["tasks"][task] = {"variants": used[task], **pearson_agreement(xa.mean(1), xb.mean(1)),
                              "mmrv": round(task_mmrv(xa, xb, full), 3),
                              "mmrv_ci": bootstrap_interval(
                                  lambda i: np.nan_to_num(task_mmrv(xa, xb, np.asarray(i, int)), nan=0.0), (full,))}
    order = list(data)

    def mean_mmrv(*idxs):
        return float(np.nanmean([task_mmrv(*data[t], np.asarray(i, int)) for t, i in zip(order, idxs)]))

    cells = lambda k: [data[t][k].reshape(-1, data[t][k].shape[2]) for t in order]  # (variant × exposure, trials)
    samples = tuple(np.arange(data[t][0].shape[2]) for t in order)
    out["all"] = {**pearson_agreement(cells(0), cells(1)), "mmrv": round(mean_mmrv(*samples), 3),
                  "mmrv_ci": bootstrap_interval(mean_mmrv, samples)}
    return out


def curve_shapes(tables: dict[str, object], tasks: list[str], variants: list[str]) -> list[dict]:
    """Per task and variant trained and evaluated in each of the two simulators: the Pearson r of
    its two exposure curves (TSR), paired over the trials, and the exposures each peaks at."""

    a, b = sorted(tables)
    out = []
    for task in tasks:
        for v in variants:
            xa, xb = tables[a].trial_rates(task, v), tables[b].trial_rates(task, v)
            if xa is not None and xb is not None and xa.shape == xb.shape:
                out.append({"task": task, "variant": v, **curve_agreement(xa, xb),
                            "peaks": {a: measured_peaks(xa), b: measured_peaks(xb)}})
    return out


CROSSSIM_FIELDS = ["task", "variant", "train_sim", "eval_sim", "metric", "avg", "low", "high", "trials",
                   "drop", "drop_low", "drop_high"]


def _interval(lo, hi, why: str = ONE_TRIAL) -> str:
    """A difference's interval in points, marked undefined (`srg.undefined`) where there is none."""
    if not is_defined(lo, hi):
        return f"[{mark(why)}]"
    return f"[{percent(lo, sign=True)}, {percent(hi, sign=True)}]"


def drops(tables: dict[tuple[str, str], object], task: str, variant: str, metric: str = "TSR") -> dict:
    """(train_sim, eval_sim) -> (the model's AVG cell there, and for eval ≠ train its drop from
    its own simulator: (d, low, high), paired over the shared trials and training seeds)."""

    out = {}
    for (train, evaluated), table in tables.items():
        cell = table.get(task, variant, metric, AVG)
        if cell is None:
            continue
        drop = None
        if evaluated != train:
            own = tables.get((train, train))
            own_cell = own.get(task, variant, metric, AVG) if own is not None else None
            # a model whose seeds are not all swept in both simulators (a run part-way) has no drop yet
            if own_cell is not None and set(own_cell.estimate.seed_trial_values) == set(cell.estimate.seed_trial_values):
                drop = paired_difference(own_cell.estimate, cell.estimate, same_models=True)
        out[(train, evaluated)] = (cell, drop)
    return out


def full_drops_least(tables, tasks, variants) -> tuple[str, str]:
    """The paper's argument predicts that the full model, whose spatial inputs (depth, the grasp
    prompt) do not depend on how a simulator shades a scene, loses least TSR when moved to the
    other simulator: for every other variant, its drop minus the full model's, paired over the
    trials, is above zero."""

    task_name, variant_name, _ = display_names()
    results = []
    for task in tasks:
        for (train, evaluated) in sorted(k for k in tables if k[0] != k[1]):
            where = f"{task_name(task)} {train}→{evaluated}"
            own, cross = tables.get((train, train)), tables[(train, evaluated)]
            if own is None:
                results.append((NOT_EVALUATED, f"{where}: no rows of {train}'s models in {train}"))
                continue
            cells = {v: (own.get(task, v, "TSR", AVG), cross.get(task, v, "TSR", AVG)) for v in variants}
            if any(c is None for c in cells.get("full", (None, None))):
                results.append((NOT_EVALUATED, f"{where}: no complete {variant_name('full')} model"))
                continue
            others = [v for v in variants if v != "full" and None not in cells[v]]
            if not others:
                results.append((NOT_EVALUATED, f"{where}: no other variant"))
                continue
            fo, fc = cells["full"]
            parts, verdicts = [], []
            for v in others:
                vo, vc = cells[v]
                d, lo, hi = paired_contrast([vo.estimate, vc.estimate, fo.estimate, fc.estimate], [1, -1, -1, 1])
                verdicts.append(NOT_EVALUATED if not is_defined(lo, hi) else "holds" if lo > 0 else "fails" if hi < 0
                                else "inconclusive")
                parts.append(f"{variant_name(v)} {percent(d, sign=True)} {_interval(lo, hi)}")
            verdict = combine_verdicts([(v, "") for v in verdicts])[0]
            results.append((verdict, f"{where}: {variant_name('full')} drops {percent(fo.rate - fc.rate, sign=True)}; "
                                     f"the others' drop minus its: {', '.join(parts)}"))
    return combine_verdicts(results) if results else (NOT_EVALUATED, "no cross-simulator rows")


def _bounds_summary(layout: Layout, preset: str, sims: list[str], split: str) -> dict:
    """(task, source_sim, sim, policy) -> (successes, episodes)."""
    out: dict[tuple, list[int]] = {}
    for sim in sims:
        for r in read_csv(layout.bounds(sim)):
            if r["preset"] != preset or r["split"] != split:
                continue
            k = out.setdefault((r["task"], r["source_sim"], r["sim"], r["policy"]), [0, 0])
            k[0] += int(r["tsr"])
            k[1] += 1
    return {k: tuple(v) for k, v in out.items()}


def _pixels_summary(layout: Layout, tasks: list[str]) -> dict:
    """task -> camera -> (mean nominal MAD, mean exposed MAD, trials)."""
    out = {}
    for task in tasks:
        rows = read_csv(layout.pixels(task))
        for cam in ("front", "wrist"):
            mine = [r for r in rows if r["camera"] == cam]
            if mine:
                out.setdefault(task, {})[cam] = (float(np.mean([float(r["nominal_mad"]) for r in mine])),
                                                 float(np.mean([float(r["exposed_mad"]) for r in mine])), len(mine))
    return out


def plot_crosssim(tables, bounds_by, task: str, variants: list[str], path: Path) -> None:
    """A panel per evaluating simulator: each variant's AVG TSR there when trained there (solid)
    and when trained in the other simulator (hatched), with intervals, and that simulator's
    floor and ceiling as lines named in the legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    task_name, variant_name, _ = display_names()
    evaluated_in = sorted({e for _, e in tables})
    # a panel at least as wide as its legend's longest label ("floor: holds the first action ...")
    panel_inches = max(3.4, 1.5 * len(variants))
    fig, axes = plt.subplots(1, len(evaluated_in), figsize=(1.2 + panel_inches * len(evaluated_in), 5.0),
                             sharey=True, squeeze=False)
    names = [variant_name(v) for v in variants]
    for ax, evaluated in zip(axes[0], evaluated_in):
        pairs = sorted((t for t, e in tables if e == evaluated), key=lambda t: t != evaluated)  # own first
        width = 0.8 / max(1, len(pairs))
        for k, train in enumerate(pairs):
            xs, ys, errs = [], [], [[], []]
            for i, v in enumerate(variants):
                c = tables[(train, evaluated)].get(task, v, "TSR", AVG)
                if c is None:
                    continue
                xs.append(i + (k - (len(pairs) - 1) / 2) * width)
                ys.append(100 * c.rate)
                errs[0].append(100 * (c.rate - c.interval[0]))
                errs[1].append(100 * (c.interval[1] - c.rate))
            own = train == evaluated
            ax.bar(xs, ys, width, yerr=errs, capsize=2, color="C0" if own else "C1", hatch="" if own else "//",
                   edgecolor="white" if own else "0.3", label=f"trained in {train}")
        for (t, source, sim, policy), (k, n) in sorted(bounds_by.items()):
            if t != task or sim != evaluated or not n:
                continue
            style = {"replay": "-", "hold_first": ":"}[policy]
            what = (f"ceiling: {source}'s demos replayed" if policy == "replay"
                    else f"floor: holds the first action ({source}'s demos)")
            ax.axhline(100 * k / n, ls=style, lw=1.2, color="0.2" if source != evaluated else "0.6",
                       label=f"{what}: {percent(Fraction(k, n))}%")
        ax.set_xticks(range(len(variants)), names)
        ax.set_title(f"evaluated in {evaluated}", fontsize=10)
        ax.set_ylim(0, 105)
        ax.grid(axis="y", alpha=0.3)
        # below the axes, where it hides no bar
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2 if panel_inches >= 6 else 1,
                  frameon=False)
    axes[0][0].set_ylabel("AVG TSR (%)")
    save_figure(fig, path, f"{task_name(task)}: each model in its own simulator and in the other",
                "Bars: AVG TSR (the mean of the ten exposures) on the same test trials, with its 95% trial-clustered "
                "interval; hatched: the model trained in the other simulator. Lines: the evaluating simulator's floor "
                "and ceiling (srg bounds).", dpi=120)


def episode_ends_markdown(tables, tasks: list[str], variants: list[str]) -> list[str]:
    """How each model's episodes ended in its own simulator and in the other: the end reasons,
    grasp attempts and closes on air per episode, over all exposures and training seeds."""

    task_name, variant_name, _ = display_names()
    reasons = end_reason_columns(tables.values())
    out = ["## How the episodes ended", "",
           "Each model's episodes over all exposures and training seeds, by end reason, with its grasp attempts and "
           "closes of the gripper on air per episode: what changes when a model moves to the other simulator.", "",
           "| Task | Model | trained→evaluated | episodes | " + " | ".join(reasons)
           + " | attempts / episode | closes on air / episode |", "|" + "---|" * (6 + len(reasons))]
    for task in tasks:
        for v in variants:
            for (train, evaluated), table in sorted(tables.items()):
                counts, load = table.end_reasons.get((task, v)), table.per_episode(task, v)
                if not counts or load is None:
                    continue
                out.append(f"| {task_name(task)} | {variant_name(v)} | {train}→{evaluated} | {load[0]} | "
                           + " | ".join(str(counts.get(r, 0)) for r in reasons) + f" | {per_episode_text(load)} |")
    return out + [""]


def across_simulators(verdicts: dict[str, str]) -> str:
    """What one of Table 1's claims does across the simulators, from its verdict in each."""

    if not verdicts:
        return NOT_EVALUATED
    if len(set(verdicts.values())) == 1:
        return f"{next(iter(verdicts.values()))} in {'both' if len(verdicts) == 2 else 'every simulator'}"
    missing = [sim for sim, v in verdicts.items() if v == NOT_EVALUATED]
    if missing:
        return f"not evaluated in {', '.join(missing)}"
    return "differs: " + ", ".join(f"{v} in {sim}" for sim, v in verdicts.items())


def claims_by_simulator(same: dict[str, object]) -> list[dict]:
    """Every claim of `srg.claims.CLAIMS` checked on each simulator's own table (models trained
    and evaluated there), with what it does across them."""

    out = []
    for i, claim in enumerate(CLAIMS, start=1):
        checked = {sim: claim.check(table) for sim, table in sorted(same.items())}
        out.append({"index": i, "claim": claim.text, "checked": checked,
                    "across": across_simulators({sim: v for sim, (v, _) in checked.items()})})
    return out


def crosssim_report(ctx: RunContext) -> dict:
    """results/<preset>/crosssim.{md,csv} and crosssim/ (claims.md, plots/<task>.png) from the
    simulators' episodes.csv, bounds.csv and pixel files, of the context's split."""
    preset, layout, split = ctx.preset.name, ctx.layout, ctx.split
    rows = {s: [r for r in read_rows(layout.episodes(s)) if r["split"] == split]
            for s in SIMULATORS.names() if layout.episodes(s).exists()}
    sims = sorted(rows)
    # A model trained in a simulator whose own sweep has not written a file yet is still a
    # cross-simulator model: the training simulators come from the rows, not from the files.
    train_sims = sorted(set(sims) | {r["train_sim"] for evaluated in rows.values() for r in evaluated})
    tables = {}
    for train, evaluated in itertools.product(train_sims, sims):
        table = Table(rows[evaluated], preset, evaluated, train_sim=train)
        if table.n_rows:
            tables[(train, evaluated)] = table
    if not any(t != e for t, e in tables):
        raise FileNotFoundError(f"no cross-simulator {split} rows of preset {preset!r} in "
                                f"{', '.join(str(layout.episodes(s)) for s in sims) or 'any episodes.csv'}; run "
                                f"`make crosssim PRESET={preset}` (or `srg eval --train-sim ...`) first")
    tasks = sorted({t for table in tables.values() for t in table.tasks})
    variants = list(dict.fromkeys(v for table in tables.values() for v in ordered_variants(table)))
    bounds_by = _bounds_summary(layout, preset, sims, split)
    pixels = _pixels_summary(layout, tasks)
    same = {s: tables[(s, s)] for s in sims if (s, s) in tables}
    ranking = ranking_agreement(same, tasks, variants) if len(same) == 2 else None
    shapes = curve_shapes(same, tasks, variants) if len(same) == 2 else None

    csv_rows, md = [], [f"# Cross-simulator results ({preset}, {split} split)", "",
                        "Each model trained in one simulator, evaluated in its own and in the other on the same "
                        "trials (scenes). AVG over the ten exposures, % with 95% trial-clustered intervals; the drop "
                        "is own-simulator minus other-simulator, paired over the trials and the training seeds. Floor (`hold_first`: the "
                        "demonstration's first action held) and ceiling (`replay`: the demonstration of the same "
                        "seed, recorded in the source simulator, replayed open loop) per (source → evaluating) "
                        "simulator.", ""]
    if split == "val":
        md += ["**Validation seeds: not held-out results.**", ""]
    if preset == "smoke":
        md += ["**Smoke preset: these numbers mean nothing.**", ""]
    pairs = sorted(tables)
    task_name, variant_name, _ = display_names()  # the markdown names models as Table 1 does; the CSV keeps the keys
    for task in tasks:
        md += [f"## {task_name(task)}", "", "| Variant | " + " | ".join(f"{t}→{e} TSR" for t, e in pairs) + " | "
               + " | ".join(f"drop {t}→{e}" for t, e in pairs if t != e) + " | "
               + " | ".join(f"{t}→{e} GSR" for t, e in pairs) + " |",
               "|---|" + "---|" * (2 * len(pairs) + sum(t != e for t, e in pairs))]
        for v in variants:
            tsr, gsr = drops(tables, task, v, "TSR"), drops(tables, task, v, "GSR")
            if not tsr:
                continue
            line = [variant_name(v)]
            line += [(f"{percent(tsr[p][0].rate)} [{mark(tsr[p][0].undefined)}]" if tsr[p][0].undefined else
                      f"{percent(tsr[p][0].rate)} [{percent(tsr[p][0].interval[0])}, {percent(tsr[p][0].interval[1])}]")
                     if p in tsr else "—" for p in pairs]
            line += [(f"{percent(tsr[p][1][0], sign=True)} {_interval(*tsr[p][1][1:])}" if p in tsr and tsr[p][1] else "—")
                     for p in pairs if p[0] != p[1]]
            line += [percent(gsr[p][0].rate) if p in gsr else "—" for p in pairs]
            md.append("| " + " | ".join(line) + " |")
            for metric, found in (("TSR", tsr), ("GSR", gsr)):
                for (train, evaluated), (cell, drop) in found.items():
                    drop_defined = drop is not None and is_defined(*drop[1:])
                    csv_rows.append({"task": task, "variant": v, "train_sim": train, "eval_sim": evaluated,
                                     "metric": metric, "avg": round(cell.rate, 4),
                                     "low": "" if cell.undefined else round(cell.interval[0], 4),
                                     "high": "" if cell.undefined else round(cell.interval[1], 4),
                                     "trials": cell.estimate.trials,
                                     "drop": "" if drop is None else round(drop[0], 4),
                                     "drop_low": round(drop[1], 4) if drop_defined else "",
                                     "drop_high": round(drop[2], 4) if drop_defined else ""})
        bound_lines = [f"{policy} {source}→{sim}: {percent(k / n)} ({k}/{n})"
                       for (t, source, sim, policy), (k, n) in sorted(bounds_by.items()) if t == task and n]
        md += ["", "Floor and ceiling (TSR): " + ("; ".join(bound_lines) if bound_lines else "not measured"
                                                  f" (`srg bounds --task {task}`)")]
        if task in pixels:
            md += ["Pixels, the two simulators' images of the same scenes (mean absolute difference of 8-bit values, first frames of "
                   f"{next(iter(pixels[task].values()))[2]} test scenes): " + "; ".join(
                       f"{cam} {round_half_away(nom, 1)} noise-free, {round_half_away(exp, 1)} after the sensor model at {PIXEL_EXPOSURE_MS:g} ms"
                       for cam, (nom, exp, _) in pixels[task].items())]
        else:
            md += [f"Pixels: not measured (`srg pixels --task {task}`)"]
        md.append("")
        plot_crosssim(tables, bounds_by, task, variants, layout.crosssim() / "plots" / f"{task}.png")
        md += [f"![{task_name(task)}](crosssim/plots/{task}.png)", ""]
    if ranking is not None:
        md += ["## Do the simulators rank the variants alike?", "",
               f"Each variant trained and evaluated in {ranking['reference']} against the same in {ranking['other']}: "
               "Pearson r of the variants' AVG TSR (of three variants or more: two always correlate ±1; over all, of "
               f"every task, variant and exposure cell), and MMRV (SimplerEnv; the TSR gaps in {ranking['reference']}, "
               "0 when the order agrees; over all, the tasks' mean). " + R_CORRECTED_TEXT + " " + MMRV_TEXT, ""]
        if ranking["tasks"]:
            md += ["| Task | Variants | Pearson r: corrected [95%] | observed | MMRV |", "|---|---|---|---|---|"]
        else:
            md += ["Not measured yet: no task has two variants trained and evaluated in both simulators."]
        for task, r in ranking["tasks"].items():
            md.append(f"| {task_name(task)} | {len(r['variants'])} | {r_cells(r)} "
                      f"| {with_interval(r['mmrv'], r['mmrv_ci'], 3)} |")
        if ranking["all"]:
            a = ranking["all"]
            md.append(f"| all cells | | {r_cells(a)} | {with_interval(a['mmrv'], a['mmrv_ci'], 3)} |")
        md.append("")
    if shapes is not None:
        a, b = sorted(same)
        md += ["## Do the exposure curves keep their shape?", "",
               f"Each variant's ten exposure rates (TSR), trained and evaluated in {a}, against the same in {b}: "
               "Pearson r (the same trials in both), and the exposures each curve peaks at. A high r says that where "
               "the exposure hurts survives the change of simulator, whatever the levels. "
               + (R_CORRECTED_TEXT if ranking is None else "Each r corrected for the trials' noise, with its 95% "
                  "interval, as in the ranking above; the observed r beside it; \"—\": flat within its noise; \"*\": "
                  "clipped at ±1.")
               + " " + PEAK_TEXT, ""]
        if shapes:
            md += [f"| Task | Variant | Pearson r: corrected [95%] | observed | peak (ms): {a} / {b} |",
                   "|---|---|---|---|---|"]
        else:
            md += ["Not measured yet: no variant has every exposure of every trial in both simulators."]
        for x in shapes:
            md.append(f"| {task_name(x['task'])} | {variant_name(x['variant'])} | "
                      f"{r_cells(x)} | {peaks_text(x['peaks'], (a, b))} |")
        md.append("")
    md += episode_ends_markdown(tables, tasks, variants)
    verdict, numbers = full_drops_least(tables, tasks, variants)
    by_sim = claims_by_simulator(same)
    survive = [f"## Table 1's claims in each simulator ({split} split)", "",
               "Each claim of `<sim>/claims.md`, checked on the models trained and evaluated in that simulator "
               "(the numbers behind each verdict are there); the last column says whether the verdict survives "
               "the change of simulator.", "",
               "| # | Claim | " + " | ".join(same) + " | across the simulators |", "|---|---|" + "---|" * (len(same) + 1)]
    survive += [f"| {c['index']} | {c['claim']} | " + " | ".join(f"**{v}**" for v, _ in c["checked"].values())
                + f" | {c['across']} |" for c in by_sim]
    if not same:
        survive = survive[:2] + ["No simulator has rows of models trained in it yet: there is nothing to check.", ""]
    claims = "\n".join([f"# The paper's argument across simulators, checked ({preset}, {split} split)", "",
                        "| # | Claim | Verdict | Numbers |", "|---|---|---|---|",
                        "| 1 | The full model drops least when moved to the other simulator (spatial inputs "
                        f"generalise; Introduction, Method) | **{verdict}** | {numbers} |", "", *survive, ""])
    md += ["## Claim", "", f"The full model drops least: **{verdict}** ({numbers}). See crosssim/claims.md.", "",
           *survive, ""]
    stem = layout.crosssim()
    write_text_atomic(stem.with_suffix(".md"), with_footnotes("\n".join(md)))
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, CROSSSIM_FIELDS)
    writer.writeheader()
    writer.writerows(csv_rows)
    write_text_atomic(stem.with_suffix(".csv"), text.getvalue())
    write_text_atomic(stem / "claims.md", with_footnotes(claims))
    return finite_or_none({"preset": preset, "split": split, "report": str(stem.with_suffix(".md")), "pairs": [list(p) for p in pairs],
            "ranking": ranking, "shapes": shapes, "claim": verdict,
            "table1_claims": [{"claim": c["claim"], "across": c["across"],
                               **{sim: v for sim, (v, _) in c["checked"].items()}} for c in by_sim],
            "bounds": {"/".join(k): v for k, v in bounds_by.items()},
            "pixels": pixels})
