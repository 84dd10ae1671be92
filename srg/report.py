"""`srg report`: Table 1, its comparison with the paper, plots and claim checks, computed from
results/<preset>/<sim>/episodes.csv alone.

    srg report --preset cpu --sim mujoco [--split test|val]

A table is made of one split's rows (test by default; val's report goes to val/) and of one
measurement protocol. Cells (task, variant, metric, exposure): TSR = successful episodes /
episodes; GSR = sum of successful grasps / sum of grasp attempts (the paper's formula), and
beside it the per-trial GSR (episodes with a successful grasp / episodes with an attempt) and
closes on air per episode. A model's training seeds are pooled. A cell of one exposure and one
seed has Wilson's 95% interval at its episodes (TSR) or at its attempts' clustered effective
size (GSR, `clustered_n_eff`: an episode's attempts are one cluster). AVG (the mean of the ten
exposures, missing unless all ten are there), cells pooled over exposures or seeds, and the
differences the claims use have the trial-clustered intervals of `srg.stats`: every variant
and exposure runs on the same trials, so the trial is what is resampled, and the training seed
above it. A cell with no episodes is missing ("—"), never zero; so is a GSR with no attempt.
Rows of models trained in another simulator (cross-sim) are left to their own report.

Writes table1.md (with each training seed's AVG where a model has several, the grasp detail,
end reasons and, per model, the commits and models its rows came from), table1.csv (the
paper's layout, percent), table1_cells.csv (every cell with n, interval and seeds),
table1_seeds.csv (every training seed's AVG), table1.tex, table1_vs_paper.md (cell by cell,
then whether the curves and the models' ranking follow the paper's: Pearson r and MMRV),
plots/<task>.png (a panel per model and metric, against the paper's),
plots/perception_<task>.png (the perception models' held-out curves, where `srg perception
eval` wrote them) and claims.md, each to a temporary file renamed into place.

Any number of trials, training seeds and exposures makes a report: a statistic the rows cannot
give (an interval from one trial, a correlation of flat rates, the peak of a flat curve) is
written as undefined, its reason in a footnote (`srg.undefined`), and an empty CSV field.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from srg.camera import EXPOSURES_MS
from srg.files import read_csv, save_figure, write_text_atomic
from srg.layout import SOURCE_ROOT, Layout
from srg.stats import (Estimate, bootstrap_interval, clustered_n_eff, estimate, mmrv, paired_difference,
                       peak_support, pearson_agreement, wilson)
from srg.store import StoreError, duplicate_cells, is_v1, read_rows
from srg.undefined import (FEW_POINTS, FLAT_CURVE, FLAT_RATES, ONE_TRIAL, ONE_TRIAL_BOOTSTRAP, finite_or_none,
                           is_defined, mark, with_footnotes)

METRICS = ("TSR", "GSR")
PAPER_TABLE = SOURCE_ROOT / "repro" / "paper_table1.csv"


# ------------------------------------------------------------------------------ the table

# Per-trial GSR, reported beside the table's: episodes with a successful grasp / episodes with
# an attempt, as the paper's human judges scored trials.
GSR_PER_TRIAL = "GSR per trial"
ALL_METRICS = METRICS + (GSR_PER_TRIAL,)


def _outcome(row: dict, metric: str) -> tuple[int, int]:
    """(successes, attempts) that one episode adds to a metric."""
    if metric == "TSR":
        return int(row["tsr"]), 1
    attempts, grasped = int(row["grasp_attempts"]), int(row["grasp_successes"])
    if metric == "GSR":
        return grasped, attempts
    return int(grasped > 0), int(attempts > 0)


@dataclass(frozen=True)
class Cell:
    """One number of the table: its rate, 95% interval, the counts behind it (pooled over
    exposures and seeds), the sample size its interval is at, and its training seeds."""

    rate: float
    interval: tuple[float, float]
    k: float  # successes: episodes (TSR) or grasps (GSR)
    n: float  # episodes or grasp attempts
    n_eff: float
    seeds: int
    estimate: Estimate | None = None  # the clustered estimate behind it, for paired differences

    @classmethod
    def of(cls, est: Estimate, k: float, n: float) -> "Cell":
        return cls(est.value, est.interval, k, n, est.n_eff, est.seeds, est)

    @property
    def undefined(self) -> str | None:
        """Why the cell has no interval (`srg.undefined`), or None when it has one."""
        if is_defined(*self.interval):
            return None
        return (self.estimate.undefined if self.estimate is not None else None) or ONE_TRIAL

    def bound_text(self, digits: int = 4) -> tuple[str, str]:
        """The interval's two ends as CSV fields: empty where it is undefined."""
        if self.undefined:
            return "", ""
        return f"{self.interval[0]:.{digits}f}", f"{self.interval[1]:.{digits}f}"


