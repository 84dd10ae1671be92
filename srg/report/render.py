"""Table 1 written out: table1.md (with its training seeds, per-object, grasp, end-reason and
provenance sections), table1.csv (the paper's layout), table1_cells.csv, table1_seeds.csv,
table1.tex, and claims.md from the claims' verdicts. An undefined statistic is written as a mark
with its reason (`srg.undefined`), an empty CSV field.
"""

from __future__ import annotations

import csv
import io

from srg.exposures import EXPOSURES_MS
from srg.report.table import (ALL_METRICS, AVG, COLUMNS, GSR_PER_TRIAL, METRICS, UNGRASPED, Cell, Table, _pct,
                              display_names, ordered_variants, percent, round_half_away)
from srg.undefined import mark


def _header(table: Table, description: str | None) -> str:
    tsr = [table.get(t, v, "TSR", e) for t in table.tasks for v in table.variants for e in EXPOSURES_MS]
    n = sorted({int(c.n) for c in tsr if c is not None})
    n_text = f"{n[0]}" if len(n) == 1 else f"{n[0]}–{n[-1]}" if n else "0"
    seeds = sorted({table.seeds(t, v) for t in table.tasks for v in table.variants} - {0})
    seeds_text = "/".join(map(str, seeds)) or "0"
    split = {"test": "the **test** seeds, which nothing was chosen on",
             "val": "the **validation** seeds, which presets, defaults and probes were chosen on: not a held-out "
                    "result"}[table.split]
    lines = [f"Preset `{table.preset}`, simulator `{table.sim}`" + (f": {description}" if description else "."),
             "",
             f"{table.n_rows} episodes on {split}; n = {n_text} episodes per TSR cell (over its training seeds); "
             f"{seeds_text} training seed(s) per model. Values in %; AVG is the mean of the ten exposures. Every "
             "exposure and variant runs on the same trials (scenes), so the AVG's 95% interval resamples trials, "
             "not episodes (a delete-one-trial jackknife, with the training seed as the outer level where there are "
             "several; `srg/stats.py`); a single exposure's is Wilson's, for GSR at its attempts' effective size "
             "with an episode's attempts as one cluster. — marks a cell with no episodes (or, for GSR, no grasp "
             "attempt). Every cell's n and interval: `table1_cells.csv`."]
    if table.v1:
        lines += ["", "**First measurement protocol:** these rows predate the validation/test split (their seeds are "
                      "today's validation range) and count every closing of the gripper as a grasp attempt, judged "
                      "at first contact; they are not comparable with today's GSR."]
    if table.preset == "smoke":
        lines += ["", "**Smoke preset: these numbers mean nothing.** They prove that the pipeline runs end to end."]
    return "\n".join(lines)


def _avg_text(c: Cell | None) -> str:
    if c is None:
        return "—"
    if c.undefined:
        return f"{percent(c.rate)} [{mark(c.undefined)}]"
    return f"{percent(c.rate)} [{percent(c.interval[0])}–{percent(c.interval[1])}]"


def table_markdown(table: Table, description: str | None = None) -> str:
    task_name, variant_name, _ = display_names()
    out = [f"# Table 1 — TSR and GSR across exposures ({table.sim})", "", _header(table, description), "",
           "| Task | Model | Metric | " + " | ".join(f"{c} ms" if c != AVG else c for c in COLUMNS) + " |",
           "|" + "---|" * (3 + len(COLUMNS))]
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in METRICS:
                cells = [_pct(table.get(task, v, m, t)) for t in EXPOSURES_MS]
                out.append(f"| {task_name(task)} | {variant_name(v)} | {m} | " + " | ".join(cells)
                           + f" | {_avg_text(table.get(task, v, m, 'AVG'))} |")
    return "\n".join(out) + "\n\n" + seeds_markdown(table) + targets_markdown(table) + grasps_markdown(table) + "\n" \
        + end_reasons_markdown(table) + "\n" + ungrasped_markdown(table) + "\n" + recordings_markdown(table) + "\n" + provenance_markdown(table)


