"""Every cell of the committed tables, recomputed from the committed episodes.csv.

The recomputation here is written from DESIGN.md's definitions with plain csv and arithmetic,
not with srg.report or srg.stats, so that a bug in the report's own counting cannot hide:
TSR = successful episodes / episodes; GSR = Σ successful grasps / Σ attempts; GSR per trial =
episodes with a successful grasp / episodes with an attempt; a model's rate at one exposure is
the mean over its training seeds of each seed's rate; AVG is the mean over the ten exposures.
It runs over whatever preset folders `results/` holds (results/<preset>/<sim>/ and
results/<preset>/crosssim.csv), so a new reproduction is checked as soon as it is committed;
a preset with a run.json (a run brought in by repro/collect_run.py) also has every row checked
against the commit it names.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import pytest

from srg.files import read_csv
from srg.presets import PRESETS
from srg.store import read_rows  # the file format's reader (older files' columns get their defaults)
from srg.tasks import TASKS
from srg.variants import VARIANTS

RESULTS = Path(__file__).resolve().parent.parent / "results"
EXPOSURES = (10.0, 20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 140.0, 160.0, 170.0)
# a rate written to 4 decimals is within half a unit of the last decimal, ties included: 0.03125 is
# written 0.0312, and float arithmetic puts that difference a hair past 5e-5
WRITTEN_4DP = 5e-5 + 1e-12


def _table_dirs() -> list[Path]:
    out = []
    for preset in sorted(PRESETS.names()):
        base = RESULTS / preset
        out += sorted(p.parent for p in base.glob("*/table1_cells.csv"))
    return out


def _crosssim_files() -> list[Path]:
    return [RESULTS / p / "crosssim.csv" for p in sorted(PRESETS.names()) if (RESULTS / p / "crosssim.csv").exists()]


def _counts(row: dict, metric: str) -> tuple[int, int]:
    grasped, attempts = int(row["grasp_successes"]), int(row["grasp_attempts"])
    if metric == "TSR":
        return int(row["tsr"]), 1
    if metric == "GSR":
        return grasped, attempts
    return int(grasped > 0), int(attempts > 0)


def _model_rates(rows: list[dict], metric: str) -> dict[tuple[str, str], dict]:
    """(task, variant) -> {"seeds": {seed: {exposure: (k, n)}}} for one metric."""
    out: dict = defaultdict(lambda: defaultdict(lambda: defaultdict(lambda: [0, 0])))
    for r in rows:
        k, n = _counts(r, metric)
        cell = out[(r["task"], r["variant"])][int(r["train_seed"])][float(r["exposure_ms"])]
        cell[0] += k
        cell[1] += n
    return out


def _rate(by_seed: dict, exposures) -> float | None:
    """Mean over seeds of each seed's mean over `exposures` of k/n; None if any is missing."""
    per_seed = []
    for cells in by_seed.values():
        rates = [cells[e][0] / cells[e][1] for e in exposures if e in cells and cells[e][1] > 0]
        if len(rates) < len(exposures):
            return None
        per_seed.append(sum(rates) / len(rates))
    return sum(per_seed) / len(per_seed) if per_seed else None


def _own_rows(table_dir: Path) -> list[dict]:
    """The rows a simulator's table is made of: its own preset's, of models trained in it (one
    split: a table never mixes them)."""
    sim, preset = table_dir.name, table_dir.parent.name
    rows = [r for r in read_rows(table_dir / "episodes.csv")
            if r["preset"] == preset and r["sim"] == sim and r["train_sim"] == sim]
    assert len({r["split"] for r in rows}) <= 1, f"{table_dir}: one table over several splits"
    return rows


METRICS = ("TSR", "GSR", "GSR per trial")