class Table:
    """Cells of one (preset, sim, split): `get(task, variant, metric, exposure)` -> Cell or None;
    exposure "AVG" for the row mean.

    A cell of one exposure of one training seed is Wilson's interval at its episodes (TSR) or at
    its attempts' clustered effective size (GSR). AVG cells, cells pooled over exposures or over
    several training seeds, and every difference use the trial-clustered estimate of
    `srg.stats` (the seed as the outer level)."""

    def __init__(self, rows: list[dict], preset: str, sim: str, train_sim: str | None = None):
        """The rows of models trained in `train_sim` (default: `sim` itself; another simulator
        for the cross-simulator report) and evaluated in `sim`."""
        self.preset, self.sim, self.train_sim = preset, sim, train_sim or sim
        rows = [r for r in rows if r["preset"] == preset and r["sim"] == sim and r["train_sim"] == self.train_sim]
        splits = sorted({r["split"] for r in rows})
        if len(splits) > 1:
            raise StoreError(f"rows of the splits {', '.join(splits)} in one table of {preset}/{sim}: a table is made "
                             "of one split (`srg report --split`)")
        protocols = {is_v1(r) for r in rows}
        if len(protocols) > 1:
            raise StoreError(f"{preset}/{sim}: rows of the first measurement protocol (no air_closes; GSR judged at "
                             "first contact) beside rows of today's; a table holds one protocol: sweep the old models "
                             "again (`srg eval --fresh`) or report them from their own file")
        self.split = splits[0] if splits else None
        self.v1 = protocols == {True}
        self.rows = rows
        self.n_rows = len(rows)
        # (task, variant) -> metric -> training seed -> {(exposure, trial): (successes, attempts)}
        self.outcomes: dict[tuple[str, str], dict[str, dict[int, dict]]] = {}
        self.end_reasons: dict[tuple[str, str], dict[str, int]] = {}  # (task, variant) -> reason -> episodes
        self.air_closes: dict[tuple[str, str], list[int]] = {}
        # task -> trial -> the object the trial asks for (tasks whose episodes name one; the
        # rows of a one-target task leave it empty)
        self.targets: dict[str, dict[int, str]] = {}
        for r in rows:
            if r["target"]:
                self.targets.setdefault(r["task"], {})[int(r["trial"])] = r["target"]
            model = (r["task"], r["variant"])
            reasons = self.end_reasons.setdefault(model, {})
            reasons[r["end_reason"]] = reasons.get(r["end_reason"], 0) + 1
            cell = (float(r["exposure_ms"]), int(r["trial"]))
            for metric in ALL_METRICS:
                by_seed = self.outcomes.setdefault(model, {}).setdefault(metric, {})
                by_seed.setdefault(int(r["train_seed"]), {})[cell] = _outcome(r, metric)
            if not is_v1(r):
                self.air_closes.setdefault(model, []).append(int(r["air_closes"]))
        self.tasks = sorted({t for t, _ in self.outcomes})
        self.variants = sorted({v for _, v in self.outcomes})
        self.touched: set[tuple[str, str]] = set()  # models read since it was last cleared (claims' seed counts)
        self._cache: dict[tuple, Cell | None] = {}

    def per_episode(self, task: str, variant: str) -> tuple[int, float, float | None] | None:
        """(episodes, grasp attempts per episode, closes on air per episode) of a model over all
        its exposures and training seeds; closes on air are None for first-protocol rows, and the
        whole is None for a model without episodes."""
        outcomes = self.outcomes.get((task, variant))
        episodes = sum(len(cells) for cells in outcomes["TSR"].values()) if outcomes else 0
        if not episodes:
            return None
        attempts = sum(a for cells in outcomes["GSR"].values() for _, a in cells.values())
        air = self.air_closes.get((task, variant))
        return episodes, attempts / episodes, (sum(air) / len(air) if air else None)

    def seeds(self, task: str, variant: str) -> int:
        return len(self.outcomes.get((task, variant), {}).get("TSR", {}))

    def _cells(self, task, variant, metric, exposures) -> dict[int, dict]:
        by_seed = self.outcomes.get((task, variant), {}).get(metric, {})
        return {seed: {c: v for c, v in cells.items() if c[0] in exposures} for seed, cells in by_seed.items()}

    def get(self, task: str, variant: str, metric: str, exposure) -> Cell | None:
        if exposure == "AVG":
            return self.pooled(task, variant, metric, EXPOSURES_MS)
        return self._cell(task, variant, metric, (float(exposure),))

    def pooled(self, task: str, variant: str, metric: str, exposures) -> Cell | None:
        """The mean over `exposures` of the per-exposure rates (all must be there), averaged
        over training seeds, with its trial-clustered interval."""
        return self._cell(task, variant, metric, tuple(float(e) for e in exposures))

    def _cell(self, task, variant, metric, exposures: tuple[float, ...]) -> Cell | None:
        self.touched.add((task, variant))
        key = (task, variant, metric, exposures)
        if key not in self._cache:
            self._cache[key] = self._make_cell(task, variant, metric, exposures)
        return self._cache[key]

    def _make_cell(self, task, variant, metric, exposures) -> Cell | None:
        by_seed = self._cells(task, variant, metric, exposures)
        est = estimate(by_seed, exposures) if by_seed else None
        if est is None:
            return None
        outcomes = [v for cells in by_seed.values() for v in cells.values()]
        k, n = sum(s for s, _ in outcomes), sum(a for _, a in outcomes)
        if len(exposures) > 1 or len(by_seed) > 1:
            return Cell.of(est, k, n)
        # one exposure of one training: Wilson at its episodes, or at the attempts' clustered size
        n_eff = n if metric != "GSR" else clustered_n_eff(
            k, n, sum(s * s for s, _ in outcomes), sum(a * s for s, a in outcomes), sum(a * a for _, a in outcomes))
        return Cell(k / n, wilson(k / n * n_eff, n_eff), k, n, n_eff, 1, est)

    def seed_cell(self, task: str, variant: str, metric: str, seed: int, exposures=EXPOSURES_MS) -> Cell | None:
        """One training seed's mean over `exposures` (all must be there), with its trial-clustered
        interval: what a reproduction with that one training would have reported."""
        exposures = tuple(float(e) for e in exposures)
        key = (task, variant, metric, exposures, "seed", seed)
        if key not in self._cache:  # table1.md and table1_seeds.csv both read it
            cells = self._cells(task, variant, metric, exposures).get(seed)
            est = estimate({seed: cells}, exposures) if cells else None
            self._cache[key] = None if est is None else \
                Cell.of(est, sum(k for k, _ in cells.values()), sum(n for _, n in cells.values()))
        return self._cache[key]

    def train_seeds(self, task: str, variant: str) -> list[int]:
        return sorted(self.outcomes.get((task, variant), {}).get("TSR", {}))

    def by_target(self, task: str, variant: str, metric: str, target: str) -> Cell | None:
        """A model's rate on the trials that ask for `target` (one cup, one item), pooled over the
        exposures the model was swept at, with the trial-clustered interval."""
        trials = {t for t, name in self.targets.get(task, {}).items() if name == target}
        by_seed = {seed: {c: v for c, v in cells.items() if c[1] in trials}
                   for seed, cells in self.outcomes.get((task, variant), {}).get(metric, {}).items()}
        exposures = sorted({c[0] for cells in by_seed.values() for c in cells})
        est = estimate(by_seed, exposures) if exposures else None
        if est is None:
            return None
        outcomes = [v for cells in by_seed.values() for v in cells.values()]
        return Cell.of(est, sum(k for k, _ in outcomes), sum(n for _, n in outcomes))

    def trial_rates(self, task: str, variant: str):
        """(exposures, trials) TSR of a model, each trial's outcome averaged over the training
        seeds: the matrix a bootstrap over the trials (scenes) resamples the columns of. None
        unless every seed has every exposure of every trial."""
        by_seed = self.outcomes.get((task, variant), {}).get("TSR", {})
        if not by_seed:
            return None
        trials = sorted({i for cells in by_seed.values() for _, i in cells})
        out = np.zeros((len(EXPOSURES_MS), len(trials)))
        for cells in by_seed.values():
            for a, e in enumerate(EXPOSURES_MS):
                for b, i in enumerate(trials):
                    if (float(e), i) not in cells:
                        return None
                    out[a, b] += cells[(float(e), i)][0] / len(by_seed)
        return out

    def difference(self, task: str, a: str, b: str, metric: str = "TSR", exposures="AVG") -> tuple | None:
        """(a's cell, b's cell, a − b, low, high): the paired difference over the shared trials;
        None when either has no complete cell."""
        exposures = EXPOSURES_MS if exposures == "AVG" else exposures
        ca, cb = self.pooled(task, a, metric, exposures), self.pooled(task, b, metric, exposures)
        if ca is None or cb is None:
            return None
        return (ca, cb, *paired_difference(ca.estimate, cb.estimate))

    def provenance(self) -> list[dict]:
        """Per model (task, variant, training seed): its rows, the commits and checkpoints they
        came from, and how many came from uncommitted code."""
        out: dict[tuple, dict] = {}
        for r in self.rows:
            m = out.setdefault((r["task"], r["variant"], int(r["train_seed"])),
                               {"task": r["task"], "variant": r["variant"], "train_seed": int(r["train_seed"]),
                                "rows": 0, "commits": {}, "checkpoints": {}, "dirty_rows": 0})
            m["rows"] += 1
            commit = r["git_commit"]
            m["commits"][commit.split("+")[0][:12]] = m["commits"].get(commit.split("+")[0][:12], 0) + 1
            m["checkpoints"][r["checkpoint"]] = m["checkpoints"].get(r["checkpoint"], 0) + 1
            m["dirty_rows"] += commit.endswith("+dirty")
        return [out[k] for k in sorted(out)]


