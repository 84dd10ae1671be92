"""The report from a hand-written episodes.csv: exact TSR, GSR, AVG and their bounds (worked out
by hand), missing cells stay missing, splits and protocols are never mixed, every output file
is written."""

import csv
import math

import numpy as np
import pytest
from scipy import stats

from srg.context import RunContext
from srg.exposures import EXPOSURES_MS
from srg.layout import Layout
from srg.report.agreement import r_cells
from srg.report.render import table_markdown
from srg.report.table import Table
from srg.report.table1 import report
from srg.stats import clustered_n_eff, wilson
from srg.store import EPISODE_FIELDS, StoreError


def row(variant, exposure, trial, tsr, attempts, successes, sim="mujoco", train_sim=None, split="test", seed=0,
        air_closes=0, commit="deadbeef", task="pickbig", target=""):
    return {"task": task, "target": target, "sim": sim, "train_sim": train_sim or sim, "variant": variant, "train_seed": seed,
            "preset": "cpu", "split": split, "exposure_ms": f"{exposure:g}", "trial": trial,
            "seed": 2_000_000 + trial, "placement": "big_left", "tsr": tsr, "grasp_attempts": attempts,
            "grasp_successes": successes, "air_closes": air_closes, "steps": 40, "sim_seconds": 4.0,
            "wall_seconds": 2.0, "end_reason": "success" if tsr else "time_limit", "checkpoint": "abc",
            "git_commit": commit}


