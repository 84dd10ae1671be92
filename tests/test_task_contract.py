"""The contract every registered task meets, in every simulator: gymnasium's env checker, the
same scene (poses and pixels) in both simulators, demonstrations that load back with the
task's own labels, and a training step and an evaluation episode of every variant."""

import numpy as np
import pytest
import torch
from conftest import SMALL_IMAGE, reset_to, train_toy_models
from gymnasium.utils.env_checker import check_env

import srg
from srg.data.demos import EPISODE_FIELDS, STEP_FIELDS, load_demos, record_demos
from srg.geometry import quat_to_matrix
from srg.sim import SIMULATORS, make_backend
from srg.tasks import TASKS
from srg.variants import VARIANTS

# seeds of both kinds: demonstrations (below the evaluation splits) and validation trials
SEEDS = (0, 1, 3, 1_000_000, 1_000_001, 1_000_002, 1_000_003, 1_000_004)


@pytest.fixture(scope="module", params=TASKS.names())
def task_name(request):
    return request.param


def test_the_env_checker_passes(task_name, sim_name):
    env = srg.make_env(task_name, sim_name, image_size=SMALL_IMAGE, exposure_ms=60)
    try:
        check_env(env, skip_render_check=True)
        obs, info = env.reset(seed=1_000_001)
        assert obs["task_prompt"] == env.task.prompt_for(env.initial_state) and info["target"] == env.initial_state.target
    finally:
        env.close()


@pytest.fixture(scope="module")
def backends(task_name):
    task = TASKS.get(task_name)
    built = {s: make_backend(s, task.scene(160, 120)) for s in SIMULATORS.names()}
    yield built
    for b in built.values():
        b.close()


def test_both_simulators_build_the_same_scene(task_name, backends):
    """The same seed puts every object at the same pose (upright, where the task placed it) and
    on the same pixels of the front camera in every simulator."""
    task = TASKS.get(task_name)
    poses, centroids = {}, {}
    for sim, b in backends.items():
        for seed in SEEDS:
            state = reset_to(b, task, seed)
            seg = b.render("front", depth=False, seg=True).seg
            for name in state.present:
                pos, quat = b.body_pose(name)
                placed = state.object_poses[name][0]
                assert np.linalg.norm(pos - placed) < 0.005, (sim, seed, name, pos, placed)
                assert quat_to_matrix(quat)[2, 2] > np.cos(np.radians(2)), (sim, seed, name)
                poses[sim, seed, name] = (pos, quat)
                vv, uu = np.nonzero(seg == b.scene.seg_id(name))
                assert len(uu) > 0, (sim, seed, name)  # every object on the table is in view
                centroids[sim, seed, name] = np.array([uu.mean(), vv.mean()])
    a, c = SIMULATORS.names()[:2]
    for (sim, seed, name), (pos, quat) in poses.items():
        if sim != a:
            continue
        other_pos, other_quat = poses[c, seed, name]
        assert np.linalg.norm(pos - other_pos) < 2e-3, (seed, name)
        assert abs(abs(np.dot(quat, other_quat)) - 1) < 1e-4, (seed, name)
        assert np.linalg.norm(centroids[a, seed, name] - centroids[c, seed, name]) < 1.0, (seed, name)


@pytest.fixture(scope="module")
def demo_dirs(task_name, tmp_path_factory):
    dirs = {}
    for sim in SIMULATORS.names():
        out = tmp_path_factory.mktemp(f"demos_{task_name}_{sim}")
        result = record_demos(task_name, sim, 2, out, image_size=SMALL_IMAGE, progress=False)
        assert result["episodes"] == 2 and result["tsr"] == 1.0 and not result["load_errors"]
        dirs[sim] = out
    return dirs


def test_demos_load_back_with_the_tasks_labels(task_name, demo_dirs, sim_name):
    task = TASKS.get(task_name)
    names = [o.name for o in task.objects]
    for seed, ep in enumerate(load_demos(demo_dirs[sim_name]).episodes):
        state = task.initial_state(seed)
        assert set(STEP_FIELDS + EPISODE_FIELDS) <= set(ep) and ep["object_names"] == names
        assert ep["task"] == task_name and ep["sim"] == sim_name and ep["tsr"] == 1
        assert ep["target"] == state.target and ep["prompt"] == task.prompt_for(state)
        assert list(ep["grasp_classes"]) == [task.class_id(n) for n in names]
        T = len(ep["action"])
        assert ep["front_rgb"].shape == (T, *SMALL_IMAGE, 3) and ep["grasp_boxes"].shape == (T, len(names), 5)
        target = names.index(state.target)
        x, y, w, h, _ = ep["grasp_boxes"][0, target]
        assert 0 <= x < SMALL_IMAGE[1] and 0 <= y < SMALL_IMAGE[0] and w > 0 and h > 0
        for i, name in enumerate(names):
            if name in state.present:
                assert np.isfinite(ep["grasp_boxes"][0, i]).all()
            else:  # parked off the table: no box, never visible
                assert np.isnan(ep["grasp_boxes"][:, i]).all() and not ep["grasp_visible"][:, i].any()


@pytest.fixture(scope="module")
def trained(task_name, demo_dirs, tmp_path_factory):
    """Toy perception models and every variant trained at the smoke preset on the task's two
    MuJoCo demos."""
    root = tmp_path_factory.mktemp(f"trained_{task_name}")
    return root, train_toy_models(task_name, demo_dirs["mujoco"], root)


@pytest.mark.parametrize("variant", VARIANTS.names())
def test_every_variant_trains_and_rolls_out_an_episode(task_name, trained, variant):
    from srg.presets import PRESETS
    from srg.rollout import PolicyRunner, run_episode
    from srg.tasks import END_REASONS
    from srg.train import load_policy

    root, results = trained
    assert results[variant]["steps"] == PRESETS.get("smoke").policy.steps
    assert np.isfinite(results[variant]["final_loss"])
    torch.set_num_threads(1)
    task = TASKS.get(task_name)
    runner = PolicyRunner(VARIANTS.get(variant), load_policy(root / variant / "checkpoint.pt"), task,
                          root / "perception")
    env = srg.make_env(task_name, "mujoco", image_size=SMALL_IMAGE, record_segmentation=runner.needs_segmentation)
    try:
        row = run_episode(env, runner, seed=1_000_002, exposure_ms=40)
    finally:
        env.close()
    assert row["target"] == task.initial_state(1_000_002).target and row["tsr"] in (0, 1)
    assert 1 <= row["steps"] <= task.max_steps and row["end_reason"] in END_REASONS
    assert row["grasp_successes"] <= row["grasp_attempts"]