# --------------------------------------------------------------------------------- layout


def display_names():
    """(task name, model name, the paper's variant order): the names Table 1 prints for registry keys."""
    from srg.tasks import TASKS
    from srg.variants import PAPER_ORDER, VARIANTS

    def task_name(t):
        return TASKS.get(t).display_name if t in TASKS else t

    def variant_name(v):
        return VARIANTS.get(v).display_name if v in VARIANTS else v

    return task_name, variant_name, PAPER_ORDER


def ordered_variants(table: Table) -> list[str]:
    """The paper's five in its order, then any other variant with results, by name."""
    from srg.variants import in_paper_order

    return in_paper_order(table.variants)


COLUMNS = [f"{t:g}" for t in EXPOSURES_MS] + ["AVG"]


def percent(x: float | None, digits: int = 0) -> str:
    """A rate in percent, as every report writes it: "—" where there is none (missing, NaN)."""
    return "—" if x is None or x != x else f"{100 * x:.{digits}f}"


def _pct(c: Cell | None, digits: int = 0) -> str:
    return percent(None if c is None else c.rate, digits)


_write = write_text_atomic


def _header(table: Table, preset_obj) -> str:
    tsr = [table.get(t, v, "TSR", e) for t in table.tasks for v in table.variants for e in EXPOSURES_MS]
    n = sorted({int(c.n) for c in tsr if c is not None})
    n_text = f"{n[0]}" if len(n) == 1 else f"{n[0]}–{n[-1]}" if n else "0"
    seeds = sorted({table.seeds(t, v) for t in table.tasks for v in table.variants} - {0})
    seeds_text = "/".join(map(str, seeds)) or "0"
    split = {"test": "the **test** seeds, which nothing was chosen on",
             "val": "the **validation** seeds, which presets, defaults and probes were chosen on: not a held-out "
                    "result"}[table.split]
    lines = [f"Preset `{table.preset}`, simulator `{table.sim}`" + (f": {preset_obj.description}" if preset_obj else "."),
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
        return f"{100 * c.rate:.0f} [{mark(c.undefined)}]"
    return f"{100 * c.rate:.0f} [{100 * c.interval[0]:.0f}–{100 * c.interval[1]:.0f}]"


def table_markdown(table: Table, preset_obj=None) -> str:
    task_name, variant_name, _ = display_names()
    out = [f"# Table 1 — TSR and GSR across exposures ({table.sim})", "", _header(table, preset_obj), "",
           "| Task | Model | Metric | " + " | ".join(f"{c} ms" if c != "AVG" else c for c in COLUMNS) + " |",
           "|" + "---|" * (3 + len(COLUMNS))]
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in METRICS:
                cells = [_pct(table.get(task, v, m, t)) for t in EXPOSURES_MS]
                out.append(f"| {task_name(task)} | {variant_name(v)} | {m} | " + " | ".join(cells)
                           + f" | {_avg_text(table.get(task, v, m, 'AVG'))} |")
    return "\n".join(out) + "\n\n" + seeds_markdown(table) + targets_markdown(table) + grasps_markdown(table) + "\n" \
        + end_reasons_markdown(table) + "\n" + provenance_markdown(table)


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
            pooled = table.get(task, v, m, "AVG")
            done = [c.rate for c in per_seed.values() if c is not None]
            spread = f"{100 * (max(done) - min(done)):.0f}" if len(done) > 1 else "—"
            sigma = "—" if pooled is None or pooled.estimate is None else \
                f"{100 * (pooled.estimate.var_seed * pooled.seeds) ** 0.5:.0f}"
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
           "| Task | Model | seed | rows | commits | models | rows from uncommitted code |", "|---|---|---|---|---|---|---|"]
    order = {v: i for i, v in enumerate(ordered_variants(table))}
    for m in sorted(table.provenance(), key=lambda m: (m["task"], order.get(m["variant"], 99), m["train_seed"])):
        commits = ", ".join(f"`{c}` ({n})" for c, n in m["commits"].items())
        models = ", ".join(f"`{c}` ({n})" for c, n in m["checkpoints"].items())
        dirty = f"**{m['dirty_rows']}**" if m["dirty_rows"] else "0"
        out.append(f"| {task_name(m['task'])} | {variant_name(m['variant'])} | {m['train_seed']} | {m['rows']} | "
                   f"{commits} | {models} | {dirty} |")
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
                           + [_pct(table.get(task, v, m, t), 1).replace("—", "") for t in list(EXPOSURES_MS) + ["AVG"]])
    return buf.getvalue()


