"""repro/results_readme.py fills a reproduction README's summary blocks from the reports beside
it, finds a block that no longer matches them, and refuses a malformed or unknown block."""

import pytest
from conftest import load_repro_script
from test_crosssim_report import RATES, two_simulators

from srg.claims import CLAIMS
from srg.context import RunContext
from srg.report.crosssim import crosssim_report
from srg.report.table1 import report

BLOCKS = """# A reproduction

Prose before.

<!-- generated: avg mujoco -->
<!-- end generated -->

<!-- generated: verdicts -->
<!-- end generated -->

<!-- generated: drops -->
stale text that the files replace
<!-- end generated -->

<!-- generated: table pybullet/table1.md How the episodes ended -->
<!-- end generated -->

Prose after.
"""


@pytest.fixture
def results(tmp_path):
    root = two_simulators(tmp_path)
    for sim in ("mujoco", "pybullet"):
        report(RunContext.of("cpu", root.root), sim)
    crosssim_report(RunContext.of("cpu", root.root))
    readme = root.preset_results() / "README.md"
    readme.write_text(BLOCKS)
    return readme


def _body(text, spec):
    lines = text.splitlines()
    start = lines.index(f"<!-- generated: {spec} -->")
    return lines[start + 1:lines.index("<!-- end generated -->", start)]


def test_the_blocks_are_filled_from_the_reports_and_the_prose_is_kept(results):
    rr = load_repro_script("results_readme")
    assert rr.main(["--preset", "cpu", "--root", str(results.parent.parent.parent)]) == 0
    text = results.read_text()
    assert text.startswith("# A reproduction\n\nProse before.") and text.endswith("Prose after.\n")
    assert "stale text" not in text

    avg = _body(text, "avg mujoco")
    rows = {line.split(" | ")[1]: line for line in avg if line.startswith("| PickBig")}
    for variant, model in (("dp", "DP"), ("depth", "+Depth"), ("full", "Ours")):
        assert f"| {round(100 * RATES[('mujoco', 'mujoco')][variant])} [" in rows[model]
        assert rows[model].split(" | ")[2] == "1"  # training seeds

    verdicts = _body(text, "verdicts")
    assert sum(line.startswith("| ") and line[2].isdigit() for line in verdicts) == len(CLAIMS)
    counts = next(line for line in verdicts if line.startswith("Verdicts of the"))
    for sim in ("mujoco", "pybullet"):
        part = counts.split(f"{sim} ")[1].split(";")[0].rstrip(".")
        assert sum(int(n.split()[0]) for n in part.split(", ")) == len(CLAIMS)
    assert any(line.startswith("Across the simulators: The full model drops least") for line in verdicts)

    drops = _body(text, "drops")
    dp = next(line for line in drops if "| DP | mujoco → pybullet |" in line)
    assert dp.split(" | ")[3].startswith("50 [") and dp.split(" | ")[4].startswith("10 [")
    assert dp.split(" | ")[5].startswith("+40 [")
    assert sum("→" in line for line in drops[2:]) == 2 * len(RATES[("mujoco", "mujoco")])

    ends = _body(text, "table pybullet/table1.md How the episodes ended")
    report_text = (results.parent / "pybullet" / "table1.md").read_text()
    assert all(line in report_text for line in ends[2:-2])  # the report's rows, unchanged
    assert sum(line.startswith("| PickBig |") for line in ends) == len(RATES[("pybullet", "pybullet")])


def test_a_block_changed_by_hand_is_stale_and_a_fresh_one_is_not(results):
    rr = load_repro_script("results_readme")
    base = str(results.parent.parent.parent)
    assert rr.main(["--preset", "cpu", "--root", base, "--check"]) == 1  # the drops block holds stale text
    assert rr.main(["--preset", "cpu", "--root", base]) == 0
    assert rr.stale_blocks(results) == []
    assert rr.main(["--preset", "cpu", "--root", base, "--check"]) == 0
    text = results.read_text()
    line = next(x for x in _body(text, "avg mujoco") if x.startswith("| PickBig | DP"))
    results.write_text(text.replace(line, line.replace(" | 50 [", " | 55 [")))
    assert rr.stale_blocks(results) == ["avg mujoco"]
    assert rr.main(["--preset", "cpu", "--root", base, "--check"]) == 1


