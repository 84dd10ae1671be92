"""The paper's claims about Table 1, each written as a check on the regenerated table.

`srg report` runs every entry of `CLAIMS` on the cells of one (preset, simulator) and writes
claims.md. A check returns (verdict, numbers): "holds" when the 95% interval supports the claim,
"fails" when it contradicts it, "inconclusive" when the intervals overlap, "not evaluated" when
the task or a variant has no complete results, or when the rows give it no interval (one trial
of one seed: the reason is marked, `srg.undefined`). A difference of two variants is paired over
the trials they share (`Table.difference`: MOVER on the two trial-clustered intervals with the
trials' correlation, training seeds as the outer level), and is centred on the table's own
numbers. To add a claim, append a `Claim`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from srg.exposures import EXPOSURES_MS
from srg.report.table import Table, display_names, percent
from srg.undefined import ONE_TRIAL, is_defined, mark

NOT_EVALUATED = "not evaluated"
EXTREME_EXPOSURES = (10, 20, 40, 160, 170)  # the paper's "low (10-40 ms) and high (160-170 ms)"
MID_EXPOSURES = (60, 80, 100, 120)  # "mid-range exposures"

# the numbers name tasks and models as Table 1 does (PickBig, DP, Ours)
_task_name, _model_name, _ = display_names()


@dataclass(frozen=True)
class Claim:
    text: str  # the claim, as the paper makes it (section in brackets)
    check: Callable[[Table], tuple[str, str]]


def _difference(table: Table, task: str, a: str, b: str, metric: str, exposures):
    """(a's cell, b's cell, a − b, low, high), or (None, why) when either is incomplete."""
    found = table.difference(task, a, b, metric, exposures)
    if found is None:
        missing = a if table.pooled(task, a, metric, exposures) is None else b
        return None, f"{_task_name(task)}: no complete {metric} of {_model_name(missing)}"
    return found, None


def _delta_text(ca, cb, d: float, lo: float, hi: float) -> str:
    """A paired difference as the claims write it, "Δ +12 [+3, +21]", its interval marked
    undefined (with the reason) where the rows give none."""
    if not is_defined(lo, hi):
        why = ca.undefined or cb.undefined or ONE_TRIAL
        return f"Δ {percent(d, sign=True)} [{mark(why)}]"
    return f"Δ {percent(d, sign=True)} [{percent(lo, sign=True)}, {percent(hi, sign=True)}]"


def _greater(table, task, a, b, metric="TSR", exposures=EXPOSURES_MS, by: float = 0.0) -> tuple[str, str, float | None]:
    """Is variant a's rate above b's (by more than `by`)? Over all ten exposures (the AVG) unless told."""
    found, why = _difference(table, task, a, b, metric, exposures)
    if found is None:
        return NOT_EVALUATED, why, None
    ca, cb, d, lo, hi = found
    verdict = NOT_EVALUATED if not is_defined(lo, hi) else "holds" if lo > by else "fails" if hi < by else "inconclusive"
    return verdict, (f"{_task_name(task)}: {_model_name(a)} {percent(ca.rate)} vs {_model_name(b)} {percent(cb.rate)}, "
                     f"{_delta_text(ca, cb, d, lo, hi)}"), d


def combine_verdicts(results: list[tuple[str, str]]) -> tuple[str, str]:
    """A claim over several parts (tasks, or the variants a model is compared with) is as strong
    as its weakest part: it fails if any part fails, since one counterexample is enough; else it is
    not evaluated if any part is, since a part without results could still fail it (a table in
    the making must not read "holds" for "every task"); else inconclusive if any part is; else
    it holds."""
    numbers = "; ".join(dict.fromkeys(r[1] for r in results))  # each distinct fact once
    verdicts = {r[0] for r in results}
    for verdict in ("fails", NOT_EVALUATED, "inconclusive"):
        if verdict in verdicts:
            return verdict, numbers
    return ("holds" if verdicts else NOT_EVALUATED), numbers


def full_is_best(metric: str) -> Callable[[Table], tuple[str, str]]:
    def check(table: Table) -> tuple[str, str]:
        results = []
        for task in table.tasks:
            others = [v for v in table.variants if v != "full"]
            parts = [_greater(table, task, "full", v, metric)[:2] for v in others]
            results.append(combine_verdicts(parts) if parts else (NOT_EVALUATED, f"{_task_name(task)}: no other variant"))
        return combine_verdicts(results) if results else (NOT_EVALUATED, "no tasks")
    return check


def raises_by(task: str, variant: str, claimed: float, metric: str = "TSR", exposures=EXPOSURES_MS):
    """`variant` raises `task`'s rate over DP by about `claimed` (a fraction): holds if the
    difference's interval excludes 0 and contains `claimed`, fails if it excludes `claimed`
    (the effect is absent, reversed, or clearly of another size), else inconclusive."""

    def check(table: Table) -> tuple[str, str]:
        if task not in table.tasks:
            return NOT_EVALUATED, f"{_task_name(task)} has no results here"
        found, why = _difference(table, task, variant, "dp", metric, exposures)
        if found is None:
            return NOT_EVALUATED, why
        ca, cb, d, lo, hi = found
        verdict = (NOT_EVALUATED if not is_defined(lo, hi) else "holds" if lo > 0 and lo <= claimed <= hi
                   else "fails" if not (lo <= claimed <= hi) else "inconclusive")
        return verdict, (f"{_task_name(task)}: {_model_name(variant)} {percent(ca.rate)} vs {_model_name('dp')} "
                         f"{percent(cb.rate)}, {_delta_text(ca, cb, d, lo, hi)} (paper: {percent(claimed, sign=True)})")
    return check


def dp_collapses_at_extremes(table: Table) -> tuple[str, str]:
    """DP's TSR at 10 ms and at 170 ms is at most a third of its best exposure's."""
    results = []
    for task in table.tasks:
        row = {t: table.get(task, "dp", "TSR", t) for t in EXPOSURES_MS}
        if any(c is None for c in row.values()):
            results.append((NOT_EVALUATED, f"{_task_name(task)}: DP's row is incomplete"))
            continue
        bound = max(c.rate for c in row.values()) / 3
        parts = [NOT_EVALUATED if row[t].undefined else "holds" if row[t].interval[1] <= bound
                 else "fails" if row[t].interval[0] > bound else "inconclusive" for t in (10, 170)]
        verdict = combine_verdicts([(v, "") for v in parts])[0]
        results.append((verdict, f"{_task_name(task)}: DP best {percent(3 * bound)}, a third {percent(bound)}; "
                                 f"10 ms {percent(row[10].rate)}, 170 ms {percent(row[170].rate)}"))
    return combine_verdicts(results) if results else (NOT_EVALUATED, "no tasks")


def full_beats_baselines_by(task: str, margin: float):
    def check(table: Table) -> tuple[str, str]:
        if task not in table.tasks:
            return NOT_EVALUATED, f"{_task_name(task)} has no results here"
        parts = [_greater(table, task, "full", v, m, by=margin)[:2]
                 for m in ("TSR", "GSR") for v in ("dp", "depth", "augfusion", "graspprompt") if v in table.variants]
        return combine_verdicts(parts) if parts else (NOT_EVALUATED, f"{_task_name(task)}: no baselines")
    return check


def full_holds_up_at_extremes(table: Table) -> tuple[str, str]:
    results = [_greater(table, task, "full", "dp", "TSR", EXTREME_EXPOSURES)[:2] for task in table.tasks]
    return combine_verdicts(results) if results else (NOT_EVALUATED, "no tasks")


CLAIMS = [
    Claim("The full model has the highest AVG TSR in every task (Sec. V-C, Table 1)", full_is_best("TSR")),
    Claim("The full model has the highest AVG GSR in every task (Sec. VI)", full_is_best("GSR")),
    Claim("Depth alone raises PickBig AVG TSR over DP by about 34 points (Sec. V-C)", raises_by("pickbig", "depth", 0.34)),
    Claim("AugFusion raises PickCup TSR over DP by about 24 points at mid-range exposures (60–120 ms) (Sec. V-C)",
          raises_by("pickcup", "augfusion", 0.24, exposures=MID_EXPOSURES)),
    Claim("GraspPrompt raises PickBig AVG GSR over DP (\"enhances spatial precision\", Sec. V-C)",
          lambda t: _greater(t, "pickbig", "graspprompt", "dp", "GSR")[:2] if "pickbig" in t.tasks
          else (NOT_EVALUATED, "pickbig has no results here")),
    Claim("DP falls to at most a third of its best TSR at 10 ms and at 170 ms (Sec. V-D)", dp_collapses_at_extremes),
    Claim("The full model beats DP at the extreme exposures (10–40, 160–170 ms) in every task (Sec. V-D)",
          full_holds_up_at_extremes),
    Claim("In PickBig the full model beats all four baselines by over 14 points in AVG TSR and GSR (Sec. V-D)",
          full_beats_baselines_by("pickbig", 0.14)),
    Claim("In PickCup the full model raises AVG TSR over DP by about 55 points (82% against 27%, Sec. V-D)",
          raises_by("pickcup", "full", 0.55)),
    Claim("In PickGoods the prompt is followed: the full model raises AVG TSR over DP by about 40 points "
          "(47% against 7%, Sec. V-D)", raises_by("pickgoods", "full", 0.40)),
]