def targets_markdown(table: Table) -> str:
    """Per object asked for, for the tasks whose trials ask for different ones (PickCup's
    cups, the few-shot ones marked; PickGoods' items): TSR and GSR over all exposures. Empty
    when no task has more than one."""
    from srg.tasks import TASKS

    task_name, variant_name, _ = display_names()
    tasks = [t for t in table.tasks if len(set(table.targets.get(t, {}).values())) > 1]
    if not tasks:
        return ""
    out = ["## By target object", "",
           "Each model on the trials that ask for one object, over all its exposures (mean of the exposures' rates, "
           "trial-clustered 95% intervals). *few-shot*: training saw it in only a few demonstrations.", "",
           "| Task | Model | object | trials | TSR | GSR |", "|---|---|---|---|---|---|"]
    for task in tasks:
        few_shot = set(TASKS.get(task).few_shot) if task in TASKS else set()
        targets = table.targets[task]
        order = list(dict.fromkeys(targets[t] for t in sorted(targets)))
        for v in ordered_variants(table):
            if (task, v) not in table.outcomes:
                continue
            for target in order:
                n = sum(1 for name in targets.values() if name == target)
                label = f"{target} *few-shot*" if target in few_shot else target
                out.append(f"| {task_name(task)} | {variant_name(v)} | {label} | {n} | "
                           f"{_avg_text(table.by_target(task, v, 'TSR', target))} | "
                           f"{_avg_text(table.by_target(task, v, 'GSR', target))} |")
    return "\n".join(out) + "\n\n"


def seeds_markdown(table: Table) -> str:
    """For the models trained with several seeds: each training's AVG, their range, and the
    spread between trainings that the pooled interval carries (σ_seed: the seeds' standard
    deviation beyond what the trials' noise explains, from the same two-way decomposition as the
    interval; 0 when the seeds differ no more than resampling the trials would make them).
    Empty when every model has one training."""
    task_name, variant_name, _ = display_names()
    models = [(t, v) for t in table.tasks for v in ordered_variants(table) if table.seeds(t, v) > 1]
    if not models:
        return ""
    out = ["## Training seeds", "",
           "How much one training run's luck moves an AVG: each training seed's AVG (its own trial-clustered 95% "
           "interval, on the same trials), the range between the seeds, and σ_seed, the between-seed standard "
           "deviation beyond the trials' noise that the pooled AVG's interval includes.", "",
           "| Task | Model | Metric | " + "per seed AVG | range (points) | σ_seed (points) | pooled AVG |",
           "|---|---|---|---|---|---|---|"]
    for task, v in models:
        for m in METRICS:
            per_seed = {seed: table.seed_cell(task, v, m, seed) for seed in table.train_seeds(task, v)}
            pooled = table.get(task, v, m, AVG)
            done = [c.rate for c in per_seed.values() if c is not None]
            spread = percent(max(done) - min(done)) if len(done) > 1 else "—"
            sigma = "—" if pooled is None or pooled.estimate is None else \
                percent((pooled.estimate.var_seed * pooled.seeds) ** 0.5)
            seeds = "; ".join(f"{seed}: {_avg_text(c)}" for seed, c in per_seed.items())
            out.append(f"| {task_name(task)} | {variant_name(v)} | {m} | {seeds} | {spread} | {sigma} | "
                       f"{_avg_text(pooled)} |")
    return "\n".join(out) + "\n\n"


