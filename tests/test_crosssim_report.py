"""The cross-simulator report (srg/crosssim.py) on hand-made rows: drops paired over the trials,
rank agreement (Pearson r, MMRV) with bootstrap intervals, the claim that the full model drops
least, floors and ceilings, the pixel comparison; and the metrics on known inputs."""

import csv
import math

import numpy as np
import pytest
from conftest import blank_row

from srg.context import RunContext
from srg.crosssim import BOUNDS_FIELDS
from srg.exposures import EXPOSURES_MS, exposure_text
from srg.layout import Layout
from srg.report.crosssim import across_simulators, crosssim_report
from srg.stats import mmrv, pearson
from srg.store import EPISODE_FIELDS

TRIALS = 20
# (train_sim, eval_sim) -> variant -> TSR of every cell; a model's own simulator first
RATES = {("mujoco", "mujoco"): {"dp": 0.5, "depth": 0.6, "full": 0.9},
         ("pybullet", "pybullet"): {"dp": 0.4, "depth": 0.55, "full": 0.85},
         ("mujoco", "pybullet"): {"dp": 0.1, "depth": 0.15, "full": 0.85},
         ("pybullet", "mujoco"): {"dp": 0.05, "depth": 0.15, "full": 0.8}}


def rows_for(train_sim, sim, variant, rate, task="pickbig"):
    successes = round(rate * TRIALS)
    return [blank_row(task=task, sim=sim, train_sim=train_sim, variant=variant, preset="cpu", split="test",
                      exposure_ms=exposure_text(e), trial=str(i), tsr=str(int(i < successes)),
                      grasp_attempts="1", grasp_successes=str(int(i < successes)), end_reason="time_limit",
                      checkpoint="c", git_commit="g")
            for e in EXPOSURES_MS for i in range(TRIALS)]


def write_rows(path, rows, fields):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        w.writerows(rows)


@pytest.fixture
def root(tmp_path):
    return two_simulators(tmp_path)


def two_simulators(tmp_path) -> Layout:
    """A root with RATES' episodes in both simulators, their floors and ceilings, and pixels."""
    layout = Layout("cpu", tmp_path)
    for sim in ("mujoco", "pybullet"):
        rows = [r for (train, evaluated), rates in RATES.items() if evaluated == sim
                for v, rate in rates.items() for r in rows_for(train, sim, v, rate)]
        write_rows(layout.episodes(sim), rows, EPISODE_FIELDS)
        bounds = [{"task": "pickbig", "sim": sim, "source_sim": src, "policy": pol, "preset": "cpu", "split": "test",
                   "trial": i, "seed": i, "tsr": int(pol == "replay" and (src == sim or i < 15)), "grasp_attempts": 1,
                   "grasp_successes": 1, "steps": 50, "end_reason": "lifted", "git_commit": "g"}
                  for src in ("mujoco", "pybullet") for pol in ("replay", "hold_first") for i in range(TRIALS)]
        write_rows(layout.bounds(sim), bounds, BOUNDS_FIELDS)
    pixels = [{"task": "pickbig", "sim_a": "mujoco", "sim_b": "pybullet", "split": "test", "trial": i, "seed": i,
               "camera": cam, "nominal_mad": 4.0, "exposed_mad": 6.0, "exposure_ms": 100} for i in range(3)
              for cam in ("front", "wrist")]
    from srg.crosssim import PIXEL_FIELDS

    write_rows(layout.pixels("pickbig"), pixels, PIXEL_FIELDS)
    return layout


