"""repro/carry_run.py carries a run's finished records to a new machine's root and back: the
records round-trip byte for byte, the big working files stay behind, a row being written is
cut at its last whole line, and a root that has gone on (or a damaged copy) is refused."""

import json

import pytest
from conftest import load_repro_script

from srg.context import RunContext
from srg.layout import Layout

EVENTS = ("2026-12-17T18:09:09 plan     3 to run, 0 done: -\n"
          f"2026-12-17T18:09:09 commit   {'c' * 40}\n"
          "2026-12-17T18:09:09 argv     pipeline crosssim --preset cpu\n"
          "2026-12-17T18:09:10 start    demos mujoco/pickbig on 1 core(s): python -m srg demos\n")


@pytest.fixture
def carry():
    return load_repro_script("carry_run")


def _write(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    (path.write_bytes if isinstance(data, bytes) else path.write_text)(data)


def _root(tmp_path):
    layout = Layout("cpu", tmp_path / "run")
    _write(layout.episodes("mujoco"), "task,trial\npickbig,0\npickbig,1")  # the last row still being written
    _write(layout.perception_results("mujoco", "pickbig", "depth").with_suffix(".json"), '{"weights_hash": "ab"}')
    _write(layout.pipeline_logs() / "pipeline.log", EVENTS)
    _write(layout.pipeline_logs() / "train_mujoco-pickbig-dp.log", "tqdm output\n")
    run = layout.policy_run("mujoco", "pickbig", "dp")
    _write(run / "config.json", '{"provenance": {"git_commit": "c"}}')
    _write(run / "train_log.csv", "step,loss\n0,1.0\n")
    _write(run / "checkpoint.pt", b"\0" * 1000)
    _write(layout.perception("mujoco", "pickbig") / "depth_student.pt", b"\1" * 1000)
    _write(layout.perception("mujoco", "pickbig") / "grasp_detector.pt", b"\1" * 3000)  # over the cap below
    _write(layout.perception("mujoco", "pickbig") / "depth_student.resume.pt", b"\1" * 1000)
    _write(layout.demos("mujoco", "pickbig") / "provenance.json", '{"provenance": {}}')
    _write(layout.demos("mujoco", "pickbig") / "episode_0000.npz", b"\0" * 1000)
    _write(layout.demos("mujoco", "pickbig") / "manifest.csv", "episode,file\n0,episode_0000.npz\n")
    _write(layout.episodes("mujoco").parent / ".episodes.csv.locks" / "dp.lock", "")
    _write(layout.episodes("mujoco").with_name("episodes.csv.lock"), "")  # the store's own lock: git ignores it
    return layout


def test_save_then_restore_round_trips_the_records_and_leaves_the_working_files(tmp_path, carry, monkeypatch):
    monkeypatch.setattr(carry, "WEIGHTS_MAX_BYTES", 2000)
    layout = _root(tmp_path)
    dest = tmp_path / "checkout" / "results" / "in_flight" / "cpu"
    saved = carry.save(layout.root, "cpu", dest)
    assert saved["run_commit"] == "c" * 40
    carried = sorted(json.loads((dest / carry.INDEX).read_text())["files"])
    assert carried == sorted([
        "results/cpu/mujoco/episodes.csv", "results/cpu/mujoco/pickbig/perception_depth.json",
        "runs/cpu/pipeline/pipeline.log", "runs/cpu/mujoco/pickbig/dp/config.json",
        "runs/cpu/mujoco/pickbig/dp/train_log.csv", "data/cpu/mujoco/pickbig/demos/provenance.json",
        "runs/cpu/mujoco/pickbig/perception/depth_student.pt"])
    assert (dest / "results/cpu/mujoco/episodes.csv").read_text() == "task,trial\npickbig,0\n"
    assert "was `python -m srg pipeline crosssim --preset cpu`" in (dest / "README.md").read_text()

    new = Layout("cpu", tmp_path / "new_machine")
    out = carry.restore(new.root, "cpu", dest)
    assert out["restored"] == len(carried) and out["run_commit"] == "c" * 40
    for rel in carried:
        assert (new.root / rel).read_bytes() == (dest / rel).read_bytes()
    assert not new.checkpoint("mujoco", "pickbig", "dp").exists()
    assert not (new.demos("mujoco", "pickbig") / "manifest.csv").exists()
    # restoring again changes nothing: every file is already there
    assert carry.restore(new.root, "cpu", dest)["already_there"] == len(carried)


def test_an_index_that_lists_lock_files_git_never_held_still_restores(tmp_path, carry):
    layout = _root(tmp_path)
    dest = tmp_path / "checkout" / "results" / "in_flight" / "cpu"
    carry.save(layout.root, "cpu", dest)
    index = json.loads((dest / carry.INDEX).read_text())
    lock = "results/cpu/mujoco/episodes.csv.lock"
    assert lock not in index["files"]
    index["files"][lock] = {"sha256": carry._sha(b""), "bytes": 0}  # as an older save wrote it
    (dest / carry.INDEX).write_text(json.dumps(index))
    out = carry.restore(tmp_path / "new_machine", "cpu", dest)
    assert out["restored"] == len(index["files"]) - 1
    assert not (tmp_path / "new_machine" / lock).exists()


def test_save_replaces_the_earlier_copy(tmp_path, carry):
    layout = _root(tmp_path)
    dest = tmp_path / "carried"
    carry.save(layout.root, "cpu", dest)
    (layout.policy_run("mujoco", "pickbig", "dp") / "train_log.csv").unlink()
    with layout.episodes("mujoco").open("a") as f:
        f.write(",2\n")
    carry.save(layout.root, "cpu", dest)
    assert not (dest / "runs/cpu/mujoco/pickbig/dp/train_log.csv").exists()
    assert (dest / "results/cpu/mujoco/episodes.csv").read_text().splitlines()[-1] == "pickbig,1,2"
    assert not list(tmp_path.glob(".carried.saving"))


def test_restore_refuses_a_root_that_went_on_and_a_damaged_copy(tmp_path, carry):
    layout = _root(tmp_path)
    dest = tmp_path / "carried"
    carry.save(layout.root, "cpu", dest)
    with layout.episodes("mujoco").open("a") as f:  # the run went on after the save
        f.write("\npickbig,2\n")
    with pytest.raises(carry.CarryError, match="other contents"):
        carry.restore(layout.root, "cpu", dest)
    assert carry.compare(layout.root, dest)["different"] == ["results/cpu/mujoco/episodes.csv"]
    with pytest.raises(carry.CarryError, match="preset cpu, not smoke"):
        carry.restore(tmp_path / "other", "smoke", dest)
    (dest / "runs/cpu/pipeline/pipeline.log").write_text("edited\n")
    with pytest.raises(carry.CarryError, match="not what carried.json lists"):
        carry.restore(tmp_path / "fresh", "cpu", dest)


def test_save_refuses_a_root_with_nothing_of_the_preset(tmp_path, carry):
    with pytest.raises(carry.CarryError, match="nothing of preset cpu"):
        carry.save(tmp_path / "empty", "cpu", tmp_path / "carried")


def test_a_restored_root_plans_only_what_its_records_leave_unfinished(tmp_path, carry):
    from test_pipeline import _write_complete_results

    from srg.pipeline.scheduler import plan
    from srg.pipeline.stages import table1_stages
    from srg.presets import PRESETS
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS
    from srg.variants import VARIANTS

    sims = SIMULATORS.names()
    old = Layout("smoke", tmp_path / "old_machine")
    for sim in sims:
        _write_complete_results(old, sim)
    carry.save(old.root, "smoke", tmp_path / "carried")
    new = Layout("smoke", tmp_path / "new_machine")
    carry.restore(new.root, "smoke", tmp_path / "carried")
    stages, targets = table1_stages(RunContext.of(PRESETS.get("smoke"), new.root), sims, TASKS.names(),
                                    VARIANTS.names(), cores=2)
    todo, _ = plan(stages, targets["table1"])
    assert sorted(s.name for s in todo) == sorted(f"report {sim}" for sim in sims)