def seeds_csv(table: Table) -> str:
    """Every training seed's AVG per model and metric (one row per seed, all models)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["task", "variant", "metric", "train_seed", "avg", "successes", "trials", "low", "high"])
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in ALL_METRICS:
                for seed in table.train_seeds(task, v):
                    c = table.seed_cell(task, v, m, seed)
                    if c is None:
                        w.writerow([task, v, m, seed, "", "", "", "", ""])
                    else:
                        w.writerow([task, v, m, seed, f"{c.rate:.4f}", int(c.k), int(c.n), *c.bound_text()])
    return buf.getvalue()


def grasps_markdown(table: Table) -> str:
    task_name, variant_name, _ = display_names()
    out = ["## Grasps", "",
           "Over all exposures: GSR as in the table (successful grasps / attempts), the per-trial GSR (episodes with "
           "a successful grasp / episodes with an attempt), attempts and closes of the gripper on air per episode.",
           "", "| Task | Model | GSR AVG | GSR per trial AVG | attempts / episode | closes on air / episode |",
           "|---|---|---|---|---|---|"]
    for task in table.tasks:
        for v in ordered_variants(table):
            load = table.per_episode(task, v)
            if load is None:
                continue
            out.append(f"| {task_name(task)} | {variant_name(v)} | {_avg_text(table.get(task, v, 'GSR', 'AVG'))} | "
                       f"{_avg_text(table.get(task, v, GSR_PER_TRIAL, 'AVG'))} | {per_episode_text(load)} |")
    return "\n".join(out) + "\n"


def per_episode_text(load: tuple[int, float, float | None]) -> str:
    """`Table.per_episode`'s attempts and closes on air as two markdown cells."""
    _, attempts, air = load
    return f"{attempts:.2f} | {'—' if air is None else f'{air:.2f}'}"


def end_reason_columns(tables) -> list[str]:
    """The end reasons the tables' episodes have, in the tasks' order (END_REASONS), then any other."""
    from srg.tasks import END_REASONS

    seen = {reason for table in tables for counts in table.end_reasons.values() for reason in counts}
    return [r for r in END_REASONS if r in seen] + sorted(seen - set(END_REASONS))


def provenance_markdown(table: Table) -> str:
    task_name, variant_name, _ = display_names()
    out = ["## Where the rows came from", "",
           "Per model and training seed: its rows, the commits they were swept at (rows), the model hashes "
           "(policy checkpoint and the perception weights it reads), and the rows swept from uncommitted code.", "",
           "| Task | Model | seed | rows | commits | models | demo recording | rows from uncommitted code |",
           "|---|---|---|---|---|---|---|---|"]
    order = {v: i for i, v in enumerate(ordered_variants(table))}
    for m in sorted(table.provenance(), key=lambda m: (m["task"], order.get(m["variant"], 99), m["train_seed"])):
        commits = ", ".join(f"`{c}` ({n})" for c, n in m["commits"].items())
        models = ", ".join(f"`{c}` ({n})" for c, n in m["checkpoints"].items())
        recordings = ", ".join(f"`{c}` ({n})" for c, n in m["recordings"].items())
        dirty = f"**{m['dirty_rows']}**" if m["dirty_rows"] else "0"
        out.append(f"| {task_name(m['task'])} | {variant_name(m['variant'])} | {m['train_seed']} | {m['rows']} | "
                   f"{commits} | {models} | {recordings} | {dirty} |")
    return "\n".join(out) + "\n"


def recordings_text(table: Table, task: str, variants) -> str | None:
    """"⚠ ..." naming the models of `task` by the demo recording they learnt from, where they
    learnt from more than one; None where they share one."""
    task_name, variant_name, _ = display_names()
    groups = table.recording_groups(task, variants)
    if len(groups) < 2:
        return None
    return f"⚠ {task_name(task)}: " + "; ".join(f"{', '.join(variant_name(v) for v in vs)} `{rec}`"
                                                for rec, vs in groups.items())


def recordings_markdown(table: Table) -> str:
    """## Demo recordings: a task whose models learnt from different recordings of its demos,
    whose comparisons therefore compare recordings too."""
    marks = [m for task in table.tasks if (m := recordings_text(table, task, ordered_variants(table)))]
    text = ("Each model's trainings learnt from one recording of the demos (its digest, "
            "`srg.data.demos.recording_digest`; per seed in the provenance below). A comparison between models of "
            "different recordings compares the recordings too: two recordings of one commit need not be the same "
            "data.")
    if not marks:
        return f"## Demo recordings\n\n{text} Every task's models here learnt from one recording.\n"
    return f"## Demo recordings\n\n{text} Models of different recordings:\n\n" + "\n".join(f"- {m}" for m in marks) + "\n"