def cells_csv(table: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["task", "variant", "metric", "exposure_ms", "rate", "successes", "trials", "wilson_low", "wilson_high",
                "n_eff", "train_seeds"])  # n_eff: the sample size the interval is computed at
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in ALL_METRICS:
                for t in list(EXPOSURES_MS) + ["AVG"]:
                    c = table.get(task, v, m, t)
                    label = t if t == "AVG" else f"{t:g}"
                    if c is None:
                        w.writerow([task, v, m, label, "", "", "", "", "", "", table.seeds(task, v)])
                        continue
                    w.writerow([task, v, m, label, f"{c.rate:.4f}", int(c.k), int(c.n), *c.bound_text(),
                                "" if c.undefined else f"{c.n_eff:.2f}", c.seeds])
    return buf.getvalue()


def table_tex(table: Table, preset_obj=None) -> str:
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
                cells = [_pct(table.get(task, v, m, t)).replace("—", "--") for t in list(EXPOSURES_MS) + ["AVG"]]
                lines.append(f"{first} & {model} & {m} & " + " & ".join(cells) + r" \\")
        lines.append(r"\bottomrule" if i == len(table.tasks) - 1 else r"\midrule")
    caption = (f"TSR and GSR (\\%) across exposure (ms), preset \\texttt{{{table.preset}}}, simulator "
               f"\\texttt{{{table.sim}}}, regenerated from episodes.csv. AVG is the mean over the ten exposures.")
    if table.preset == "smoke":
        caption += " Smoke preset: the numbers mean nothing."
    lines += [r"\end{tabular}", r"\caption{" + caption + "}", r"\end{table*}"]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------- paper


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
                for col, t in zip(COLUMNS, list(EXPOSURES_MS) + ["AVG"]):
                    c = table.get(task, v, m, t)
                    ours = None if c is None else 100 * c.rate
                    theirs = None if ref is None else ref[col]
                    if ours is None and theirs is None:
                        cells.append("—")
                    elif theirs is None:
                        cells.append(f"{ours:.0f} / —")
                    elif ours is None:
                        cells.append(f"— / {theirs:.0f}")
                    else:
                        cells.append(f"{ours:.0f} / {theirs:.0f} ({ours - theirs:+.0f})")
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
            models[v] = (rates, theirs, ref["AVG"] / 100)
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