def test_the_report_gives_each_pair_its_rates_and_paired_drops(root):
    result = crosssim_report(RunContext.of("cpu", root.root))
    assert sorted(map(tuple, result["pairs"])) == sorted(RATES)
    with open(root.crosssim().with_suffix(".csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    by = {(r["variant"], r["train_sim"], r["eval_sim"]): r for r in rows if r["metric"] == "TSR"}
    for (train, evaluated), rates in RATES.items():
        for v, rate in rates.items():
            r = by[(v, train, evaluated)]
            assert float(r["avg"]) == pytest.approx(rate)
            assert float(r["low"]) <= rate <= float(r["high"])
            if train != evaluated:
                drop = RATES[(train, train)][v] - rate
                assert float(r["drop"]) == pytest.approx(drop)
                assert float(r["drop_low"]) <= drop <= float(r["drop_high"])
            else:
                assert r["drop"] == ""
    text = root.crosssim().with_suffix(".md").read_text()
    assert "replay mujoco→pybullet: 75 (15/20)" in text and "hold_first" in text
    assert "the two simulators' images" in text and "front 4.0 noise-free, 6.0 after the sensor model" in text
    assert (root.crosssim() / "plots" / "pickbig.png").stat().st_size > 0


def test_the_full_model_dropping_least_is_a_claim_that_holds_here(root):
    result = crosssim_report(RunContext.of("cpu", root.root))
    assert result["claim"] == "holds"
    assert "**holds**" in (root.crosssim() / "claims.md").read_text()


def test_the_claim_fails_when_full_drops_most(tmp_path):
    layout = Layout("cpu", tmp_path)
    rates = {("mujoco", "mujoco"): {"dp": 0.5, "full": 0.9}, ("mujoco", "pybullet"): {"dp": 0.5, "full": 0.1}}
    for sim in ("mujoco", "pybullet"):
        write_rows(layout.episodes(sim), [r for (t, e), rs in rates.items() if e == sim for v, x in rs.items()
                                         for r in rows_for(t, sim, v, x)], EPISODE_FIELDS)
    assert crosssim_report(RunContext.of("cpu", layout.root))["claim"] == "fails"


def test_ranking_agreement_of_same_order_and_its_intervals(root):
    ranking = crosssim_report(RunContext.of("cpu", root.root))["ranking"]
    task = ranking["tasks"]["pickbig"]
    assert task["variants"] == ["dp", "depth", "full"]
    assert task["pearson_r"] == pytest.approx(pearson([0.5, 0.6, 0.9], [0.4, 0.55, 0.85]), abs=1e-3)
    assert task["mmrv"] == 0.0  # the same order in both simulators
    # The trials' noise only lowers an r: corrected for it, two nearly parallel sets of rates
    # correlate 1 (clipped), and the resamples' r lie below.
    assert task["pearson_r_corrected"] == 1.0
    lo, hi = task["pearson_r_corrected_ci"]
    assert -1 <= lo < task["pearson_r"] and hi == 1.0
    assert ranking["all"]["mmrv"] == 0.0


def test_a_task_of_two_variants_has_no_ranking_r_but_its_mmrv(tmp_path):
    layout = Layout("cpu", tmp_path)
    two = {k: {v: x for v, x in rates.items() if v != "depth"} for k, rates in RATES.items()}
    for sim in ("mujoco", "pybullet"):
        write_rows(layout.episodes(sim), [r for (train, evaluated), rates in two.items() if evaluated == sim
                                          for v, rate in rates.items() for r in rows_for(train, sim, v, rate)],
                   EPISODE_FIELDS)
    task = crosssim_report(RunContext.of("cpu", layout.root))["ranking"]["tasks"]["pickbig"]
    assert task["variants"] == ["dp", "full"]
    # undefined numbers come back as None (the JSON a command prints has no NaN)
    assert task["pearson_r"] is None and task["pearson_r_corrected"] is None
    assert task["pearson_r_corrected_ci"] == [None, None] and task["undefined"] == "few-points"
    assert task["mmrv"] == 0.0
    text = layout.crosssim().with_suffix(".md").read_text()
    assert "| PickBig | 2 | —[^few-points] | —[^few-points] | 0.000 [0.000, 0.000] |" in text
    assert "[^few-points]: Undefined: a correlation needs three points or more" in text


def test_no_cross_simulator_rows_is_an_error(tmp_path):
    layout = Layout("cpu", tmp_path)
    write_rows(layout.episodes("mujoco"), rows_for("mujoco", "mujoco", "dp", 0.5), EPISODE_FIELDS)
    with pytest.raises(FileNotFoundError, match="no cross-simulator"):
        crosssim_report(RunContext.of("cpu", layout.root))


def test_a_model_swept_only_in_the_other_simulator_so_far_is_reported(tmp_path):
    # a run part-way: mujoco's models swept in pybullet before their own sweeps wrote mujoco's file
    layout = Layout("cpu", tmp_path)
    write_rows(layout.episodes("pybullet"), rows_for("mujoco", "pybullet", "dp", 0.25), EPISODE_FIELDS)
    result = crosssim_report(RunContext.of("cpu", layout.root))
    assert result["pairs"] == [["mujoco", "pybullet"]]
    assert result["claim"] == "not evaluated"
    text = layout.crosssim().with_suffix(".md").read_text()
    assert "| DP | 25 [" in text and "no rows of mujoco's models in mujoco" in text
    assert "nothing to check" in text


def test_a_models_drop_waits_for_all_its_seeds_in_both_simulators(tmp_path):
    """A run part-way: seed 1 of a model swept in its own simulator but not yet in the other has
    no drop (its seeds pair one to one); once both are swept, the drop pairs them."""
    layout = Layout("cpu", tmp_path)

    def seeded(train_sim, sim, seed, rate):
        return [r | {"train_seed": str(seed)} for r in rows_for(train_sim, sim, "dp", rate)]

    own = seeded("mujoco", "mujoco", 0, 0.5) + seeded("mujoco", "mujoco", 1, 0.7)
    write_rows(layout.episodes("mujoco"), own, EPISODE_FIELDS)
    write_rows(layout.episodes("pybullet"), seeded("mujoco", "pybullet", 0, 0.2), EPISODE_FIELDS)

    def drop_row():
        crosssim_report(RunContext.of("cpu", layout.root))
        with open(layout.crosssim().with_suffix(".csv"), newline="") as f:
            return next(r for r in csv.DictReader(f) if r["metric"] == "TSR" and r["eval_sim"] == "pybullet")

    assert drop_row()["drop"] == ""
    write_rows(layout.episodes("pybullet"), seeded("mujoco", "pybullet", 0, 0.2) + seeded("mujoco", "pybullet", 1, 0.3),
               EPISODE_FIELDS)
    r = drop_row()
    assert float(r["drop"]) == pytest.approx((0.5 + 0.7) / 2 - (0.2 + 0.3) / 2)
    assert float(r["drop_low"]) <= float(r["drop"]) <= float(r["drop_high"])


def test_mmrv_and_pearson_on_known_rates():
    assert mmrv([0.1, 0.5, 0.9], [0.2, 0.4, 0.8]) == 0.0
    # swapping the top two in the other simulator: each of them is 0.4 from the one it flips with
    assert mmrv([0.1, 0.5, 0.9], [0.2, 0.8, 0.4]) == pytest.approx((0 + 0.4 + 0.4) / 3)
    assert pearson([1, 2, 3], [2, 4, 6]) == pytest.approx(1.0)
    assert math.isnan(pearson([1, 1, 1], [1, 2, 3]))
    assert math.isnan(pearson([1, 2], [3, 4]))  # two points always correlate ±1
    assert math.isnan(mmrv([0.5], [0.5]))


def test_a_contrast_of_paired_estimates_covers_its_value():
    from srg.stats import estimate, paired_contrast

    rng = np.random.default_rng(0)
    cells = lambda p: {0: {(100.0, i): (int(rng.random() < p), 1) for i in range(40)}}
    ests = [estimate(cells(p), [100.0]) for p in (0.8, 0.3, 0.9, 0.85)]
    d, lo, hi = paired_contrast(ests, [1, -1, -1, 1])
    assert lo < d < hi
    assert d == pytest.approx(ests[0].value - ests[1].value - ests[2].value + ests[3].value)


def test_table1s_claims_are_checked_in_each_simulator_side_by_side(root):
    from srg.claims import CLAIMS
    from srg.report.table import Table
    from srg.store import read_rows

    result = crosssim_report(RunContext.of("cpu", root.root))
    assert [c["claim"] for c in result["table1_claims"]] == [c.text for c in CLAIMS]
    for sim in ("mujoco", "pybullet"):
        own = Table(read_rows(root.episodes(sim)), "cpu", sim)
        assert [c[sim] for c in result["table1_claims"]] == [c.check(own)[0] for c in CLAIMS]
    best = result["table1_claims"][0]  # the full model has the highest AVG TSR: 90 and 85 against at most 60
    assert (best["mujoco"], best["pybullet"], best["across"]) == ("holds", "holds", "holds in both")
    text = root.crosssim().with_suffix(".md").read_text()
    assert "## Table 1's claims in each simulator" in text and "| across the simulators |" in text
    assert "## Table 1's claims in each simulator" in (root.crosssim() / "claims.md").read_text()


def test_what_a_claim_does_across_simulators():
    assert across_simulators({"mujoco": "holds", "pybullet": "holds"}) == "holds in both"
    assert across_simulators({"mujoco": "holds", "pybullet": "fails"}) == "differs: holds in mujoco, fails in pybullet"
    assert across_simulators({"mujoco": "fails", "pybullet": "not evaluated"}) == "not evaluated in pybullet"
    assert across_simulators({"mujoco": "not evaluated", "pybullet": "not evaluated"}) == "not evaluated in both"
    assert across_simulators({"a": "inconclusive", "b": "inconclusive", "c": "inconclusive"}) == \
        "inconclusive in every simulator"


def test_how_each_models_episodes_ended_in_its_own_simulator_and_in_the_other(tmp_path):
    layout = Layout("cpu", tmp_path)
    own = rows_for("mujoco", "mujoco", "dp", 0.5)
    moved = [{**r, "end_reason": "success" if r["tsr"] == "1" else "object_lost", "air_closes": "3"}
             for r in rows_for("mujoco", "pybullet", "dp", 0.25)]
    write_rows(layout.episodes("mujoco"), own, EPISODE_FIELDS)
    write_rows(layout.episodes("pybullet"), moved, EPISODE_FIELDS)
    crosssim_report(RunContext.of("cpu", layout.root))
    lines = layout.crosssim().with_suffix(".md").read_text().split("## How the episodes ended")[1].splitlines()
    header = next(x for x in lines if x.startswith("| Task"))
    assert header.split(" | ")[4:7] == ["success", "time_limit", "object_lost"]
    assert "| PickBig | DP | mujoco→mujoco | 200 | 0 | 200 | 0 | 1.00 | 0.00 |" in lines
    assert "| PickBig | DP | mujoco→pybullet | 200 | 50 | 0 | 150 | 1.00 | 3.00 |" in lines


def test_a_ranking_of_fewer_than_two_variants_says_so_instead_of_an_empty_table(tmp_path):
    layout = Layout("cpu", tmp_path)
    for sim in ("mujoco", "pybullet"):
        write_rows(layout.episodes(sim), rows_for("mujoco", sim, "dp", 0.5) + rows_for("pybullet", sim, "dp", 0.4),
                   EPISODE_FIELDS)
    crosssim_report(RunContext.of("cpu", layout.root))
    text = layout.crosssim().with_suffix(".md").read_text().split("## Do the simulators rank")[1].split("\n## ")[0]
    assert "no task has two variants" in text and "| Task |" not in text


def test_exposure_curves_compared_across_the_simulators(tmp_path):
    layout = Layout("cpu", tmp_path)
    rise = [0, 2, 4, 6, 8, 10, 12, 14, 16, 18]  # successes of TRIALS at each exposure
    curves = {("mujoco", "mujoco"): {"dp": rise, "depth": rise},
              ("pybullet", "pybullet"): {"dp": [k // 2 for k in rise], "depth": rise[::-1]},
              ("mujoco", "pybullet"): {"dp": [1] * 10}}  # a cross-simulator sweep: the report needs one

    def rows(train, sim, variant, ks):
        return [blank_row(task="pickbig", sim=sim, train_sim=train, variant=variant, preset="cpu", split="test",
                          exposure_ms=exposure_text(e), trial=str(i), tsr=str(int(i < k)), grasp_attempts="1",
                          grasp_successes=str(int(i < k)), end_reason="time_limit", checkpoint="c", git_commit="g")
                for e, k in zip(EXPOSURES_MS, ks) for i in range(TRIALS)]

    for sim in ("mujoco", "pybullet"):
        write_rows(layout.episodes(sim), [r for (t, e), by in curves.items() if e == sim for v, ks in by.items()
                                         for r in rows(t, sim, v, ks)], EPISODE_FIELDS)
    shapes = {x["variant"]: x for x in crosssim_report(RunContext.of("cpu", layout.root))["shapes"]}
    assert set(shapes) == {"dp", "depth"}
    assert shapes["dp"]["pearson_r"] == pytest.approx(pearson(rise, [k // 2 for k in rise]), abs=1e-3)
    assert shapes["depth"]["pearson_r"] == pytest.approx(-1.0)  # the same curve, reversed
    for x in shapes.values():
        assert x["pearson_r_corrected"] == x["pearson_r"]  # ±1 already: the correction only clips
        lo, hi = x["pearson_r_corrected_ci"]
        assert -1 <= lo <= hi <= 1
    # The curves are straight lines only on all the trials: a resample bends them, so its r is
    # inside ±1 and the intervals open away from the bound.
    assert shapes["dp"]["pearson_r_corrected_ci"][0] < 1.0 and shapes["depth"]["pearson_r_corrected_ci"][1] > -1.0
    peaks = shapes["depth"]["peaks"]
    assert peaks["mujoco"]["ms"] == [170.0] and peaks["pybullet"]["ms"] == [10.0]
    assert peaks["mujoco"]["support"] == peaks["pybullet"]["support"]  # one curve, reversed, the same resamples
    # every trial that succeeds at one exposure succeeds at the next: no resample changes the order
    assert peaks["mujoco"]["support"] == 1.0
    text = layout.crosssim().with_suffix(".md").read_text()
    assert "## Do the exposure curves keep their shape?" in text and "| PickBig | +Depth | -1.00" in text