def ungrasped_markdown(table: Table) -> str:
    """## Successes without a grasp success: per model, why its successful episodes record no
    successful grasp (`srg.report.table.UNGRASPED`)."""
    task_name, variant_name, _ = display_names()
    out = ["## Successes without a grasp success", "",
           "Successful episodes of each model with no successful grasp, by why: an attempt made with another strategy "
           "than the task's (lifted all the same), one that slipped in the hand or was dropped before the lift, "
           "attempts never decided (the task succeeded before the grasp's lift, or the gripper let go), no attempt, "
           "or rows from before these were counted.", "",
           "| Task | Model | successes | without a grasp success | " + " | ".join(UNGRASPED) + " |",
           "|" + "---|" * (4 + len(UNGRASPED))]
    for task in table.tasks:
        for v in ordered_variants(table):
            why = table.ungrasped_successes.get((task, v))
            if why:
                done = sum(k for cells in table.outcomes[(task, v)]["TSR"].values() for k, _ in cells.values())
                out.append(f"| {task_name(task)} | {variant_name(v)} | {done} | {sum(why.values())} | "
                           + " | ".join(str(why[w]) for w in UNGRASPED) + " |")
    return "\n".join(out) + "\n"


def end_reasons_markdown(table: Table) -> str:
    task_name, variant_name, _ = display_names()
    reasons = end_reason_columns([table])
    out = ["## How the episodes ended", "", "Episodes of each model over all its exposures, by end reason.", "",
           "| Task | Model | episodes | " + " | ".join(reasons) + " |", "|" + "---|" * (3 + len(reasons))]
    for task in table.tasks:
        for v in ordered_variants(table):
            counts = table.end_reasons.get((task, v))
            if counts:
                out.append(f"| {task_name(task)} | {variant_name(v)} | {sum(counts.values())} | "
                           + " | ".join(str(counts.get(r, 0)) for r in reasons) + " |")
    return "\n".join(out) + "\n"


def table_csv(table: Table) -> str:
    task_name, variant_name, _ = display_names()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["task", "model", "metric"] + COLUMNS)
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in METRICS:
                w.writerow([task_name(task), variant_name(v), m]
                           + [_pct(table.get(task, v, m, t), 1).replace("—", "") for t in list(EXPOSURES_MS) + [AVG]])
    return buf.getvalue()