@pytest.mark.parametrize("table_dir", _table_dirs(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_cell_recomputes_from_episodes(table_dir):
    rows = _own_rows(table_dir)
    assert rows, f"{table_dir}/episodes.csv has no rows of its own preset and simulator"
    by_metric = {m: _model_rates(rows, m) for m in METRICS}
    cells = read_csv(table_dir / "table1_cells.csv")
    seen = set()
    for c in cells:
        model = (c["task"], c["variant"])
        seen.add(model)
        by_seed = by_metric[c["metric"]].get(model)
        assert by_seed is not None, f"{model}: a cell without episodes"
        exposures = EXPOSURES if c["exposure_ms"] == "AVG" else (float(c["exposure_ms"]),)
        expected = _rate(by_seed, exposures)
        where = f"{table_dir.name} {model} {c['metric']} {c['exposure_ms']}"
        if expected is None:
            assert c["rate"] == "", f"{where}: the table has {c['rate']}, the episodes give no rate"
            continue
        assert float(c["rate"]) == pytest.approx(expected, abs=WRITTEN_4DP), where
        k = sum(cells_[e][0] for cells_ in by_seed.values() for e in exposures if e in cells_)
        n = sum(cells_[e][1] for cells_ in by_seed.values() for e in exposures if e in cells_)
        assert (int(c["successes"]), int(c["trials"])) == (k, n), where
        if "train_seeds" in c:  # tables written before the report counted seeds lack the column
            assert int(c["train_seeds"]) == len(by_seed), where
        assert float(c["wilson_low"]) <= float(c["rate"]) <= float(c["wilson_high"]), where
    assert seen == {(r["task"], r["variant"]) for r in rows}, "models with episodes but no cells"


@pytest.mark.parametrize("table_dir", _table_dirs(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_training_seeds_avg_recomputes_from_episodes(table_dir):
    """table1_seeds.csv (tables written before the report had it have none): one row per model,
    metric and training seed, each the mean over the ten exposures of that seed's rates."""
    rows = _own_rows(table_dir)
    by_metric = {m: _model_rates(rows, m) for m in METRICS}
    lines = read_csv(table_dir / "table1_seeds.csv")
    for line in lines:
        cells = by_metric[line["metric"]][(line["task"], line["variant"])][int(line["train_seed"])]
        expected = _rate({0: cells}, EXPOSURES)
        where = f"{table_dir.name} {line['task']}/{line['variant']} seed {line['train_seed']} {line['metric']}"
        if expected is None:
            assert line["avg"] == "", where
            continue
        assert float(line["avg"]) == pytest.approx(expected, abs=WRITTEN_4DP), where
        assert float(line["low"]) <= float(line["avg"]) <= float(line["high"]), where
    if lines:
        expected_keys = {(task, variant, m, str(seed)) for m in METRICS
                         for (task, variant), by_seed in by_metric[m].items() for seed in by_seed}
        assert {(r["task"], r["variant"], r["metric"], r["train_seed"]) for r in lines} == expected_keys


@pytest.mark.parametrize("table_dir", _table_dirs(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_table1_csv_is_the_cells_in_percent(table_dir):
    """table1.csv (what a reader copies) says what the recomputed rates say, to one decimal."""
    rows = _own_rows(table_dir)
    by_metric = {m: _model_rates(rows, m) for m in ("TSR", "GSR")}
    names = {TASKS.get(t).display_name: t for t in TASKS.names()}
    models = {VARIANTS.get(v).display_name: v for v in VARIANTS.names()}
    header = ["task", "model", "metric", *(f"{e:g}" for e in EXPOSURES), "AVG"]
    lines = read_csv(table_dir / "table1.csv")
    assert lines and list(lines[0]) == header
    for line in lines:
        by_seed = by_metric[line["metric"]][(names[line["task"]], models[line["model"]])]
        for col in header[3:]:
            expected = _rate(by_seed, EXPOSURES if col == "AVG" else (float(col),))
            if expected is None:
                assert line[col] == "", (line["task"], line["model"], line["metric"], col)
            else:
                assert float(line[col]) == pytest.approx(100 * expected, abs=0.051), \
                    (line["task"], line["model"], line["metric"], col)


@pytest.mark.parametrize("path", _crosssim_files(), ids=lambda p: p.parent.name)
def test_crosssim_cells_recompute_from_episodes(path):
    """crosssim.csv: each model's AVG in every (trained, evaluated) pair and its drop (own minus
    other), from the evaluating simulator's episodes.csv."""
    preset = path.parent.name
    rows = [r for sim_dir in path.parent.iterdir() if (sim_dir / "episodes.csv").exists()
            for r in read_rows(sim_dir / "episodes.csv") if r["preset"] == preset and r["split"] == "test"]
    avgs = {}
    for metric in ("TSR", "GSR"):
        grouped: dict = defaultdict(list)
        for r in rows:
            grouped[(r["train_sim"], r["sim"])].append(r)
        for (train, evaluated), some in grouped.items():
            for model, by_seed in _model_rates(some, metric).items():
                avgs[(*model, train, evaluated, metric)] = _rate(by_seed, EXPOSURES)
    cells = read_csv(path)
    assert cells, f"{path} has no cells"
    for c in cells:
        key = (c["task"], c["variant"], c["train_sim"], c["eval_sim"], c["metric"])
        assert avgs.get(key) is not None, f"{key}: a cross-simulator cell without complete episodes"
        assert float(c["avg"]) == pytest.approx(avgs[key], abs=WRITTEN_4DP), key
        if c["drop"]:
            own = avgs[(c["task"], c["variant"], c["train_sim"], c["train_sim"], c["metric"])]
            assert float(c["drop"]) == pytest.approx(own - avgs[key], abs=WRITTEN_4DP), key


@pytest.mark.parametrize("run_file", [f for f in (RESULTS / p / "run.json" for p in sorted(PRESETS.names()))
                                      if f.exists()], ids=lambda p: p.parent.name)
def test_every_row_of_a_collected_run_is_of_its_commit_the_test_split_and_todays_columns(run_file):
    """results/<preset>/run.json (written by repro/collect_run.py) names the run's commit and the
    models re-run at another one; every episodes.csv row under it must agree."""
    from conftest import load_repro_script

    run = json.loads(run_file.read_text())
    assert load_repro_script("collect_run").row_problems(run_file.parent, run) == []


def _readmes_with_blocks() -> list[Path]:
    readmes = [RESULTS / p / "README.md" for p in sorted(PRESETS.names())]
    return [r for r in readmes if r.exists() and "<!-- generated: " in r.read_text()]


@pytest.mark.parametrize("readme", _readmes_with_blocks(), ids=lambda p: p.parent.name)
def test_a_reproduction_readmes_summary_tables_are_its_reports(readme):
    """The blocks repro/results_readme.py fills (AVG tables, verdicts, drops) say what the committed
    reports beside them say."""
    from conftest import load_repro_script

    assert load_repro_script("results_readme").stale_blocks(readme) == []