def curve_agreement(rates, other) -> dict:
    """Pearson r between a model's exposure curve and another's, observed and corrected for the
    trials' noise with its 95% bootstrap interval over the trials (`srg.stats.pearson_agreement`):
    `rates` is (exposures, trials) of per-trial outcomes; `other` is a fixed curve (the paper's)
    or a matrix of the same trials (the same model or task in another simulator, its columns
    resampled with the same indices: the scenes are paired)."""
    return pearson_agreement(np.asarray(rates, float), np.asarray(other, float))


def peaks(curve) -> list[float]:
    """The exposures at a curve's maximum (all of them when several tie)."""
    curve = np.round(np.asarray(curve, float), 9)
    return [float(e) for e, r in zip(EXPOSURES_MS, curve) if r == curve.max()]


def measured_peaks(rates) -> dict:
    """The exposures a measured curve (exposures x trials) peaks at, and the share of bootstrap
    resamples of its trials that peak there too (`srg.stats.peak_support`); a flat curve has no
    peak, and one trial no share (`undefined` says why)."""
    at = peaks(np.asarray(rates, float).mean(1))
    if len(at) == len(EXPOSURES_MS):
        return {"ms": [], "support": float("nan"), "undefined": FLAT_CURVE}
    support = peak_support(rates, [EXPOSURES_MS.index(e) for e in at])
    return {"ms": at, "support": round(support, 3), "undefined": None if is_defined(support) else ONE_TRIAL_BOOTSTRAP}