@pytest.fixture
def episodes(tmp_path):
    rows = []
    for t in EXPOSURES_MS:  # DP: both trials succeed with one clean grasp, except at 10 ms
        if t == 10:
            rows += [row("dp", t, 0, 1, 2, 1), row("dp", t, 1, 0, 1, 0)]
        else:
            rows += [row("dp", t, 0, 1, 1, 1), row("dp", t, 1, 1, 1, 1)]
    rows.append(row("full", 100, 0, 1, 1, 1))  # the full model only at 100 ms: no AVG
    rows.append(row("depth", 100, 0, 0, 0, 0))  # never closed the gripper: GSR undefined
    rows.append(row("dp", 100, 5, 0, 1, 0, sim="mujoco", train_sim="pybullet"))  # cross-sim: not in Table 1
    path = tmp_path / "results" / "cpu" / "mujoco" / "episodes.csv"
    path.parent.mkdir(parents=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        w.writerows(rows)
    return path


def test_wilson_bounds_match_hand_computation():
    assert wilson(1, 2) == pytest.approx((0.09453, 0.90547), abs=1e-5)
    assert wilson(0, 2) == pytest.approx((0.0, 0.65762), abs=1e-5)
    assert wilson(2, 2) == pytest.approx((0.34238, 1.0), abs=1e-5)
    assert wilson(19, 20) == pytest.approx((0.76387, 0.99112), abs=1e-5)


def test_cells_are_exact_and_missing_cells_stay_missing(episodes):
    from srg.eval import read_rows

    table = Table(read_rows(episodes), "cpu", "mujoco")
    assert table.n_rows == 22  # the cross-sim row is left out
    assert table.get("pickbig", "dp", "TSR", 10).rate == 0.5
    assert table.get("pickbig", "dp", "GSR", 10).rate == pytest.approx(1 / 3)  # 1 of 3 attempts
    assert table.get("pickbig", "dp", "TSR", 100).rate == 1.0
    avg = table.get("pickbig", "dp", "TSR", "AVG")
    assert avg.rate == pytest.approx(0.95) and (avg.k, avg.n) == (19, 20)
    # Two trials, the unit resampled: trial 0 succeeds at every exposure (mean 1), trial 1 at
    # nine of ten (0.9). Variance (0.05² + 0.05²) / (2 · 1) = 0.0025, so n_eff = 0.95 · 0.05 /
    # 0.0025 = 19 (not the 20 episodes), with one degree of freedom: Student's t, not 1.96.
    assert avg.n_eff == pytest.approx(19)
    assert avg.interval == pytest.approx(wilson(0.95 * 19, 19, stats.t.ppf(0.975, 1)))
    gsr = table.get("pickbig", "dp", "GSR", "AVG")
    assert gsr.rate == pytest.approx((1 / 3 + 9) / 10) and (gsr.k, gsr.n) == (19, 21)
    lo, hi = gsr.interval
    assert lo <= gsr.rate <= hi
    assert table.get("pickbig", "full", "TSR", 10) is None
    assert table.get("pickbig", "full", "TSR", "AVG") is None
    assert table.get("pickbig", "depth", "TSR", 100).rate == 0.0  # a measured zero is a zero
    assert table.get("pickbig", "depth", "GSR", 100) is None  # no attempt: no GSR


def test_gsr_counts_an_episodes_attempts_as_one_cluster():
    # one attempt an episode: the attempts are the episodes, n_eff = n
    assert clustered_n_eff(3, 5, 3, 3, 5) == pytest.approx(5)
    # two episodes of 4 attempts, one missing all four and one grasping all four: R = 1/2,
    # v = ((0 - 2)² + (4 - 2)²) / 8² = 1/8, n_eff = (1/4) / (1/8) = 2 (not 8)
    assert clustered_n_eff(4, 8, 16, 16, 32) == pytest.approx(2)
    rows = [row("dp", 100, 0, 0, 4, 0), row("dp", 100, 1, 1, 4, 4)]
    cell = Table(rows, "cpu", "mujoco").get("pickbig", "dp", "GSR", 100)
    assert (cell.rate, cell.k, cell.n, cell.n_eff) == (0.5, 4, 8, pytest.approx(2))
    assert cell.interval == pytest.approx(wilson(1, 2))  # wider than wilson(4, 8)
    # a rate of 0 or 1 has no spread to measure: the attempts count as they are
    assert clustered_n_eff(0, 6, 0, 0, 18) == 6 and clustered_n_eff(6, 6, 18, 18, 18) == 6


def test_report_writes_every_output(episodes, tmp_path):
    out = report(RunContext.of("cpu", tmp_path), "mujoco")
    d = episodes.parent
    for name in ("table1.md", "table1.csv", "table1_cells.csv", "table1.tex", "table1_vs_paper.md", "claims.md",
                 "plots/pickbig.png"):
        assert (d / name).exists() and (d / name).stat().st_size > 0, name
    rows = {(r["model"], r["metric"]): r for r in csv.DictReader(open(d / "table1.csv"))}
    assert list(rows) == [("DP", "TSR"), ("DP", "GSR"), ("+Depth", "TSR"), ("+Depth", "GSR"), ("Ours", "TSR"),
                          ("Ours", "GSR")]  # the paper's order
    assert rows[("DP", "TSR")]["10"] == "50.0" and rows[("DP", "TSR")]["AVG"] == "95.0"
    assert rows[("DP", "GSR")]["10"] == "33.3"
    assert rows[("Ours", "TSR")]["10"] == "" and rows[("Ours", "TSR")]["100"] == "100.0"
    assert rows[("+Depth", "TSR")]["100"] == "0.0" and rows[("+Depth", "GSR")]["100"] == ""
    md = (d / "table1.md").read_text()
    lo, hi = Table(list(csv.DictReader(open(episodes))), "cpu", "mujoco").get("pickbig", "dp", "TSR", "AVG").interval
    assert "| PickBig | Ours | TSR | — |" in md and f"95 [{100 * lo:.0f}–{100 * hi:.0f}]" in md
    assert "| Task | Model | episodes | success | time_limit |" in md  # reasons that occurred, in reading order
    assert "| PickBig | DP | 20 | 19 | 1 |" in md and "| PickBig | +Depth | 1 | 0 | 1 |" in md
    vs = (d / "table1_vs_paper.md").read_text()
    assert "50 / 9 (+41)" in vs  # DP TSR at 10 ms against the paper's 9
    claims = (d / "claims.md").read_text()
    assert "not evaluated" in claims and out["avg"]["pickbig/dp/TSR"] == 95.0
    assert len(out["verdicts"]) == claims.count("| **")


def test_report_plots_the_perception_curves_of_each_task_that_has_them(episodes, tmp_path):
    layout = Layout("cpu", tmp_path)
    assert not any("perception_" in p for p in report(RunContext.of("cpu", layout.root), "mujoco")["plots"])
    assert "## Perception" not in (episodes.parent / "table1.md").read_text()
    depth = layout.perception_results("mujoco", "pickbig", "depth")
    depth.parent.mkdir(parents=True, exist_ok=True)
    with open(depth, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["sim", "preset", "depth_provider", "camera", "exposure_ms", "abs_rel", "delta1"])
        for t in EXPOSURES_MS:
            w.writerows([["mujoco", "cpu", "student", cam, t, 0.02, 0.97] for cam in ("front", "wrist")])
    # the detector's file is not there: depth alone
    plots = report(RunContext.of("cpu", layout.root), "mujoco")["plots"]
    assert str(episodes.parent / "plots" / "perception_pickbig.png") in plots
    assert (episodes.parent / "plots" / "perception_pickbig.png").stat().st_size > 0
    md = (episodes.parent / "table1.md").read_text()  # the table links the figure, by a path beside it
    assert "## Perception" in md and "![PickBig perception](plots/perception_pickbig.png)" in md


def test_rates_by_target_object_pool_each_objects_trials_and_mark_the_few_shot_ones(tmp_path):
    """PickCup-like rows: trial i asks for cup i mod 2; the cup of even trials always succeeds,
    the other (a few-shot cup) at one exposure of two."""
    cups = ("mug", "green_mug")
    rows = [row("full", t, i, int(i % 2 == 0 or t == 10), 1, int(i % 2 == 0 or t == 10), task="pickcup",
                target=cups[i % 2]) for t in (10, 100) for i in range(6)]
    table = Table(rows, "cpu", "mujoco")
    mug, green = (table.by_target("pickcup", "full", "TSR", c) for c in cups)
    assert (mug.rate, mug.n) == (1.0, 6) and (green.rate, green.k, green.n) == (0.5, 3, 6)
    assert green.interval[0] < 0.5 < green.interval[1]
    assert table.by_target("pickcup", "full", "TSR", "tumbler") is None  # no trial asked for it
    md = table_markdown(table)
    assert "## By target object" in md and "| PickCup | Ours | green_mug *few-shot* | 3 | 50 [" in md
    assert "| PickCup | Ours | mug | 3 | 100 [" in md
    # a task with one target (empty column) has no such section
    assert "By target object" not in table_markdown(Table([row("dp", 10, 0, 1, 1, 1)], "cpu", "mujoco"))


def test_a_paired_difference_on_shared_trials_by_hand():
    """B fails where A succeeds on trial 1 at every exposure, and both agree elsewhere: the
    per-trial differences are 0 and 1, so the difference 0.5 is paired, and its interval is
    narrower than the one of two independent AVGs."""
    rows = []
    for t in EXPOSURES_MS:
        rows += [row("dp", t, i, 1 if i in (1, 2) else 0, 1, 0) for i in range(4)]
        rows += [row("full", t, i, 1 if i == 2 else 0, 1, 0) for i in range(4)]
    table = Table(rows, "cpu", "mujoco")
    a, b, d, lo, hi = table.difference("pickbig", "dp", "full")
    assert (a.rate, b.rate, d) == (0.5, 0.25, 0.25)
    assert lo < d < hi
    independent = ((a.rate - a.interval[0]) ** 2 + (b.interval[1] - b.rate) ** 2) ** 0.5
    assert d - lo < independent


def test_a_table_never_mixes_splits_or_protocols():
    with pytest.raises(StoreError, match="one split"):
        Table([row("dp", 100, 0, 1, 1, 1), row("dp", 100, 0, 1, 1, 1, split="val")], "cpu", "mujoco")
    with pytest.raises(StoreError, match="first measurement protocol"):
        Table([row("dp", 100, 0, 1, 1, 1), row("dp", 100, 1, 1, 1, 1, air_closes="")], "cpu", "mujoco")


def test_report_reads_one_split_and_writes_val_apart(episodes, tmp_path):
    rows = list(csv.DictReader(open(episodes)))
    with open(episodes, "a", newline="") as f:
        csv.DictWriter(f, EPISODE_FIELDS).writerows([{**r, "split": "val", "tsr": "0"} for r in rows])
    test = report(RunContext.of("cpu", tmp_path), "mujoco")
    val = report(RunContext.of("cpu", tmp_path, split="val"), "mujoco")
    assert test["avg"]["pickbig/dp/TSR"] == 95.0 and val["avg"]["pickbig/dp/TSR"] == 0.0
    assert (episodes.parent / "val" / "table1.md").exists() and "Validation seeds" in (episodes.parent / "val" / "claims.md").read_text()


def test_pooled_training_seeds_and_provenance_are_shown(tmp_path):
    rows = [row("dp", t, i, int((i + s) % 3 > 0), 1, 1, seed=s, commit="c0ffee+dirty" if s else "deadbeef")
            for s in (0, 1) for t in EXPOSURES_MS for i in range(6)]
    table = Table(rows, "cpu", "mujoco")
    assert table.seeds("pickbig", "dp") == 2
    avg = table.get("pickbig", "dp", "TSR", "AVG")
    assert avg.seeds == 2 and avg.n == 120 and avg.rate == pytest.approx(8 / 12)
    prov = {m["train_seed"]: m for m in table.provenance()}
    assert prov[0]["dirty_rows"] == 0 and prov[1]["dirty_rows"] == 60 and prov[1]["commits"] == {"c0ffee": 60}


def test_each_training_seeds_avg_and_the_spread_between_them(tmp_path):
    # seed 0 succeeds on all six trials, seed 1 on every other one, at every exposure
    rows = [row("dp", t, i, 1 if s == 0 else i % 2, 1, 1, seed=s) for s in (0, 1) for t in EXPOSURES_MS
            for i in range(6)]
    rows += [row("full", t, i, 1, 1, 1) for t in EXPOSURES_MS for i in range(6)]  # one seed: no section row
    table = Table(rows, "cpu", "mujoco")
    assert table.train_seeds("pickbig", "dp") == [0, 1]
    assert table.seed_cell("pickbig", "dp", "TSR", 0).rate == 1.0
    one = table.seed_cell("pickbig", "dp", "TSR", 1)
    assert one.rate == 0.5 and one.n == 60 and one.interval[0] < 0.5 < one.interval[1]
    assert table.seed_cell("pickbig", "dp", "TSR", 1, exposures=(10.0, 5.0)) is None  # 5 ms never swept
    # two-way decomposition by hand: MS_seed = 6·(0.25² + 0.25²) = 0.75, MS_resid = 12·0.25² / 5 = 0.15,
    # var_seed = (0.75 − 0.15) / 12 = 0.05, σ_seed = √(0.05 · 2) ≈ 0.316
    pooled = table.get("pickbig", "dp", "TSR", "AVG")
    assert (pooled.estimate.var_seed * 2) ** 0.5 == pytest.approx(0.1 ** 0.5)
    md = table_markdown(table)
    section = md.split("## Training seeds")[1].split("##")[0]
    assert "| PickBig | DP | TSR | 0: 100 [" in section and "; 1: 50 [" in section and "| 50 | 32 |" in section
    body = [line for line in section.splitlines() if line.startswith("| PickBig")]
    assert len(body) == 2  # DP's TSR and GSR; the single-seed full model has no row
    from srg.report.render import seeds_csv

    lines = list(csv.DictReader(seeds_csv(table).splitlines()))
    assert [(r["variant"], r["train_seed"], r["avg"]) for r in lines if r["metric"] == "TSR"] == \
        [("dp", "0", "1.0000"), ("dp", "1", "0.5000"), ("full", "0", "1.0000")]
    assert "## Training seeds" not in table_markdown(Table([r for r in rows if r["train_seed"] == 0], "cpu", "mujoco"))


def test_report_without_episodes_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="srg eval"):
        report(RunContext.of("cpu", tmp_path / "elsewhere"), "mujoco")


