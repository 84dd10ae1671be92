"""The table model: the cells of one (preset, simulator, split) of episodes.csv rows.

`Table(rows, preset, sim)` holds every model's outcomes; `Table.get(task, variant, metric,
exposure)` gives a `Cell` (its rate, 95% interval and the counts behind it) or None where there
are no episodes. TSR = successful episodes / episodes; GSR = successful grasps / grasp attempts
(the paper's formula); beside it the per-trial GSR. The intervals are `srg.stats`'s: Wilson at a
single cell of one training seed, the trial-clustered estimate wherever exposures or seeds are
pooled. This is all the claims (`srg.claims`) need; the report's writers read it too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from srg.exposures import EXPOSURES_MS
from srg.stats import Estimate, clustered_n_eff, estimate, paired_difference, wilson
from srg.store import StoreError, is_v1
from srg.undefined import ONE_TRIAL, is_defined

AVG = "AVG"  # Table 1's last column: the mean over the ten exposures
UNKNOWN_RECORDING = "unknown"  # rows swept before they named their model's demo recording

METRICS = ("TSR", "GSR")


# Per-trial GSR, reported beside the table's: episodes with a successful grasp / episodes with
# an attempt, as the paper's human judges scored trials.
GSR_PER_TRIAL = "GSR per trial"
ALL_METRICS = METRICS + (GSR_PER_TRIAL,)


# Why a successful episode has no successful grasp: an attempt failed the task's strategy,
# slipped or was dropped (srg.tasks.monitor.GRASP_FAILURES, in that order of precedence), its
# attempts were never decided (the episode succeeded before the grasp's lift, or the gripper let
# go), there was no attempt, or the row predates the count.
UNGRASPED = ("strategy", "slip", "dropped", "undecided", "no attempt", "not recorded")


def _ungrasped(row: dict) -> str:
    if int(row["grasp_attempts"]) == 0:
        return "no attempt"
    if not row.get("grasps_failed_strategy"):
        return "not recorded"
    for why in ("strategy", "slip", "dropped"):
        if int(row[f"grasps_failed_{why}"]) > 0:
            return why
    return "undecided"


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
        return round_half_away(self.interval[0], digits), round_half_away(self.interval[1], digits)


class Table:
    """Cells of one (preset, sim, split): `get(task, variant, metric, column)` -> Cell or None, a
    column of Table 1: an exposure in ms, or `AVG`, the row mean; `pooled` and `difference` take
    the exposures themselves.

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
        # (task, variant) -> why its successful episodes have no successful grasp -> episodes
        self.ungrasped_successes: dict[tuple[str, str], dict[str, int]] = {}
        self._recordings: dict[tuple[str, str], set[str]] = {}  # (task, variant) -> demo recordings
        # task -> trial -> the object the trial asks for (tasks whose episodes name one; the
        # rows of a one-target task leave it empty)
        self.targets: dict[str, dict[int, str]] = {}
        for r in rows:
            if r["target"]:
                self.targets.setdefault(r["task"], {})[int(r["trial"])] = r["target"]
            model = (r["task"], r["variant"])
            reasons = self.end_reasons.setdefault(model, {})
            reasons[r["end_reason"]] = reasons.get(r["end_reason"], 0) + 1
            self._recordings.setdefault(model, set()).add(r.get("recording") or UNKNOWN_RECORDING)
            cell = (float(r["exposure_ms"]), int(r["trial"]))
            for metric in ALL_METRICS:
                by_seed = self.outcomes.setdefault(model, {}).setdefault(metric, {})
                by_seed.setdefault(int(r["train_seed"]), {})[cell] = _outcome(r, metric)
            if not is_v1(r):
                self.air_closes.setdefault(model, []).append(int(r["air_closes"]))
            if r["tsr"] == "1" and int(r["grasp_successes"]) == 0:
                why = self.ungrasped_successes.setdefault(model, dict.fromkeys(UNGRASPED, 0))
                why[_ungrasped(r)] += 1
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

    def get(self, task: str, variant: str, metric: str, column) -> Cell | None:
        if column == AVG:
            return self.pooled(task, variant, metric, EXPOSURES_MS)
        return self._cell(task, variant, metric, (float(column),))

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

    def seed_counts(self, task: str, variant: str, metric: str, exposure: float) -> dict[int, tuple[int, int]]:
        """Each training seed's (successes, attempts) at one exposure: a cell of several seeds is
        the mean of their rates, k/n each, not the ratio of the summed counts."""
        return {seed: (sum(k for k, _ in cells.values()), sum(n for _, n in cells.values()))
                for seed, cells in sorted(self._cells(task, variant, metric, (float(exposure),)).items()) if cells}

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

    def difference(self, task: str, a: str, b: str, metric: str = "TSR", exposures=EXPOSURES_MS) -> tuple | None:
        """(a's cell, b's cell, a − b, low, high): the paired difference over the shared trials,
        pooled over `exposures` (all ten: the AVG's); None when either has no complete cell."""
        ca, cb = self.pooled(task, a, metric, exposures), self.pooled(task, b, metric, exposures)
        if ca is None or cb is None:
            return None
        return (ca, cb, *paired_difference(ca.estimate, cb.estimate))

    def recording(self, task: str, variant: str) -> str:
        """The demo recording(s) a model's trainings learnt from (`srg.recordings`), "+"-joined
        where its seeds learnt from several; UNKNOWN_RECORDING for rows that predate the record."""
        return " & ".join(sorted(self._recordings.get((task, variant), ())))

    def recording_groups(self, task: str, variants) -> dict[str, list[str]]:
        """The models of `variants` in `task` by the recording they learnt from: more than one
        group means their comparisons compare recordings as well as models."""
        groups: dict[str, list[str]] = {}
        for v in variants:
            if self.seeds(task, v):
                groups.setdefault(self.recording(task, v), []).append(v)
        return groups

    def provenance(self) -> list[dict]:
        """Per model (task, variant, training seed): its rows, the commits, checkpoints and demo
        recordings they came from, and how many came from uncommitted code."""
        out: dict[tuple, dict] = {}
        for r in self.rows:
            m = out.setdefault((r["task"], r["variant"], int(r["train_seed"])),
                               {"task": r["task"], "variant": r["variant"], "train_seed": int(r["train_seed"]),
                                "rows": 0, "commits": {}, "checkpoints": {}, "recordings": {}, "dirty_rows": 0})
            m["rows"] += 1
            recording = r.get("recording") or UNKNOWN_RECORDING
            m["recordings"][recording] = m["recordings"].get(recording, 0) + 1
            commit = r["git_commit"]
            m["commits"][commit.split("+")[0][:12]] = m["commits"].get(commit.split("+")[0][:12], 0) + 1
            m["checkpoints"][r["checkpoint"]] = m["checkpoints"].get(r["checkpoint"], 0) + 1
            m["dirty_rows"] += commit.endswith("+dirty")
        return [out[k] for k in sorted(out)]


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