PEAK_TEXT = ("A measured peak's share (in brackets): of the bootstrap's resamples of the trials, those whose curve "
             "peaks there too; with a low share, the trials' noise could as well have put the peak at another "
             "exposure.")


# What the reports say of every r they give (`srg.stats.pearson_agreement`).
R_CORRECTED_TEXT = (
    "Each r corrected for the trials' noise, which pulls an observed r toward 0 however alike the true "
    "rates are (Spearman's correction for attenuation: the spreads and the covariance less the part the "
    "trials alone contribute), with a 95% percentile bootstrap interval over the trials (scenes); the "
    "observed r beside it. The interval can lie below the corrected r: a resample's own truth is the "
    "observed, noisy set of rates; it covered the true r in 91.5–99% of synthetic sweeps (78% for a curve "
    "that barely rises above its noise; results/checks/r_coverage.json). \"—\": no r, the points being flat "
    "within their trial noise (or under three). \"*\": the correction came out past ±1, as it can where the "
    "rates spread little beyond the trials' noise, and is shown at the bound: read its interval, not the point.")
MMRV_TEXT = (
    "MMRV is as observed, its interval the same bootstrap's: the trials' noise flips models whose rates are "
    "close, so MMRV errs upward, and where the true order agrees its interval covered as little as 74% of "
    "synthetic sweeps (results/checks/r_coverage.json, rankings).")


