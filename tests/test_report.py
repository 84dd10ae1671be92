"""The report from a hand-written episodes.csv: exact TSR, GSR, AVG and Wilson bounds (worked
out by hand), missing cells stay missing, every output file is written."""

import csv

import pytest

from srg.camera import EXPOSURES_MS
from srg.layout import Layout
from srg.store import EPISODE_FIELDS
from srg.report import Table, clustered_n_eff, newcombe_difference, report, wilson


def row(variant, exposure, trial, tsr, attempts, successes, sim="mujoco", train_sim=None):
    return {"task": "pickbig", "sim": sim, "train_sim": train_sim or sim, "variant": variant, "preset": "cpu",
            "exposure_ms": f"{exposure:g}", "trial": trial, "seed": 1_000_000 + trial, "placement": "big_left",
            "tsr": tsr, "grasp_attempts": attempts, "grasp_successes": successes, "steps": 40, "sim_seconds": 4.0,
            "wall_seconds": 2.0, "end_reason": "success" if tsr else "time_limit", "checkpoint": "abc",
            "git_commit": "deadbeef"}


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
    d, lo, hi = newcombe_difference(19, 20, 1, 2)
    # by hand: 0.45 -+ sqrt((0.95 - 0.76387)^2 + (0.90547 - 0.5)^2), sqrt((0.99112 - 0.95)^2 + (0.5 - 0.09453)^2)
    assert (d, lo, hi) == pytest.approx((0.45, 0.00386, 0.85755), abs=1e-4)


def test_cells_are_exact_and_missing_cells_stay_missing(episodes):
    from srg.eval import read_rows

    table = Table(read_rows(episodes), "cpu", "mujoco")
    assert table.n_rows == 22  # the cross-sim row is left out
    assert table.get("pickbig", "dp", "TSR", 10).rate == 0.5
    assert table.get("pickbig", "dp", "GSR", 10).rate == pytest.approx(1 / 3)  # 1 of 3 attempts
    assert table.get("pickbig", "dp", "TSR", 100).rate == 1.0
    avg = table.get("pickbig", "dp", "TSR", "AVG")
    assert avg.rate == pytest.approx(0.95) and (avg.k, avg.n) == (19, 20)
    assert avg.interval == pytest.approx((0.76387, 0.99112), abs=1e-5)
    gsr = table.get("pickbig", "dp", "GSR", "AVG")
    assert gsr.rate == pytest.approx((1 / 3 + 9) / 10) and (gsr.k, gsr.n) == (19, 21)
    # Unequal attempts (3 at 10 ms, 2 elsewhere): n_eff = 10² / (1/3 + 9/2) = 20.6897, and the
    # Wilson interval of 0.93333 at that n, by hand: centre (0.93333 + 1.96²/41.379) / 1.18567
    # = 0.86548, half 1.96 · sqrt(0.0030074 + 0.0022435) / 1.18567 = 0.11978.
    assert gsr.n_eff == pytest.approx(20.68966, abs=1e-5)
    assert gsr.interval == pytest.approx((0.74569, 0.98526), abs=1e-4)
    lo, hi = gsr.interval
    assert lo <= gsr.rate <= hi  # the pooled counts' interval, wilson(19, 21), is centred elsewhere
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
    out = report("cpu", "mujoco", layout=Layout("cpu", tmp_path))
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
    assert "| PickBig | Ours | TSR | — |" in md and "95 [76–99]" in md
    assert "| Task | Model | episodes | success | time_limit |" in md  # reasons that occurred, in reading order
    assert "| PickBig | DP | 20 | 19 | 1 |" in md and "| PickBig | +Depth | 1 | 0 | 1 |" in md
    vs = (d / "table1_vs_paper.md").read_text()
    assert "50 / 9 (+41)" in vs  # DP TSR at 10 ms against the paper's 9
    claims = (d / "claims.md").read_text()
    assert "not evaluated" in claims and out["avg"]["pickbig/dp/TSR"] == 95.0
    assert len(out["verdicts"]) == claims.count("| **")


def test_report_without_episodes_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="srg eval"):
        report("cpu", "mujoco", layout=Layout("cpu", tmp_path / "elsewhere"))