def test_a_file_of_only_other_simulators_models_points_to_the_crosssim_report(tmp_path):
    path = Layout("cpu", tmp_path).episodes("pybullet")
    path.parent.mkdir(parents=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, EPISODE_FIELDS)
        w.writeheader()
        w.writerow(row("dp", 100, 0, 1, 1, 1, sim="pybullet", train_sim="mujoco"))
    with pytest.raises(FileNotFoundError, match=r"only rows of models trained in mujoco .*--crosssim"):
        report(RunContext.of("cpu", tmp_path), "pybullet")


def test_shapes_and_orderings_against_the_paper_by_hand():
    from srg.report.paper import paper_agreement, shapes_and_orderings_markdown
    from srg.report.table import COLUMNS, display_names

    # Four trials; at each exposure the first k of them succeed, so a rate is k / 4.
    successes = {"dp": [0, 1, 2, 3, 4, 4, 3, 2, 1, 0], "depth": [0, 0, 1, 1, 2, 2, 1, 1, 0, 0],
                 "full": [1, 2, 3, 4, 4, 4, 4, 3, 2, 1]}
    rows = [row(v, e, i, int(i < k), 1, int(i < k)) for v, ks in successes.items()
            for e, k in zip(EXPOSURES_MS, ks) for i in range(4)]
    rows.append(row("augfusion", 100, 0, 1, 1, 1))  # one exposure only: left out
    table = Table(rows, "cpu", "mujoco")
    task_name, variant_name, _ = display_names()

    def paper_row(curve):
        return {**dict(zip(COLUMNS, curve)), "AVG": sum(curve) / len(curve)}

    paper = {(task_name("pickbig"), variant_name("dp"), "TSR"): paper_row([25 * k for k in successes["dp"]]),
             (task_name("pickbig"), variant_name("depth"), "TSR"): paper_row([80] * 10),  # flat: no r
             (task_name("pickbig"), variant_name("full"), "TSR"): paper_row([60] * 10),
             (task_name("pickbig"), variant_name("augfusion"), "TSR"): paper_row([10] * 10)}
    agreement = paper_agreement(table, paper)

    shapes = {x["variant"]: x for x in agreement["shapes"]}
    assert set(shapes) == {"dp", "depth", "full"}
    assert shapes["dp"]["pearson_r"] == pytest.approx(1.0)  # the paper's curve, exactly
    # Corrected for the trials' noise, the r of a curve that observed already correlates 1 is
    # clipped at 1; its resamples bend it, so the interval opens below.
    assert shapes["dp"]["pearson_r_corrected"] == pytest.approx(1.0) and shapes["dp"]["pearson_r_corrected_clipped"]
    assert r_cells(shapes["dp"]).startswith("1.00* [")  # a clipped r says so where it is printed
    lo, hi = shapes["dp"]["pearson_r_corrected_ci"]
    assert lo < 1.0 and hi == pytest.approx(1.0)
    assert shapes["dp"]["peaks"]["here"]["ms"] == [80.0, 100.0] and shapes["dp"]["peaks"]["paper"] == [80.0, 100.0]
    assert math.isnan(shapes["depth"]["pearson_r"])  # a flat paper curve has none
    assert math.isnan(shapes["depth"]["pearson_r_corrected"]) and all(map(math.isnan, shapes["depth"]["pearson_r_corrected_ci"]))

    (ordering,) = agreement["orderings"]
    ours, theirs = [0.5, 0.2, 0.7], [0.5, 0.8, 0.6]  # AVGs of dp, depth, full
    assert ordering["variants"] == ["dp", "depth", "full"]
    assert ordering["avg"] == pytest.approx(ours)
    assert ordering["pearson_r"] == pytest.approx(float(np.corrcoef(ours, theirs)[0, 1]), abs=1e-3)
    # The paper ranks depth over full over dp; here full > dp > depth. Flipped pairs: dp–depth
    # (paper gap 0.3) and depth–full (0.2), so the largest gaps are 0.3, 0.3 and 0.2.
    assert ordering["mmrv"] == pytest.approx((0.3 + 0.3 + 0.2) / 3, abs=1e-3)
    assert ordering["mmrv_ci"][0] <= ordering["mmrv"] <= ordering["mmrv_ci"][1]

    text = "\n".join(shapes_and_orderings_markdown(table, paper))
    assert f"{variant_name('full')} 70 > {variant_name('dp')} 50 > {variant_name('depth')} 20" in text
    assert f"{variant_name('depth')} 80 > {variant_name('full')} 60 > {variant_name('dp')} 50" in text