def cells_csv(table: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    # n_eff: the sample size the interval is computed at. A cell of several training seeds is the
    # mean of the seeds' rates (each training one draw of the model): successes and trials are
    # the seeds' totals, per_seed each seed's counts ("seed:k/n") at an exposure, or its mean over
    # the exposures in AVG (the mean of the row's ten exposure cells).
    w.writerow(["task", "variant", "metric", "exposure_ms", "rate", "successes", "trials", "wilson_low", "wilson_high",
                "n_eff", "train_seeds", "per_seed"])
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in ALL_METRICS:
                for t in list(EXPOSURES_MS) + [AVG]:
                    c = table.get(task, v, m, t)
                    label = t if t == AVG else f"{t:g}"
                    if c is None:
                        w.writerow([task, v, m, label, "", "", "", "", "", "", table.seeds(task, v), ""])
                        continue
                    if t == AVG:
                        per_seed = ";".join(f"{seed}:{'' if s is None else round_half_away(s.rate, 6)}"
                                            for seed in table.train_seeds(task, v)
                                            for s in [table.seed_cell(task, v, m, seed)])
                    else:
                        per_seed = ";".join(f"{seed}:{k}/{n}" for seed, (k, n) in table.seed_counts(task, v, m, t).items())
                    w.writerow([task, v, m, label, round_half_away(c.rate, 4), int(c.k), int(c.n), *c.bound_text(),
                                "" if c.undefined else round_half_away(c.n_eff, 2), c.seeds, per_seed])
    return buf.getvalue()


def table_tex(table: Table) -> str:
    task_name, variant_name, _ = display_names()
    variants = ordered_variants(table)
    lines = [r"\begin{table*}[t]", r"\centering", r"\small",
             r"\begin{tabular}{lll" + "r" * len(COLUMNS) + "}", r"\toprule",
             r"Task & Model & Metric & " + " & ".join(COLUMNS) + r" \\", r"\midrule"]
    for i, task in enumerate(table.tasks):
        for j, v in enumerate(variants):
            for k, m in enumerate(METRICS):
                first = (r"\multirow{%d}{*}{%s}" % (2 * len(variants), task_name(task))) if j == 0 and k == 0 else ""
                model = (r"\multirow{2}{*}{%s}" % variant_name(v).replace("+", r"+")) if k == 0 else ""
                cells = [_pct(table.get(task, v, m, t)).replace("—", "--") for t in list(EXPOSURES_MS) + [AVG]]
                lines.append(f"{first} & {model} & {m} & " + " & ".join(cells) + r" \\")
        lines.append(r"\bottomrule" if i == len(table.tasks) - 1 else r"\midrule")
    caption = (f"TSR and GSR (\\%) across exposure (ms), preset \\texttt{{{table.preset}}}, simulator "
               f"\\texttt{{{table.sim}}}, regenerated from episodes.csv. AVG is the mean over the ten exposures.")
    if table.preset == "smoke":
        caption += " Smoke preset: the numbers mean nothing."
    lines += [r"\end{tabular}", r"\caption{" + caption + "}", r"\end{table*}"]
    return "\n".join(lines) + "\n"


def perception_markdown(tasks: list[str]) -> str:
    """A section linking each task's perception figure (`plot_perception`), where it has one."""
    if not tasks:
        return ""
    task_name, _, _ = display_names()
    return "\n".join(["", "## Perception", "",
                      "The depth student and the grasp detector on held-out demonstration frames at each exposure "
                      "(`srg perception eval`; the numbers are in `<task>/perception_{depth,grasp}.csv`).", "",
                      "\n\n".join(f"![{task_name(t)} perception](plots/perception_{t}.png)" for t in tasks)]) + "\n"


def claims_markdown(table: Table, claims) -> str:
    task_name, variant_name, _ = display_names()
    out = [f"# The paper's claims about Table 1, checked ({table.preset}, {table.sim}, {table.split} split)", "",
           "Each claim is a check in `srg/claims.py`. Verdicts: **holds** (the 95% interval supports it), "
           "**fails** (the interval contradicts it), **inconclusive** (the intervals overlap), **not evaluated** "
           "(its task or variants have no complete results here, or the rows give no interval: see its mark). A claim about several tasks or variants fails "
           "on one part that fails; else it is not evaluated while a part is not, inconclusive while a part is, "
           "and holds when every part does. Differences are paired over the shared trials. "
           "Seeds: the training seeds behind each model the verdict reads. A model of one training seed has no "
           "seed part in its interval, so a verdict that reads one is about that trained model, not about training "
           "it again: a comparison of a model of several seeds with a model of one counts the first's training luck "
           "only (table1.md's training seeds section shows how far the seeds moved the models trained several "
           "times). Demo recordings: \"one\" where the models a verdict reads learnt from one recording of the "
           "demos; else the models by recording (⚠), whose comparison compares the recordings too.", ""]
    if table.split == "val":
        out += ["**Validation seeds: these verdicts are not held-out results.**", ""]
    if table.preset == "smoke":
        out += ["**Smoke preset: these verdicts mean nothing.**", ""]
    out += ["| # | Claim (paper) | Verdict | Numbers | Seeds | Demo recordings |", "|---|---|---|---|---|---|"]
    for i, claim in enumerate(claims, 1):
        table.touched.clear()
        verdict, numbers = claim.check(table)
        read = sorted(m for m in table.touched if table.seeds(*m))
        by_task = {t: ", ".join(f"{variant_name(v)} {table.seeds(t, v)}" for tt, v in read if tt == t)
                   for t in dict.fromkeys(t for t, _ in read)}
        seeds = "; ".join(f"{task_name(t)}: {models}" for t, models in by_task.items()) or "—"
        across = [m for t in by_task if (m := recordings_text(table, t, [v for tt, v in read if tt == t]))]
        out.append(f"| {i} | {claim.text} | **{verdict}** | {numbers} | {seeds} | {'; '.join(across) or 'one'} |")
    return "\n".join(out) + "\n"