def r_cells(x: dict) -> str:
    """Two table cells: the corrected r with its interval (starred where it was clipped at ±1),
    and the observed r; each undefined one marked with its reason."""
    observed_why = FEW_POINTS if x.get("undefined") == FEW_POINTS else FLAT_RATES
    observed = mark(observed_why) if not is_defined(x["pearson_r"]) else f"{x['pearson_r']:.2f}"
    corrected = with_interval(x["pearson_r_corrected"], x["pearson_r_corrected_ci"],
                              why=x.get("undefined") or FLAT_RATES)
    star = "*" if x["pearson_r_corrected_clipped"] else ""
    return f"{corrected.replace(' [', star + ' [', 1)} | {observed}"


def with_interval(value: float, interval, digits: int = 2, why: str = ONE_TRIAL_BOOTSTRAP) -> str:
    """A statistic and its interval, each undefined part (nan) marked with `why`."""
    if not is_defined(value):
        return mark(why)
    if not is_defined(*interval):
        return f"{value:.{digits}f} [{mark(why)}]"
    return f"{value:.{digits}f} [{interval[0]:.{digits}f}, {interval[1]:.{digits}f}]"


def peaks_text(peaks_by: dict, order) -> str:
    """Each curve's peak exposures, a measured one's with its share (`measured_peaks`)."""
    def one(p) -> str:
        if isinstance(p, dict) and p.get("undefined") == FLAT_CURVE:
            return mark(FLAT_CURVE)
        if isinstance(p, dict):
            support = f"{p['support']:.0%}" if is_defined(p["support"]) else mark(p["undefined"])
            return f"{', '.join(f'{e:g}' for e in p['ms'])} ({support})"
        return ", ".join(f"{e:g}" for e in p)
    return " / ".join(one(peaks_by[k]) for k in order)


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
        order = lambda avgs: " > ".join(f"{variant_name(v)} {100 * a:.0f}" for a, v in
                                        sorted(zip(avgs, x["variants"]), key=lambda p: -p[0]))
        out.append(f"| {task_name(x['task'])} | {order(x['avg'])} | {order(x['paper_avg'])} | "
                   f"{r_cells(x)} | {with_interval(x['mmrv'], x['mmrv_ci'], 3)} |")
    return out


# ---------------------------------------------------------------------------------- plots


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
            avg = table.get(task, v, m, "AVG")
            if avg is not None:
                ax.axhline(100 * avg.rate, color="C0", ls=":", lw=1.2, label=f"{table.sim} AVG")
            ref = paper.get((task_name(task), variant_name(v), m))
            if ref is not None:
                ax.plot(list(EXPOSURES_MS), [ref[f"{t:g}"] for t in EXPOSURES_MS], "--", color="0.35", lw=1.2,
                        label="paper")
            title = f"{variant_name(v)} {m}: AVG {_pct(avg)}"
            if ref is not None and "AVG" in ref:
                title += f" (paper {ref['AVG']:.0f})"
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


def perception_markdown(tasks: list[str]) -> str:
    """A section linking each task's perception figure (`plot_perception`), where it has one."""
    if not tasks:
        return ""
    task_name, _, _ = display_names()
    return "\n".join(["", "## Perception", "",
                      "The depth student and the grasp detector on held-out demonstration frames at each exposure "
                      "(`srg perception eval`; the numbers are in `<task>/perception_{depth,grasp}.csv`).", "",
                      "\n\n".join(f"![{task_name(t)} perception](plots/perception_{t}.png)" for t in tasks)]) + "\n"


# --------------------------------------------------------------------------------- claims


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
           "times).", ""]
    if table.split == "val":
        out += ["**Validation seeds: these verdicts are not held-out results.**", ""]
    if table.preset == "smoke":
        out += ["**Smoke preset: these verdicts mean nothing.**", ""]
    out += ["| # | Claim (paper) | Verdict | Numbers | Seeds |", "|---|---|---|---|---|"]
    for i, claim in enumerate(claims, 1):
        table.touched.clear()
        verdict, numbers = claim.check(table)
        read = sorted(m for m in table.touched if table.seeds(*m))
        by_task = {t: ", ".join(f"{variant_name(v)} {table.seeds(t, v)}" for tt, v in read if tt == t)
                   for t in dict.fromkeys(t for t, _ in read)}
        seeds = "; ".join(f"{task_name(t)}: {models}" for t, models in by_task.items()) or "—"
        out.append(f"| {i} | {claim.text} | **{verdict}** | {numbers} | {seeds} |")
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------------- main