@pytest.mark.parametrize("text, message", [
    ("<!-- generated: avg -->\n<!-- end generated -->\n", "unknown block `avg`"),
    ("<!-- generated: table2 mujoco -->\n<!-- end generated -->\n", "unknown block `table2 mujoco`"),
    ("<!-- generated: drops -->\nno end\n", "never closed"),
    ("text\n<!-- end generated -->\n", "without a block open"),
    ("<!-- generated: drops -->\n<!-- generated: verdicts -->\n<!-- end generated -->\n", "opened inside"),
    ("<!-- generated: avg isaac -->\n<!-- end generated -->\n", "isaac/table1.md does not exist"),
    ("<!-- generated: table crosssim.md -->\n<!-- end generated -->\n", "unknown block `table crosssim.md`"),
])
def test_a_malformed_or_unknown_block_is_an_error_naming_its_line(tmp_path, text, message):
    rr = load_repro_script("results_readme")
    with pytest.raises(rr.ReadmeError, match=message) as e:
        rr.regenerate("prose\n" + text, rr.Reports(tmp_path), "README.md")
    assert str(e.value).startswith("README.md:")


def test_a_table_block_names_a_heading_its_report_does_not_have(results):
    rr = load_repro_script("results_readme")
    text = "<!-- generated: table pybullet/table1.md Per planet -->\n<!-- end generated -->\n"
    with pytest.raises(rr.ReadmeError, match="no table under a heading `## Per planet`"):
        rr.regenerate(text, rr.Reports(results.parent), "README.md")


def test_the_times_block_adds_up_the_stages_and_invocations_of_pipeline_time_json(tmp_path):
    import json

    rr = load_repro_script("results_readme")
    stages = {"train a": 3600.0, "train b": 5400.0, "train c": 7200.0, "sweep a": 600.0}
    (tmp_path / "pipeline_time.json").write_text(json.dumps({
        "stage_seconds": stages, "kind_seconds": {"train": 16200.0, "sweep": 600.0},
        "invocations": [{"ended": True}, {"ended": False}], "wall_seconds": 9000.0,
        "unlogged_at_most_seconds": 300.0}))
    text = rr.regenerate("<!-- generated: times -->\n<!-- end generated -->\n", rr.Reports(tmp_path))
    assert "| train | 3 | 90.0 (60.0–120.0) | 4.50 |" in text
    assert "| sweep | 1 | 10.0 (10.0–10.0) | 0.17 |" in text
    assert "**2.50 h** over 2 invocations" in text and "1 of them have no end" in text and "0.08 h more" in text


def _perception_files(folder, task, front, wrist, detected, within, within_true):
    """One task's perception CSVs: ten exposures whose values run from the first of each pair to the second."""
    import csv

    from srg.exposures import EXPOSURES_MS

    (folder / task).mkdir(parents=True, exist_ok=True)
    step = lambda pair, i: pair[0] + (pair[1] - pair[0]) * i / (len(EXPOSURES_MS) - 1)
    with open(folder / task / "perception_depth.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["sim", "preset", "depth_provider", "camera", "exposure_ms", "abs_rel", "delta1", "frames", "pixels"])
        for i, t in enumerate(EXPOSURES_MS):
            w.writerows([["mujoco", "cpu", "student", cam, t, step(pair, i), 0.9, 10, 100]
                         for cam, pair in (("front", front), ("wrist", wrist))])
    with open(folder / task / "perception_grasp.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["sim", "preset", "depth_provider", "detector", "exposure_ms", "frames", "detection_rate",
                    "centre_err_px", "centre_err_mm_oracle_depth", "centre_err_mm", "angle_err_deg",
                    "within_tol_oracle_depth", "within_tol"])
        for i, t in enumerate(EXPOSURES_MS):
            w.writerow(["mujoco", "cpu", "student", "learned", t, 10, step(detected, i), 1, 2, 3, 4,
                        step(within_true, i), step(within, i)])


def test_the_perception_block_gives_each_tasks_mean_and_range_over_the_exposures(tmp_path):
    rr = load_repro_script("results_readme")
    _perception_files(tmp_path / "mujoco", "pickcup", (0.01, 0.03), (0.04, 0.06), (0.9, 1.0), (0.1, 0.5), (0.6, 1.0))
    text = rr.regenerate("<!-- generated: perception mujoco -->\n<!-- end generated -->\n", rr.Reports(tmp_path))
    rows = [line for line in text.splitlines() if line.startswith("| PickCup")]
    assert rows == ["| PickCup | student | 0.020 (0.010–0.030) | 0.050 (0.040–0.060) | 95 (90–100) | 30 (10–50) "
                    "| 80 (60–100) |"]
    assert "within 1 cm and 15°" in text  # the tolerance the evaluation scores against
    with pytest.raises(rr.ReadmeError, match="no task has perception results"):
        rr.regenerate("<!-- generated: perception pybullet -->\n<!-- end generated -->\n", rr.Reports(tmp_path))
