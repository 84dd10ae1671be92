import numpy as np
import pytest

from srg.data.demos import (DEPTH_SCALE, EPISODE_FIELDS, STEP_FIELDS, DemoLoadError, load_demos, load_episode,
                            read_manifest, record_demos)
from srg.tasks import TASKS

from conftest import SMALL_IMAGE


@pytest.fixture(scope="module")
def demo_dirs(tmp_path_factory):
    from srg.sim import SIMULATORS

    dirs = {}
    for sim in SIMULATORS.names():
        out = tmp_path_factory.mktemp(f"demos_{sim}")
        result = record_demos("pickbig", sim, 2, out, image_size=SMALL_IMAGE, progress=False)
        assert result["episodes"] == 2 and result["tsr"] == 1.0
        dirs[sim] = out
    return dirs


def test_demo_set_loads_back_with_every_field(demo_dirs, sim_name):
    ds = load_demos(demo_dirs[sim_name])
    assert len(ds.episodes) == 2 and not ds.errors
    task = TASKS.get("pickbig")
    n_obj = len(task.objects)
    for ep in ds.episodes:
        assert set(STEP_FIELDS + EPISODE_FIELDS) <= set(ep)
        T = len(ep["action"])
        assert ep["front_rgb"].shape == (T, *SMALL_IMAGE, 3) and ep["front_rgb"].dtype == np.uint8
        assert ep["wrist_rgb"].shape == (T, *SMALL_IMAGE, 3)
        assert ep["front_depth"].dtype == np.float32 and ep["front_depth"].shape == (T, *SMALL_IMAGE)
        assert 0.3 < float(np.median(ep["front_depth"][0])) < 3.0
        assert ep["grasp_boxes"].shape == (T, n_obj, 5) and ep["grasp_visible"].shape == (T, n_obj)
        assert ep["grasp_classes"].shape == (n_obj,)
        assert ep["ee_pose"].shape == (T, 7) and ep["gripper"].shape == (T, 1)
        assert ep["joint_positions"].shape == (T, 9) and ep["action"].shape == (T, 8)
        assert ep["object_poses"].shape == (T, n_obj, 7)
        assert ep["sim"] == sim_name and ep["task"] == "pickbig" and ep["target"] == "big_block"
        assert ep["tsr"] == 1 and ep["intrinsics"].shape == (2, 4)
        # the grasp box of the target sits in the image, and is fully visible before the approach
        x, y, w, h, theta = ep["grasp_boxes"][0, 0]
        assert 0 <= x < SMALL_IMAGE[1] and 0 <= y < SMALL_IMAGE[0] and w > 0 and h > 0
        assert -np.pi / 2 <= theta < np.pi / 2 and ep["grasp_visible"][0, 0] > 0.9
        # the gripper closes during the episode, and the recorded action is what the env got
        assert ep["action"][:, 7].max() == 1.0 and ep["action"][0, 7] == 0.0


def test_depth_round_trips_at_tenth_of_a_millimetre(demo_dirs):
    import srg

    env = srg.make_env("pickbig", "mujoco", image_size=SMALL_IMAGE)
    obs, _ = env.reset(seed=0)
    env.close()
    ep = load_episode(demo_dirs["mujoco"] / "episode_000000.npz")
    assert np.abs(ep["front_depth"][0] - obs["front_depth"]).max() <= DEPTH_SCALE


def test_truncated_or_corrupt_episode_names_the_file_and_others_load(demo_dirs, tmp_path):
    import shutil

    d = tmp_path / "demos"
    shutil.copytree(demo_dirs["mujoco"], d)
    bad = d / "episode_000001.npz"
    data = bad.read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(DemoLoadError, match="episode_000001.npz"):
        load_episode(bad)
    ds = load_demos(d, strict=False)
    assert len(ds.episodes) == 1 and len(ds.errors) == 1 and "episode_000001.npz" in str(ds.errors[0])
    with pytest.raises(DemoLoadError, match="1 demo episode.*episode_000001.npz.*srg demos"):
        load_demos(d)  # what training and perception load: all of it, or an error
    bad.write_bytes(b"not a zip file at all")
    with pytest.raises(DemoLoadError, match="episode_000001.npz"):
        load_episode(bad)


def test_recording_resumes_without_duplicates(demo_dirs, tmp_path):
    import shutil

    d = tmp_path / "demos"
    shutil.copytree(demo_dirs["mujoco"], d)
    result = record_demos("pickbig", "mujoco", 3, d, image_size=SMALL_IMAGE, progress=False)
    assert result["recorded"] == 1
    rows = read_manifest(d)
    assert [r["episode"] for r in rows] == ["0", "1", "2"]
    assert (d / "provenance.json").exists()