def report(preset: str, sim: str, episodes: Path | None = None, preset_obj=None, layout: Layout | None = None,
           split: str = "test") -> dict:
    from srg.claims import CLAIMS
    from srg.presets import PRESETS

    layout = layout or Layout(preset)
    if preset_obj is None and preset in PRESETS:  # the header describes the preset (a collected run's report too)
        preset_obj = PRESETS.get(preset)
    out = (Path(episodes).parent / ("val" if split == "val" else "")) if episodes else layout.report(sim, split)
    episodes = Path(episodes or layout.episodes(sim))
    if not episodes.exists():
        raise FileNotFoundError(f"no episodes at {episodes}; run `srg eval --preset {preset} --sim {sim}` first")
    every_row = read_rows(episodes)
    rows = [r for r in every_row if r["split"] == split]
    duplicates = duplicate_cells(rows)
    if duplicates:
        shown = "; ".join(f"{'/'.join(map(str, k[:7]))} at {k[7]:g} ms, trial {k[8]}: {n} rows"
                          for k, n in list(duplicates.items())[:10])
        raise StoreError(f"{episodes}: {len(duplicates)} cell(s) hold more than one row ({shown}); a table needs "
                         "one row per cell")
    table = Table(rows, preset, sim)
    if table.n_rows == 0:
        own = [r for r in every_row if r["preset"] == preset and r["sim"] == sim]
        present = sorted({r["split"] for r in own if r["train_sim"] == sim})
        elsewhere = sorted({r["train_sim"] for r in own if r["train_sim"] != sim and r["split"] == split})
        hint = (f"; it holds {', '.join(present)} rows (`srg report --split {present[0]}`)" if present
                else f"; it holds only rows of models trained in {', '.join(elsewhere)} (`srg report --crosssim`)"
                if elsewhere else "")
        raise FileNotFoundError(f"{episodes} has no {split} rows for preset {preset!r} in {sim!r}{hint}")
    paper = read_paper_table()
    _write(out / "table1.csv", table_csv(table))
    _write(out / "table1_cells.csv", cells_csv(table))
    _write(out / "table1_seeds.csv", seeds_csv(table))
    _write(out / "table1.tex", table_tex(table, preset_obj))
    _write(out / "table1_vs_paper.md", with_footnotes(vs_paper_markdown(table, paper)))
    plots, perceived = [], []
    for task in table.tasks:
        plot_task(table, task, paper, out / "plots" / f"{task}.png")
        plots.append(str(out / "plots" / f"{task}.png"))
        found = {kind: layout.perception_results(sim, task, kind) for kind in ("depth", "grasp")}
        if any(p.exists() for p in found.values()):
            plot_perception(sim, preset, task, *(p if p.exists() else None for p in found.values()),
                            out / "plots" / f"perception_{task}.png")
            plots.append(str(out / "plots" / f"perception_{task}.png"))
            perceived.append(task)
    _write(out / "table1.md", with_footnotes(table_markdown(table, preset_obj) + perception_markdown(perceived)))
    claims = CLAIMS
    _write(out / "claims.md", with_footnotes(claims_markdown(table, claims)))
    avg = {f"{task}/{v}/{m}": round(100 * c.rate, 1) for task in table.tasks for v in ordered_variants(table)
           for m in METRICS if (c := table.get(task, v, m, "AVG")) is not None}
    return finite_or_none({"preset": preset, "sim": sim, "split": split, "episodes": table.n_rows,
                           "table": str(out / "table1.md"), "plots": plots, "claims": str(out / "claims.md"),
                           "avg": avg, "verdicts": [c.check(table)[0] for c in claims]})
