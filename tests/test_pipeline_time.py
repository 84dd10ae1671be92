"""repro/pipeline_time.py adds up the times the stages logged, and says which stages left none."""

import csv
import json
from pathlib import Path

import pytest

from srg.train import training_seconds
from srg.variants import VARIANTS

from conftest import load_repro_script


def _load():
    return load_repro_script("pipeline_time")


def _write(path: Path, header: list[str], rows: list[list]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def test_stage_seconds_from_hand_written_logs(tmp_path):
    base = ("smoke", "mujoco", "pickbig")
    _write(tmp_path / "data/smoke/mujoco/pickbig/demos/manifest.csv", ["episode", "wall_seconds"], [[0, 1.5], [1, 2.5]])
    perception = tmp_path / "runs/smoke/mujoco/pickbig/perception"
    _write(perception / "depth_student_train_log.csv", ["step", "loss", "lr", "seconds"], [[0, 1, 0, 3.0], [9, 1, 0, 60.0]])
    dp = tmp_path / "runs/smoke/mujoco/pickbig/dp"
    _write(dp / "train_log.csv", ["step", "loss", "lr", "samples_per_s"], [[0, 1, 0, 4.0], [1, 1, 0, 8.0]])
    (dp / "config.json").write_text(json.dumps({"preset": {"policy": {"batch": 2}}}))
    _write(tmp_path / "results/smoke/mujoco/episodes.csv", ["task", "variant", "train_sim", "wall_seconds"],
           [["pickbig", "dp", "mujoco", 10.0], ["pickbig", "dp", "mujoco", 6.0],
            ["pickbig", "dp", "pybullet", 100.0],  # a cross-sim row is another model's sweep
            ["pickcup", "dp", "mujoco", 100.0]])   # and another task's

    module = _load()
    stages = module.stage_seconds(*base, root=tmp_path)

    assert stages["demos"] == pytest.approx(4.0)
    assert stages["perception/depth_student"] == pytest.approx(60.0)
    assert stages["perception/grasp_detector"] is None
    assert stages["train/dp"] == pytest.approx(2 / 4 + 2 / 8)
    assert stages["sweep/dp"] == pytest.approx(16.0 / 2)  # the smoke preset's two workers
    for name in VARIANTS.names():
        if name != "dp":
            assert stages[f"train/{name}"] is None and stages[f"sweep/{name}"] is None


def test_total_counts_the_perception_models_once_they_train_side_by_side():
    stages = {"demos": 10.0, "perception/depth_student": 60.0, "perception/grasp_detector": 40.0,
              "train/dp": 100.0, "train/full": None, "sweep/dp": 5.0}
    assert _load().scheduled_total(stages) == pytest.approx(10 + 60 + 100 + 5)


def test_a_paused_step_counts_as_a_median_step():
    # a training stopped (SIGSTOP) for an hour logs that hour as one step's time
    steps = [1.0, 1.2, 0.9, 3600.0, 2.5]  # 2.5 s: a slow step beside a neighbour still counts
    assert training_seconds(steps) == pytest.approx(1.0 + 1.2 + 0.9 + 1.2 + 2.5)  # median 1.2


def test_events_mode_prints_each_kind_and_with_stages_each_stage(tmp_path, monkeypatch, capsys):
    import sys

    log = tmp_path / "pipeline.log"
    log.write_text("2026-12-17T10:00:00 plan     1 to run, 0 done: -\n"
                   "2026-12-17T10:00:00 commit   abc123\n"
                   "2026-12-17T10:00:00 start    train mujoco/pickbig/dp on 1 core(s): srg train ...\n"
                   "2026-12-17T10:30:00 done     train mujoco/pickbig/dp (30m0s)\n"
                   "2026-12-17T10:30:00 end      {}\n")
    monkeypatch.setattr(sys, "argv", ["pipeline_time.py", "--events", "--stages", "--log", str(log)])
    _load().main()
    out = capsys.readouterr().out
    assert "1 invocation(s) at abc123: 0.50 h wall" in out and "| train | 0.50 |" in out
    assert "| train mujoco/pickbig/dp | 30.0 | yes |" in out
    assert "| 1 | 2026-12-17T10:00:00 | 2026-12-17T10:30:00 | 0.50 | 1 | yes | - |" in out


def test_each_invocation_is_bounded_by_the_next_plan():
    # the second invocation's log was carried at 11:10 and its machine lost before 12:00
    runs = [{"started": "2026-12-17T10:00:00", "seconds": 1800.0},
            {"started": "2026-12-17T10:40:00", "seconds": 1800.0},
            {"started": "2026-12-17T12:00:00", "seconds": 60.0}]
    rows = _load().invocation_gaps(runs)
    assert [gap for _, _, gap in rows] == [600.0, 50 * 60.0, None]
    assert [last.isoformat() for _, last, _ in rows] == ["2026-12-17T10:30:00", "2026-12-17T11:10:00",
                                                         "2026-12-17T12:01:00"]
