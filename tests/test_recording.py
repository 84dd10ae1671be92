"""Episode recordings (srg/recording.py): a sweep's recorded episode reads back with rerun's own
loader and holds every step of what the policy saw and did; recording changes no row; `srg viz`
re-runs an episode from its seed to the outcome of its logged row."""

import pytest

from srg.context import RunContext
from srg.eval import sweep
from srg.presets import PRESETS
from srg.recording import parse_episode, read_recording, record_episode, recording_path
from srg.store import read_rows

SMOKE = PRESETS.get("smoke")
VARIANT = "full"  # every stream: the estimated depth, the detector's box and the grasp prompt


@pytest.fixture(scope="module")
def recorded(smoke_models):
    out = smoke_models / "results" / "smoke" / "mujoco" / "episodes.csv"
    once = dict(exposures=[100], trials=2, workers=1, progress=False)
    summary = sweep("pickbig", "mujoco", VARIANT, RunContext.of(SMOKE, smoke_models), out=out, record=1, **once)
    plain = sweep("pickbig", "mujoco", VARIANT, RunContext.of(SMOKE, smoke_models), out=smoke_models / "unrecorded.csv", **once)
    return smoke_models, out, summary, plain


def test_a_recorded_episode_reads_back_step_by_step(recorded):
    root, out, summary, _ = recorded
    assert summary["ran"] == 2
    model = dict(task="pickbig", sim="mujoco", train_sim="mujoco", variant=VARIANT, train_seed=0)
    first = recording_path(out, model, "test", 100, 0)
    assert first.exists() and not recording_path(out, model, "test", 100, 1).exists()  # only trial 0 is kept
    assert not list(first.parent.glob("*.tmp*"))
    steps = int(next(r for r in read_rows(out) if r["trial"] == "0")["steps"])
    counts = read_recording(first)
    for entity in ("/cameras/front/rgb", "/cameras/wrist/rgb", "/cameras/front/depth", "/world/tcp",
                   "/gripper/opening", "/gripper/command", "/cameras/front/rgb/grasp_box"):
        assert counts.get(entity) == steps, entity
    assert 1 <= counts.get("/world/action_chunk", 0) < steps  # once per predicted chunk, not per step
    assert counts.get("/events", 0) >= 1  # at least the episode's end
    assert counts.get("/episode") == 1 and counts.get("/world/objects") == 1


def test_recording_changes_no_row(recorded):
    _, out, _, plain = recorded
    strip = lambda rows: sorted(({k: v for k, v in r.items() if k != "wall_seconds"} for r in rows),
                                key=lambda r: int(r["trial"]))
    assert strip(read_rows(out)) == strip(read_rows(plain["out"]))


def test_viz_reruns_an_episode_to_its_logged_outcome(recorded, tmp_path):
    root, _, _, _ = recorded
    result = record_episode(f"pickbig,mujoco,{VARIANT},100,1", RunContext.of(SMOKE, root), out=tmp_path / "e.rrd")
    assert result["logged_row_agrees"] is True
    assert read_recording(tmp_path / "e.rrd")["/cameras/front/rgb"] == result["outcome"]["steps"]


@pytest.mark.parametrize("text, message", [("pickbig,mujoco,full,100", "task,sim,variant"),
                                           ("pickbig,mujoco,full,100,-1", "whole number"),
                                           ("pickbig,mujoco,full,fast,0", "--episode"),
                                           ("nope,mujoco,full,100,0", "nope")])
def test_a_bad_episode_is_an_error(text, message):
    with pytest.raises(Exception, match=message):
        parse_episode(text)


def test_wide_depth_is_logged_at_most_depth_max_width(tmp_path):
    import numpy as np
    from rerun.chunk import RrdReader

    from srg.recording import DEPTH_MAX_WIDTH, EpisodeRecorder

    H, W = 120, 2 * DEPTH_MAX_WIDTH
    rec = EpisodeRecorder(tmp_path / "wide.rrd", {})
    obs = {"front_rgb": np.zeros((H, W, 3), np.uint8), "wrist_rgb": np.zeros((H, W, 3), np.uint8),
           "ee_pose": np.array([0.5, 0, 0.3, 0, 0, 0, 1], np.float32), "gripper": np.array([0.08], np.float32)}
    trace = {"depth": {"front": np.full((H, W), 0.7, np.float32)}, "box": np.array([50, 40, 20, 10, 0.3]),
             "prompt": np.array([0.5, 0, 0.1, 0, 0, 0, 1, 0.05], np.float32), "chunk": np.zeros((8, 8)),
             "chunk_index": 1}
    for step in range(3):
        rec.log_step(step, obs, trace, np.zeros(8), {"grasp_attempts": step, "grasp_successes": 0})
    assert rec.close({"tsr": 0, "end_reason": "time_limit"}) == tmp_path / "wide.rrd"
    counts = read_recording(tmp_path / "wide.rrd")
    assert counts["/world/action_chunk"] == 1 and counts["/events"] == 3  # two new attempts and the end
    depth = next(c for c in RrdReader(tmp_path / "wide.rrd").stream().to_chunks()
                 if c.entity_path == "/cameras/front/depth").to_record_batch()
    size = depth.column("DepthImage:format").to_pylist()[0][0]  # the first row's one format
    assert (size["width"], size["height"]) == (DEPTH_MAX_WIDTH, H // 2)


def test_an_episode_that_does_not_finish_leaves_no_recording(tmp_path):
    from srg.recording import EpisodeRecorder

    rec = EpisodeRecorder(tmp_path / "cut.rrd", {})
    assert rec.close(None) is None
    assert not list(tmp_path.iterdir())