COLUMNS = [f"{t:g}" for t in EXPOSURES_MS] + [AVG]


# Every figure a report, a README block or a plot label prints is rounded one way: half away
# from zero, on the exact fraction. A rate here is a ratio of counts or a mean of a few such
# ratios, so the float is taken as the fraction nearest to it of denominator at most 10^9: a
# value that is exactly a half (54.5%, 9/200 = 4.5%) is recovered as one, which f"{x:.0f}"
# (binary rounding, then half to even) gets wrong both ways.
_DENOMINATOR = 10**9


def _exact(x: float | Fraction) -> Fraction:
    return x if isinstance(x, Fraction) else Fraction(x).limit_denominator(_DENOMINATOR)


def round_half_away(x: float | Fraction, digits: int = 0, sign: bool = False) -> str:
    """`x` to `digits` decimals, exact halves away from zero; `sign`: "+" before a positive value."""
    exact = _exact(x)
    scaled = abs(exact) * 10**digits
    units = math.floor(scaled + Fraction(1, 2))
    negative = exact < 0 and units != 0
    whole, part = divmod(units, 10**digits)
    text = f"{whole}" + (f".{part:0{digits}d}" if digits else "")
    return ("-" if negative else "+" if sign and units != 0 else "") + text


def percent(x: float | None, digits: int = 0, sign: bool = False) -> str:
    """A rate (or a difference of rates) in percent, as every report writes it: "—" where there
    is none (missing, NaN); `round_half_away` to `digits` decimals."""
    if x is None or x != x:
        return "—"
    return round_half_away(100 * _exact(x), digits, sign)


def _pct(c: Cell | None, digits: int = 0) -> str:
    return percent(None if c is None else c.rate, digits)
