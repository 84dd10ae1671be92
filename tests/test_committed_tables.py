"""The committed tables agree with their own counts, and round every figure one way.

A cell of several training seeds is the mean of the seeds' rates (each training one draw of the
model); table1_cells.csv carries each seed's counts, so its rate can be recomputed exactly, and
table1.csv and table1.md must print that exact value rounded half away from zero."""

import csv
from fractions import Fraction
from pathlib import Path

import pytest

from srg.exposures import EXPOSURES_MS
from srg.layout import SOURCE_ROOT
from srg.report.table import AVG, display_names, round_half_away

# every committed cells file in today's columns (the probes' archived snapshots predate them)
CELLS = sorted(p for p in (SOURCE_ROOT / "results").rglob("table1_cells.csv")
               if "per_seed" in p.read_text().splitlines()[0].split(","))


def exact_rates(path: Path) -> dict[tuple[str, str, str, str], Fraction]:
    """(task, variant, metric, column) -> the cell's exact rate, from its seeds' counts."""
    rows = list(csv.DictReader(open(path, newline="")))
    by_exposure: dict[tuple, dict[int, Fraction]] = {}
    for r in rows:
        if r["exposure_ms"] == AVG or not r["per_seed"]:
            continue
        seeds = {}
        for part in r["per_seed"].split(";"):
            seed, counts = part.split(":")
            k, n = map(int, counts.split("/"))
            assert n > 0, f"{path}: {r}"
            seeds[int(seed)] = Fraction(k, n)
        by_exposure[(r["task"], r["variant"], r["metric"], r["exposure_ms"])] = seeds
    exact = {key: sum(s.values()) / len(s) for key, s in by_exposure.items()}
    for task, variant, metric in {k[:3] for k in by_exposure}:
        columns = [by_exposure.get((task, variant, metric, f"{e:g}")) for e in EXPOSURES_MS]
        if all(columns) and len({frozenset(c) for c in columns}) == 1:  # every seed at every exposure
            seeds = columns[0]
            exact[(task, variant, metric, AVG)] = sum(sum(c[s] for c in columns) / len(columns) for s in seeds) / len(seeds)
    return exact


def test_there_are_committed_cells_to_check():
    assert any(p.parts[-3:-1] == ("cpu", "mujoco") for p in CELLS), CELLS


@pytest.mark.parametrize("path", CELLS, ids=lambda p: str(p.relative_to(SOURCE_ROOT)))
def test_every_cells_rate_is_its_seeds_mean_of_their_counts(path):
    exact = exact_rates(path)
    checked = 0
    for r in csv.DictReader(open(path, newline="")):
        key = (r["task"], r["variant"], r["metric"], r["exposure_ms"])
        if not r["rate"]:
            continue
        assert key in exact, f"{path}: {key} has a rate and no counts for it"
        assert r["rate"] == round_half_away(exact[key], 4), f"{path}: {key}: {r['rate']} against {float(exact[key])}"
        if int(r["train_seeds"]) == 1 and r["exposure_ms"] != AVG:  # one training: the paper's Σk / Σn
            assert Fraction(int(r["successes"]), int(r["trials"])) == exact[key]
        checked += 1
    assert checked


@pytest.mark.parametrize("path", CELLS, ids=lambda p: str(p.relative_to(SOURCE_ROOT)))
def test_the_tables_round_the_exact_rates_half_away_from_zero(path):
    exact = exact_rates(path)
    task_name, variant_name, _ = display_names()
    names = {(task_name(t), variant_name(v), m): (t, v, m) for t, v, m, _ in exact}
    columns = [f"{e:g}" for e in EXPOSURES_MS] + [AVG]
    table = path.with_name("table1.csv")
    seen = 0
    for r in csv.DictReader(open(table, newline="")):
        model = names.get((r["task"], r["model"], r["metric"]))
        if model is None:  # a metric the cells file has no counts for (none today)
            continue
        for col in columns:
            if (*model, col) in exact:
                assert r[col] == round_half_away(100 * exact[(*model, col)], 1), f"{table}: {r['task']} {r['model']} {col}"
                seen += 1
    markdown = path.with_name("table1.md").read_text().split("\n| Task | Model | Metric |")[1].split("\n\n")[0]
    for line in markdown.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        model = names.get(tuple(cells[:3]))
        for col, text in zip(columns, cells[3:]):
            if model is not None and (*model, col) in exact:
                assert text.split(" ")[0] == round_half_away(100 * exact[(*model, col)]), f"{path}: {line}"
                seen += 1
    assert seen


def test_halves_round_away_from_zero_and_the_rest_to_the_nearest():
    assert [round_half_away(x) for x in (0.5, 1.5, 2.5, -2.5, 2.4999, 54.5)] == ["1", "2", "3", "-3", "2", "55"]
    assert round_half_away(100 * 9 / 200) == "5" and round_half_away(100 * 0.545) == "55"  # binary floats near a half
    assert round_half_away(0.15625, 4) == "0.1563" and round_half_away(-0.0004, 3) == "0.000"
    assert round_half_away(3, 1, sign=True) == "+3.0" and round_half_away(0, sign=True) == "0"