def test_shapes_and_orderings_say_when_nothing_is_complete():
    from srg.report.paper import shapes_and_orderings_markdown

    table = Table([row("dp", 100, 0, 1, 1, 1)], "cpu", "mujoco")
    assert "Not measured yet" in "\n".join(shapes_and_orderings_markdown(table, {}))


def test_successes_without_a_grasp_success_say_why():
    from conftest import blank_row
    from srg.report.render import ungrasped_markdown

    def lifted(trial, **fields):
        return blank_row(**{"variant": "dp", "trial": str(trial), "tsr": "1", "grasp_attempts": "1",
                            "end_reason": "success", **fields})

    rows = [lifted(0, grasps_failed_strategy="1"), lifted(1, grasps_failed_slip="1"),
            lifted(2, grasps_failed_dropped="1"), lifted(3),  # an attempt never decided
            lifted(4, grasp_attempts="0"),  # lifted without an attempt the monitor saw
            lifted(5, grasps_failed_strategy="", grasps_failed_slip="", grasps_failed_dropped=""),  # before the count
            lifted(6, grasp_successes="1")]  # a grasp success: not counted here
    table = Table(rows, "smoke", "mujoco")
    assert table.ungrasped_successes[("pickbig", "dp")] == {"strategy": 1, "slip": 1, "dropped": 1, "undecided": 1,
                                                           "no attempt": 1, "not recorded": 1}
    line = [x for x in ungrasped_markdown(table).splitlines() if x.startswith("| PickBig")][0]
    assert line.split(" | ")[2:4] == ["7", "6"]  # 7 successes, 6 of them without a grasp success
