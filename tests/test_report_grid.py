"""Every report, from synthetic rows over the grid of sweep sizes a user can ask for: 1, 2 and 20
trials; 1 and 3 training seeds; 1 and 10 exposures; every episode failed, every one succeeded, or
mixed; for the cross-simulator report, models trained in one simulator or in both. Each must
write all its files, with every defined number finite, and every undefined one marked with a
reason that its file's footnotes explain."""

import csv
import itertools
import math
import re

import numpy as np
import pytest

from srg import stats
from srg.context import RunContext
from srg.exposures import EXPOSURES_MS
from srg.layout import Layout
from srg.report.crosssim import crosssim_report
from srg.report.table1 import report
from srg.store import EPISODE_FIELDS
from srg.synthetic import RATES, sweep_rows
from srg.undefined import ONE_TRIAL, REASONS

TASKS = ("pickcup",)  # a task whose trials ask for different objects: the per-object section too
VARIANTS = ("dp", "depth", "full")
SIMS = ("mujoco", "pybullet")
GRID = list(itertools.product((1, 2, 20), (1, 3), (1, 10), RATES))
REPORT_FILES = ("table1.md", "table1.csv", "table1_cells.csv", "table1_seeds.csv", "table1.tex",
                "table1_vs_paper.md", "claims.md", *(f"plots/{t}.png" for t in TASKS))


def write_episodes(layout: Layout, trials: int, seeds: int, exposures: int, rate: str, trained_in) -> None:
    rng = np.random.default_rng(0)
    swept = (100.0,) if exposures == 1 else tuple(float(e) for e in EXPOSURES_MS)
    for evaluated in SIMS:
        rows = []
        for trained in trained_in:
            rows += sweep_rows(rng, tasks=TASKS, variants=VARIANTS, evaluated_in=evaluated, trained_in=trained,
                               trials=trials, seeds=seeds, exposures=swept, rate=rate,
                               targets={"pickcup": ("mug", "tumbler")})
        path = layout.episodes(evaluated)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, EPISODE_FIELDS)
            writer.writeheader()
            writer.writerows(rows)


def assert_all_finite(obj, where: str) -> None:
    if isinstance(obj, float):
        assert math.isfinite(obj), f"{where}: {obj}"
    elif isinstance(obj, dict):
        for k, v in obj.items():
            assert_all_finite(v, f"{where}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            assert_all_finite(v, f"{where}[{i}]")


def assert_text_is_sound(path) -> str:
    """No nan or inf anywhere; in markdown every reason marked has its footnote, once; in CSV
    every numeric-looking field is a finite number."""
    text = path.read_text()
    assert not re.search(r"(?i)\b(nan|inf|infinity)\b", text), f"{path}: an undefined number written as a number"
    if path.suffix == ".md":
        marked = set(re.findall(r"\[\^([a-z-]+)\](?!:)", text))
        defined = re.findall(r"^\[\^([a-z-]+)\]:", text, flags=re.M)
        assert marked <= set(REASONS), f"{path}: unknown reasons {marked - set(REASONS)}"
        assert sorted(defined) == sorted(marked), f"{path}: marks {sorted(marked)}, footnotes {defined}"
    if path.suffix == ".csv":
        for row in csv.reader(text.splitlines()):
            for field in row:
                if re.fullmatch(r"[-+]?\d*\.?\d+(e[-+]?\d+)?", field):
                    assert math.isfinite(float(field)), f"{path}: {field}"
    return text


@pytest.fixture
def fast_bootstrap(monkeypatch):
    # the grid checks what is written, not the intervals' precision (tests/test_stats.py does)
    monkeypatch.setattr(stats, "BOOTSTRAP_RESAMPLES", 99)


@pytest.mark.parametrize("trials,seeds,exposures,rate", GRID, ids=[f"{n}trials-{s}seeds-{e}exp-{r}" for n, s, e, r in GRID])
def test_every_report_is_written_for_any_sweep_size(tmp_path, fast_bootstrap, trials, seeds, exposures, rate):
    both = Layout("smoke", tmp_path / "both")
    write_episodes(both, trials, seeds, exposures, rate, trained_in=SIMS)
    result = report(RunContext.of("smoke", both.root), "mujoco")
    assert_all_finite(result, "report")
    table = None
    for name in REPORT_FILES:
        path = both.report("mujoco") / name
        assert path.exists() and path.stat().st_size > 0, f"{name} not written"
        if path.suffix != ".png":
            text = assert_text_is_sound(path)
            table = text if name == "table1.md" else table
    # an AVG exists only where all ten exposures were swept; its interval only beyond one trial of
    # one seed (the per-object rows below the table have one trial per object at two trials)
    table = table.split("\n## ")[0]
    if exposures == 10 and trials == 1 and seeds == 1:
        assert f"[^{ONE_TRIAL}]" in table
    if trials > 1:
        assert f"[^{ONE_TRIAL}]" not in table and "[—" not in table

    for trained_in, layout in ((SIMS, both), (SIMS[:1], Layout("smoke", tmp_path / "one"))):
        if layout is not both:
            write_episodes(layout, trials, seeds, exposures, rate, trained_in=trained_in)
        result = crosssim_report(RunContext.of("smoke", layout.root))
        assert_all_finite(result, "crosssim")
        stem = layout.crosssim()
        for path in (stem.with_suffix(".md"), stem.with_suffix(".csv"), stem / "claims.md",
                     *(stem / "plots" / f"{t}.png" for t in TASKS)):
            assert path.exists() and path.stat().st_size > 0, f"{path} not written"
            if path.suffix != ".png":
                assert_text_is_sound(path)


def test_a_peak_of_one_trial_or_of_a_flat_curve_is_undefined_not_an_error():
    from srg.report.agreement import measured_peaks

    one_trial = np.eye(10)[:, :1]  # peaks at 10 ms, once
    assert math.isnan(stats.peak_support(one_trial, [0]))
    found = measured_peaks(one_trial)
    assert found["ms"] == [10.0] and math.isnan(found["support"]) and found["undefined"] == "one-trial-bootstrap"
    flat = measured_peaks(np.ones((10, 5)))
    assert flat["ms"] == [] and math.isnan(flat["support"]) and flat["undefined"] == "flat-curve"
    # a bootstrap over several tasks' trials, one of which has a single trial
    assert all(map(math.isnan, stats.bootstrap_interval(lambda i, j: 0.0, (np.arange(5), np.arange(1)))))
